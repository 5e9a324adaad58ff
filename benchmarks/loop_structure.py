"""Loops for learned steering: joint-1 landing, the loop family, continuation labels, and how far the first order reaches.

    python benchmarks/loop_structure.py           # 200 states, 512 label tasks
    python benchmarks/loop_structure.py --quick   # a smoke run

The env is ``Underactuated2RCycle-v0`` with ``LOOP_ENV_KWARGS`` of ``baselines/cycle_gradient.py``
(``joint1_to_target=True``, a 1.25 s period), on development seed 7777.

1. **Joint 1 lands only with corrections.** Near the target, actions of loop size (norm 0.3
   in random directions) from rest tasks with errors shrunk to 1 %; the joint-1 miss at the
   cycle end, ``max(|e1|, |dtheta1|)``, with ``joint1_corrections`` 0 and 3, on the env itself.
2. **The loop family** of ``baselines/loop_labels.py`` (``baselines/models/loop_cycle/loop_family.pt``,
   built when missing): per piece of ``theta2 > 0``, the valid grid loops, their size and peak torque.
3. **Continuation labels** at rest tasks with errors shrunk log-uniformly to between 0.3 % and
   100 % of the distribution's: the share that is valid, and where valid labels end on the env.
4. **The first order.** At the same tasks' targets, the loop ``L`` and the least-norm gain
   ``G = -pinv(J_v) J_eps``; the one-cycle distance ratio of ``L + G eps`` by error size.
   This is the local part of ``LoopSteeringPolicy`` with exact ``L`` and ``G``.
5. **The label oracle.** The continuation label solved afresh at every cycle start of 10 s
   episodes (development seed 4242): a bound on what a policy that imitates these labels
   can reach, not a policy; with direct labels only, with the subgoals of
   ``loop_steering.py --subgoals`` where a direct label fails, and with every label aimed at
   the subgoal of ``loop_steering.py --subgoal-schedule``; split by folded targets and by
   the start error.

Writes ``benchmarks/results/loop_structure.{md,json}``.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "baselines"))
sys.path.insert(0, str(ROOT / "benchmarks"))

import cycle_gradient as cg  # noqa: E402
import loop_labels as ll  # noqa: E402
import loop_steering as ls  # noqa: E402

import underactuated2r  # noqa: E402
from underactuated2r.envs.cycle import Underactuated2RCycleEnv  # noqa: E402
from underactuated2r.evaluation.loop_policy import BRANCH_SWITCH, error_vector  # noqa: E402

from common import write_results  # noqa: E402

ANALYSIS_SEED = 7777
#: Development tasks of the label oracle.
ORACLE_SEED = 4242
#: The oracle's split of start errors (rad): beyond about this size the continuation from the loop folds.
ORACLE_LARGE_ERROR = 0.45
#: The subgoals of the oracle's second row (``loop_steering.py --subgoals``).
ORACLE_SUBGOALS = (0.5, 0.25)
#: ``(reach, floor)`` of the oracle's third row (``loop_steering.py --subgoal-schedule``).
ORACLE_SCHEDULE = (0.15, 0.5)
SCALES = (0.001, 0.003, 0.01, 0.03, 0.1)
SIZE_BINS = ((0.0, 0.01), (0.01, 0.1), (0.1, 0.5), (0.5, 3.0))
PIECES = ((0.0, 0.5 * math.pi), (0.5 * math.pi, BRANCH_SWITCH), (BRANCH_SWITCH, math.pi))


def joint1_landing(n: int, rng: np.random.Generator) -> dict[str, Any]:
    x, target = cg.tasks_tensor(n, ANALYSIS_SEED)
    x[:, :2] = target - 0.01 * cg.wrap(target - x[:, :2])
    out: dict[str, Any] = {"states": n}
    directions = rng.normal(size=(n, 6))
    actions = (0.3 * directions / np.linalg.norm(directions, axis=1, keepdims=True)).astype(np.float32)
    for corrections in (0, 3):
        kwargs = {**cg.LOOP_ENV_KWARGS, "joint1_corrections": corrections}
        env = gym.make(underactuated2r.CYCLE_ENV_ID, **kwargs)
        misses, clipped = [], 0
        for i in range(n):
            env.reset(seed=0, options={"initial_state": x[i].tolist(), "target": target[i].tolist()})
            _, _, _, _, info = env.step(actions[i])
            clipped += info["clipped_steps"] > 0
            misses.append(max(abs(info["error"][0]), abs(info["state"][2])))
        env.close()
        out[f"corrections{corrections}"] = {
            "median": float(np.median(misses)), "p90": float(np.quantile(misses, 0.9)), "max": float(np.max(misses)),
            "clipped_cycles": int(clipped),
        }  # fmt: skip
    return out


def family_summary(cycle: cg.TorchCycle, family: ll.LoopFamily) -> list[dict[str, Any]]:
    x, target = ll._rest_at(family.grid)
    with torch.no_grad():
        _, torques, _ = cycle.run(x, target, family.loops, substeps=8, exact=True)
    peak = torques.abs().max(dim=1).values
    rows = []
    for low, high in PIECES:
        inside = (family.grid > low) & (family.grid < high)
        if not bool(inside.any()):
            continue
        norm = family.loops[inside].norm(dim=1)
        rows.append({
            "piece": [low, high], "loops": int(inside.sum()),
            "theta2_range": [float(family.grid[inside].min()), float(family.grid[inside].max())],
            "norm_range": [float(norm.min()), float(norm.max())],
            "peak_torque_range": [float(peak[inside].min()), float(peak[inside].max())],
        })  # fmt: skip
    return rows


def labels_summary(cycle: cg.TorchCycle, family: ll.LoopFamily, n: int) -> list[dict[str, Any]]:
    x, target = cg.tasks_tensor(n, ANALYSIS_SEED, 0.003)
    v, valid = ll.continuation_labels(cycle, family, x, target)
    with torch.no_grad():
        end, torques, _ = cycle.run(x, target, v, substeps=8, exact=True)
    distance = cycle.distance(end, target)
    peak = torques.abs().max(dim=1).values
    size = cg.wrap(x[:, :2] - target).norm(dim=1)
    rows = []
    for low, high in SIZE_BINS:
        inside = (size >= low) & (size < high)
        kept = inside & valid
        rows.append({
            "error_range": [low, high], "tasks": int(inside.sum()), "valid": int(kept.sum()),
            "end_distance_median": float(distance[kept].median()) if bool(kept.any()) else math.nan,
            "peak_torque_p90": float(peak[kept].quantile(0.9)) if bool(kept.any()) else math.nan,
            "norm_median": float(v[kept].norm(dim=1).median()) if bool(kept.any()) else math.nan,
        })  # fmt: skip
    return rows


@torch.no_grad()
def first_order(cycle: cg.TorchCycle, family: ll.LoopFamily, n: int) -> dict[str, Any]:
    x0, target = cg.tasks_tensor(n, ANALYSIS_SEED)
    theta2 = target[:, 1]
    loop, residual = family.at(cycle, theta2, iterations=10)
    jacobian_v, gain = ll.first_order_gain(cycle, loop, theta2)
    w = cycle.end_speed_weight
    ok = residual < 1e-7
    out: dict[str, Any] = {
        "tasks": n, "valid_loops": int(ok.sum()),
        "gain_norm_median": float(gain[ok].flatten(1).norm(dim=1).median()),
        "gain_norm_p90": float(gain[ok].flatten(1).norm(dim=1).quantile(0.9)),
        "smallest_singular_value_median": float(torch.linalg.svdvals(jacobian_v[ok])[:, -1].median()),
        "scales": [],
    }  # fmt: skip
    for scale in SCALES:
        x = x0.clone()
        x[:, :2] = target - scale * cg.wrap(target - x0[:, :2])
        eps = error_vector(cycle.observation(x, target).double(), cycle.speed_scale, w)
        v = loop + (gain @ eps[:, :, None])[:, :, 0]
        end, _, _ = cycle.run(x, target, v, substeps=8, exact=True)
        ratio = (cycle.distance(end, target) / cycle.distance(x, target))[ok]
        out["scales"].append({
            "scale": scale, "start_distance_median": float(cycle.distance(x, target)[ok].median()),
            "ratio_median": float(ratio.median()), "ratio_p90": float(ratio.quantile(0.9)),
            "below_half": float((ratio < 0.5).double().mean()),
        })  # fmt: skip
    return out


def markdown(data: dict[str, Any], command: str) -> str:
    j = data["joint1"]
    lines = [
        "# Loops for learned steering",
        "",
        f"`{command}`. `Underactuated2RCycle-v0` with `{data['env_kwargs']}`.",
        "",
        "## Joint 1 lands only with corrections",
        "",
        f"{j['states']} rest states at 1 % of the distribution's errors, actions of norm 0.3 in random directions;"
        " joint-1 miss at the cycle end, `max(|e1|, |dtheta1|)` (rad, rad/s), on the env.",
        "",
        "| joint1_corrections | median | p90 | max | cycles with clipped torque |",
        "|---:|---:|---:|---:|---:|",
    ]
    for c in (0, 3):
        row = j[f"corrections{c}"]
        lines.append(f"| {c} | {row['median']:.2g} | {row['p90']:.2g} | {row['max']:.2g} | {row['clipped_cycles']} |")
    lines += [
        "",
        "## The loop family",
        "",
        "Loops (start and end at rest at the target) on a grid of `theta2 > 0`; `-theta2` is the mirror image.",
        "",
        "| piece of theta2 (rad) | loops | theta2 covered (rad) | norm (action units) | peak torque (N m) |",
        "|---|---:|---|---|---|",
    ]
    for row in data["family"]:
        lines.append(
            f"| {row['piece'][0]:.2f} to {row['piece'][1]:.2f} | {row['loops']} | {row['theta2_range'][0]:.2f} to"
            f" {row['theta2_range'][1]:.2f} | {row['norm_range'][0]:.3f} to {row['norm_range'][1]:.3f} |"
            f" {row['peak_torque_range'][0]:.2f} to {row['peak_torque_range'][1]:.2f} |"
        )
    lines += [
        "",
        "## Continuation labels",
        "",
        f"{data['label_tasks']} rest tasks, errors shrunk log-uniformly to 0.3 %-100 % of the distribution's.",
        "",
        "| start error (rad) | tasks | valid labels | cycle-end distance, median | peak torque p90 (N m) | label norm, median |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for row in data["labels"]:
        share = row["valid"] / max(1, row["tasks"])
        lines.append(
            f"| {row['error_range'][0]:g} to {row['error_range'][1]:g} | {row['tasks']} | {row['valid']}"
            f" ({100 * share:.0f} %) | {row['end_distance_median']:.1e} | {row['peak_torque_p90']:.2f} |"
            f" {row['norm_median']:.3f} |"
        )
    f = data["first_order"]
    lines += [
        "",
        "## How far the first order reaches",
        "",
        f"{f['valid_loops']} of {f['tasks']} tasks' targets with a loop. Gain norm `|G|` median {f['gain_norm_median']:.3g}"
        f" (p90 {f['gain_norm_p90']:.3g}); smallest singular value of `J_v`, median"
        f" {f['smallest_singular_value_median']:.3g}. One cycle of `L + G eps` from the task's state with its errors"
        " scaled:",
        "",
        "| error scale | start distance, median | ratio median | ratio p90 | ratio < 0.5 |",
        "|---:|---:|---:|---:|---:|",
    ]
    for row in f["scales"]:
        lines.append(
            f"| {row['scale']:g} | {row['start_distance_median']:.2g} | {row['ratio_median']:.3g} |"
            f" {row['ratio_p90']:.3g} | {100 * row['below_half']:.0f} % |"
        )
    o = data["oracle"]
    lines += [
        "",
        "## One-step labels solved at every cycle (a bound, not a policy)",
        "",
        f"The continuation label solved afresh at each cycle start of 10 s episodes, on {o['tasks']} rest tasks"
        f" (development seed {ORACLE_SEED}, median start error {o['start_error_median']:.2f} rad), with direct labels"
        " only, with the subgoals of `loop_steering.py --subgoals` where a direct label fails, and with every label"
        " aimed at the subgoal of `loop_steering.py --subgoal-schedule` (reach, floor). Success at 0.01 rad,"
        f" overall and by group: targets on the folded branch (`|theta2|` > {BRANCH_SWITCH:.2f} rad) or not, start errors"
        f" above {ORACLE_LARGE_ERROR} rad or not.",
        "",
        "| labels | success 0.01 rad | 0.1 rad | folded | unfolded | large start | small start | valid labels per cycle |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for row in (data["oracle"], data.get("oracle_subgoals"), data.get("oracle_schedule")):
        if row is None:
            continue
        name = "direct" if not row.get("subgoals") else "subgoals " + ", ".join(f"{f:g}" for f in row["subgoals"])
        if row.get("schedule"):
            name = "schedule " + ", ".join(f"{f:g}" for f in row["schedule"])
        cells = []
        for key in ("folded", "unfolded", "large", "small"):
            g = row.get("groups", {}).get(key)
            cells.append("—" if not g or not g["tasks"] else f"{100 * g['success_0.01rad']:.0f} % of {g['tasks']}")
        shares = ", ".join(f"{100 * v:.0f}" for v in row["valid_labels_per_cycle"])
        lines.append(
            f"| {name} | **{100 * row['success_0.01rad']:.0f} %** | {100 * row['success_0.1rad']:.0f} % |"
            f" {' | '.join(cells)} | {shares} % |"
        )
    lines += [
        "",
        f"With direct labels, {o['missed_folded']} of the {o['missed']} missed"
        f" tasks have folded targets; the others started {o['missed_start_error_min']:.2f} rad or more from the"
        " target, where the continuation from the loop folds.",
    ]
    return "\n".join(lines)


def group_success(ok: torch.Tensor, members: torch.Tensor) -> dict[str, Any]:
    """The tasks of a group and their success share (``nan`` for an empty group)."""
    share = float(ok[members].double().mean()) if bool(members.any()) else math.nan
    return {"tasks": int(members.sum()), "success_0.01rad": share}


@torch.no_grad()
def label_oracle(
    cycle: cg.TorchCycle,
    family: ll.LoopFamily,
    n: int,
    subgoals: tuple[float, ...] = (),
    schedule: tuple[float, float] | None = None,
) -> dict[str, Any]:
    """The continuation label solved afresh at every cycle start of 10 s episodes: what one-step labels can reach.

    It is a solver at decision time, so not a policy: it bounds what a policy that imitates
    these labels can do. Tasks of the default distribution from rest (development seed); with
    ``subgoals`` and ``schedule``, the labels of ``loop_labels.continuation_labels`` with them.
    """
    x, target = cg.tasks_tensor(n, ORACLE_SEED)
    start_error = cg.wrap(target - x[:, :2]).abs().max(dim=1).values
    valid_share = []
    for _ in range(cg.cycles_per_episode(cycle)):
        v, valid = ll.continuation_labels(cycle, family, x, target, subgoals=subgoals, schedule=schedule)
        valid_share.append(float(valid.double().mean()))
        end, _, _ = cycle.run(x, target, v.clamp(-1.0, 1.0).nan_to_num(0.0), substeps=8, exact=True)
        x = torch.where(torch.isfinite(end).all(dim=1, keepdim=True), end, x)
    ok = cycle.success(x, target, 0.01, 0.05)
    missed = start_error[~ok]
    folded = target[:, 1].abs() > BRANCH_SWITCH
    large = start_error > ORACLE_LARGE_ERROR
    groups = {"folded": folded, "unfolded": ~folded, "large": large, "small": ~large}
    return {
        "tasks": n,
        "subgoals": list(subgoals),
        "schedule": list(schedule or ()),
        "success_0.01rad": float(ok.double().mean()),
        "success_0.1rad": float(cycle.success(x, target, 0.1, 0.2).double().mean()),
        "groups": {k: group_success(ok, g) for k, g in groups.items()},
        "valid_labels_per_cycle": valid_share,
        "missed": len(missed),
        "missed_folded": int((~ok & folded).sum()),
        "missed_start_error_min": float(missed.min()) if len(missed) else math.nan,
        "missed_start_error_median": float(missed.median()) if len(missed) else math.nan,
        "start_error_median": float(start_error.median()),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="10 states, 16 label tasks")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    rng = np.random.default_rng(ANALYSIS_SEED)
    n_states, n_labels = (10, 16) if args.quick else (200, 512)
    cycle = cg.TorchCycle(Underactuated2RCycleEnv(**cg.LOOP_ENV_KWARGS))
    family = ls.family_for(cycle, ls.MODELS / "loop_cycle")
    data: dict[str, Any] = {
        "env_kwargs": dict(cg.LOOP_ENV_KWARGS),
        "joint1": joint1_landing(n_states, rng),
        "family": family_summary(cycle, family),
        "label_tasks": n_labels,
        "labels": labels_summary(cycle, family, n_labels),
        "first_order": first_order(cycle, family, n_states),
        "oracle": label_oracle(cycle, family, 4 if args.quick else 64),
        "oracle_subgoals": label_oracle(cycle, family, 4 if args.quick else 64, ORACLE_SUBGOALS),
        "oracle_schedule": label_oracle(cycle, family, 4 if args.quick else 64, schedule=ORACLE_SCHEDULE),
    }
    command = "python benchmarks/loop_structure.py" + (" --quick" if args.quick else "")
    # a smoke run must not overwrite the published results
    write_results("loop_structure", markdown(data, command), data, Path(tempfile.gettempdir()) if args.quick else None)
    print(markdown(data, command))
    return 0


if __name__ == "__main__":
    sys.exit(main())
