"""Learned iterative steering: the cycle-gradient agents on the evaluation suite, and the measurements that explain them.

    python benchmarks/learned_steering.py            # every apg_cycle/, apg_ppo_cycle/ and loop_cycle/ seed
    python benchmarks/learned_steering.py --quick    # 5 tasks, 50 states: a smoke run

1. Every committed ``apg_cycle``, ``apg_ppo_cycle`` and ``loop_cycle`` seed, loaded with ``SB3Agent.load`` and run on
   ``Underactuated2R-v0`` by ``evaluate_policy`` on ``random_suite(100, seed=10000)``:
   success and median convergence time at the four tolerances of ``baselines/compare.py``,
   and how the episodes that miss 0.01 rad end (running away, near the target, or further).
2. **One-cycle contraction by error size.** From rest tasks of the default distribution
   (development seed 7777) with both errors multiplied by a factor, the ratio of the
   cycle-end distance to the start distance, ``d = sqrt(e1^2 + e2^2 + (w dtheta)^2)``,
   under each trained policy. Iterating the cycle converges only where the ratio is
   below 1 at every size down to the tolerance.
3. **The expert's maneuver against the error.** The size ``|v|`` of the expert's
   one-cycle solution (in the policy's action coordinates) at the same shrunk tasks: the
   arm is not small-time locally controllable, so a small error can need a full-size
   maneuver, and a continuous policy must land such a maneuver precisely.
4. **Local descent per state.** Adam on the action of each state alone (no network), from
   the zero action, on the same loss as training: how far gradients reach without a good
   initial maneuver.

Writes ``benchmarks/results/learned_steering.{md,json}``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "baselines"))
sys.path.insert(0, str(ROOT / "benchmarks"))

import compare  # noqa: E402  (baselines/compare.py: the tolerances and the rliable IQM)
import cycle_gradient as cg  # noqa: E402  (baselines/cycle_gradient.py)
import imitation  # noqa: E402  (baselines/imitation.py: the tolerance table and the expert as a teacher)

from underactuated2r.envs.cycle import Underactuated2RCycleEnv  # noqa: E402
from underactuated2r.evaluation import EVALUATION_SEED, evaluate_policy, random_suite  # noqa: E402
from underactuated2r.evaluation.agents import SB3Agent  # noqa: E402
from underactuated2r.evaluation.loop_policy import BRANCH_SWITCH  # noqa: E402
from underactuated2r.metrics import convergence_time, inside_tolerance, wrap_angle  # noqa: E402

from common import write_results  # noqa: E402

MODELS = ROOT / "baselines" / "models"
#: The agent rows: the cycle-gradient seeds, their PPO fine-tuned versions, and loop steering.
AGENT_ROWS = ("apg_cycle", "apg_ppo_cycle", "loop_cycle")
SCALES = (1.0, 0.3, 0.1, 0.03, 0.01)
ANALYSIS_SEED = 7777


def evaluation(folder: Path, n: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """One run on ``random_suite(n, EVALUATION_SEED)``: the tolerance table, and per-episode outcomes.

    The outcomes are each episode's final error and its success at every tolerance, for the IQM.
    """
    agent = SB3Agent.load(folder)
    result = evaluate_policy(
        agent, random_suite(n, EVALUATION_SEED), env_kwargs=agent.env_kwargs, keep_trajectories=True
    )
    outcomes: dict[str, Any] = {
        "final_error": [r.metrics.final_error for r in result.records],
        "target_theta2": [abs(float(wrap_angle(r.task.target[1]))) for r in result.records],
        **cycle_starts(result.records, agent.cycle_policy.executor.n_steps),
    }
    for pos, vel in compare.TOLERANCES:
        outcomes[f"success_{pos:g}rad"] = [
            float(
                not math.isnan(
                    convergence_time(r.times, np.asarray(inside_tolerance(r.states, r.task.target, pos, vel)))
                )
            )
            for r in result.records
        ]
    return imitation.tolerance_summary(result), outcomes


#: A passive-joint speed (rad/s) at a cycle start beyond which an episode has run away: the loops
#: and their labels start at rest or close to it.
RUNAWAY_SPEED = 5.0


def seeds_of(per_seed: dict[str, dict[str, Any]], row: str) -> list[dict[str, Any]]:
    """The per-episode outcomes of every seed of an agent row (``per_seed`` is keyed ``"<row>/seed<k>"``)."""
    return [v for k, v in per_seed.items() if k.split("/")[0] == row]


def cycle_starts(records: list[Any], steps: int) -> dict[str, list[float]]:
    """Per episode, at its cycle starts (every ``steps`` control steps): the position error after the first
    cycle, and the peak passive-joint speed after it."""
    first, peak = [], []
    for r in records:
        starts = r.states[::steps]
        error = np.hypot(wrap_angle(r.task.target[0] - starts[:, 0]), wrap_angle(r.task.target[1] - starts[:, 1]))
        first.append(float(error[1]) if error.size > 1 else math.nan)
        peak.append(float(np.max(np.abs(starts[1:, 3]))) if len(starts) > 1 else 0.0)
    return {"first_cycle_error": first, "peak_cycle_start_speed2": peak}


def failure_modes(per_seed: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """Per agent row, over all seeds: how the episodes that miss 0.01 rad end, and where their first cycle lands."""
    out = []
    for row in AGENT_ROWS:
        members = seeds_of(per_seed, row)
        if not members:
            continue
        pooled = {key: np.concatenate([m[key] for m in members]) for key in members[0]}
        ok = pooled["success_0.01rad"] > 0.5
        failed = ~ok
        ran_away = failed & (pooled["peak_cycle_start_speed2"] > RUNAWAY_SPEED)
        near = failed & ~ran_away & (pooled["final_error"] < 0.1)
        first = pooled["first_cycle_error"]
        out.append(
            {
                "agent": row,
                "episodes": int(ok.size),
                "failed": int(failed.sum()),
                "ran_away": int(ran_away.sum()),
                "ended_within_0.1rad": int(near.sum()),
                "other": int((failed & ~ran_away & ~near).sum()),
                "first_cycle_error_median_success": float(np.median(first[ok])) if ok.any() else math.nan,
                "first_cycle_error_median_failed": float(np.median(first[failed])) if failed.any() else math.nan,
            }
        )
    return out


def interquartile_means(per_seed: dict[str, dict[str, Any]], reps: int) -> list[dict[str, Any]]:
    """Per agent row: IQM over all (seed, episode) pairs with 95 % stratified bootstrap intervals (rliable)."""
    names = ["final_error", "success_0.1rad", "success_0.01rad"]
    out = []
    for row in AGENT_ROWS:
        members = seeds_of(per_seed, row)
        if not members:
            continue
        matrix = np.stack([np.column_stack([m[name] for m in members]) for name in names], axis=-1)
        point, low, high = compare.iqm_with_intervals(matrix, reps=reps)
        entry: dict[str, Any] = {"agent": row, "seeds": len(members), "episodes": matrix.shape[0]}
        for k, name in enumerate(names):
            entry[name] = [float(point[k]), float(low[k]), float(high[k])]
        out.append(entry)
    return out


#: Bands of the target's ``|theta2|`` (rad): the loop family's branches, split at ``pi / 2`` and ``BRANCH_SWITCH``.
ANGLE_BANDS = ((0.0, 0.5 * math.pi), (0.5 * math.pi, BRANCH_SWITCH), (BRANCH_SWITCH, math.pi))


def success_by_angle(per_seed: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """Per agent row and band of the target's ``|theta2|``: episodes and success at 0.1 and 0.01 rad, over all seeds."""
    out = []
    for row in AGENT_ROWS:
        members = seeds_of(per_seed, row)
        if not members:
            continue
        angle = np.concatenate([m["target_theta2"] for m in members])
        for low, high in ANGLE_BANDS:
            inside = (angle >= low) & (angle < high)
            entry: dict[str, Any] = {"agent": row, "band": [low, high], "episodes": int(inside.sum())}
            for name in ("success_0.1rad", "success_0.01rad"):
                values = np.concatenate([m[name] for m in members])[inside]
                entry[name] = float(values.mean()) if values.size else math.nan
            out.append(entry)
    return out


def shrunk_tasks(n: int, scale: float) -> tuple[torch.Tensor, torch.Tensor]:
    x, target = cg.tasks_tensor(n, ANALYSIS_SEED)
    x[:, :2] = target - scale * cg.wrap(target - x[:, :2])
    return x, target


def contraction(folder: Path, n: int) -> list[dict[str, float]]:
    agent = SB3Agent.load(folder)
    cycle = cg.TorchCycle(Underactuated2RCycleEnv(**agent.cycle_env_kwargs))
    rows = []
    for scale in SCALES:
        x, target = shrunk_tasks(n, scale)
        with torch.no_grad():
            action = cg.deterministic_action(agent.model, cycle.observation(x, target))
            end, _, _ = cycle.run(x, target, action, substeps=8, exact=True)
        ratio = (cycle.distance(end, target) / cycle.distance(x, target)).numpy()
        rows.append({
            "scale": scale,
            "start_distance_median": float(cycle.distance(x, target).median()),
            "ratio_p10": float(np.quantile(ratio, 0.1)),
            "ratio_median": float(np.median(ratio)),
            "ratio_p90": float(np.quantile(ratio, 0.9)),
            "fraction_below_half": float(np.mean(ratio < 0.5)),
            "action_norm_median": float(action.norm(dim=1).median()),
        })  # fmt: skip
    return rows


def expert_maneuvers(n: int) -> list[dict[str, float]]:
    cycle = cg.TorchCycle(Underactuated2RCycleEnv(**cg.ENV_KWARGS))
    teacher = imitation.Teacher()
    import gymnasium as gym

    env = gym.make("Underactuated2R-v0")
    rows = []
    for scale in SCALES:
        x, target = shrunk_tasks(n, scale)
        labels = []
        for i in range(n):
            obs, _ = env.reset(options={"initial_state": x[i].tolist(), "target": target[i].tolist()})
            label = teacher.expert_label(obs)
            labels.append(np.full(8, np.nan) if label is None else label)
        data = {"x": x, "target": target, "labels": torch.tensor(np.array(labels))}
        keep = torch.isfinite(data["labels"]).all(dim=1)
        v = cg.label_actions(cycle, {k: t[keep] for k, t in data.items()})
        rows.append({
            "scale": scale,
            "labelled": int(keep.sum()),
            "action_norm_median": float(v.norm(dim=1).median()),
            "action_norm_p10": float(v.norm(dim=1).quantile(0.1)),
        })  # fmt: skip
    env.close()
    return rows


def local_descent(n: int, steps: int) -> dict[str, Any]:
    cycle = cg.TorchCycle(Underactuated2RCycleEnv(**cg.ENV_KWARGS))
    x, target = shrunk_tasks(n, 1.0)
    action = torch.zeros(n, 6, dtype=torch.float64, requires_grad=True)
    optimizer = torch.optim.Adam([action], lr=0.01)
    hp = cg.Hyperparameters()
    for _ in range(steps):
        end, torques, _ = cycle.run(x, target, action, substeps=1)
        excess = torch.relu(torques.abs() / cycle.torque_limit - hp.torque_margin)
        loss = torch.log(cycle.distance(end, target) + hp.floor).sum() + hp.torque_weight * (excess**2).mean(1).sum()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    with torch.no_grad():
        end, _, _ = cycle.run(x, target, action, substeps=8, exact=True)
        d0, d1 = cycle.distance(x, target).numpy(), cycle.distance(end, target).numpy()
    return {
        "states": n,
        "steps": steps,
        "start_distance_median": float(np.median(d0)),
        "end_distance_p10": float(np.quantile(d1, 0.1)),
        "end_distance_median": float(np.median(d1)),
        "end_distance_p90": float(np.quantile(d1, 0.9)),
        "fraction_below_0.01": float(np.mean(d1 < 0.01)),
    }


def markdown(data: dict[str, Any], command: str) -> str:
    lines = [
        "# Learned iterative steering (cycle-level agents)",
        "",
        f"`{command}`. Agents: `baselines/models/apg_cycle/seed*/` (`python baselines/cycle_gradient.py`),"
        " `apg_ppo_cycle/seed*/` (`python baselines/finetune_cycle.py`) and `loop_cycle/seed*/`"
        " (`python baselines/loop_steering.py`),",
        f"loaded with `SB3Agent.load` and run on `Underactuated2R-v0` on `random_suite({data['n_tasks']}, "
        f"seed={EVALUATION_SEED})` (10 s).",
        "",
        "## Success at each tolerance",
        "",
        "| agent | "
        + " | ".join(f"{p:g} rad, {v:g} rad/s" for p, v in imitation.TOLERANCES)
        + " | median final error (rad) |",
        "|---|" + "---:|" * (len(imitation.TOLERANCES) + 1),
    ]
    for seed, row in data["evaluation"].items():
        cells = [f"{100 * t['success_rate']:.0f} %" for t in row["tolerances"]]
        lines.append(f"| {seed} | " + " | ".join(cells) + f" | {row['final_error_median']:.3g} |")
    if data["evaluation"]:
        start = next(iter(data["evaluation"].values()))["start_error_median"]
        lines += ["", f"Median start error: {start:.3g} rad."]
    lines += [
        "",
        "## Interquartile means over seeds and episodes",
        "",
        f"IQM with 95 % stratified bootstrap intervals (`rliable`, {data['bootstrap_reps']} resamples) over all"
        " (seed, episode) pairs of the evaluation suite.",
        "",
        "| agent | seeds × episodes | final error (rad) | success at 0.1 rad | success at 0.01 rad |",
        "|---|---:|---:|---:|---:|",
    ]
    for e in data["iqm"]:
        fe, s1, s2 = e["final_error"], e["success_0.1rad"], e["success_0.01rad"]
        lines.append(
            f"| {e['agent']} | {e['seeds']} × {e['episodes']} | {fe[0]:.3g} [{fe[1]:.3g}, {fe[2]:.3g}] "
            f"| {s1[0]:.0%} [{s1[1]:.0%}, {s1[2]:.0%}] | {s2[0]:.0%} [{s2[1]:.0%}, {s2[2]:.0%}] |"
        )
    lines += [
        "",
        "## Success by the target's passive-joint angle",
        "",
        "All seeds' episodes of each agent, by the band of the target's `|theta2|` that holds it: the loop"
        f" family's branches meet at pi/2 (a singular band) and at `BRANCH_SWITCH` = {BRANCH_SWITCH:g} rad.",
        "",
        "| agent | target abs(theta2) (rad) | episodes | success at 0.1 rad | success at 0.01 rad |",
        "|---|---|---:|---:|---:|",
    ]
    for e in data["by_angle"]:
        low, high = e["band"]
        lines.append(
            f"| {e['agent']} | {low:.2f} to {high:.2f} | {e['episodes']} | {e['success_0.1rad']:.0%} "
            f"| {e['success_0.01rad']:.0%} |"
        )
    lines += [
        "",
        "## How the missed episodes end",
        "",
        "All seeds' episodes of each agent that miss 0.01 rad, by how they end: *ran away* if the passive"
        f" joint turns faster than {RUNAWAY_SPEED:g} rad/s at a later cycle start (the loops start at rest),"
        " else *within 0.1 rad* or *further*. Beside them, the median position"
        " error after the first cycle, of the episodes that converge and of those that miss.",
        "",
        "| agent | episodes | missed | ran away | within 0.1 rad | further | first-cycle error, converged (rad)"
        " | first-cycle error, missed (rad) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for e in data["failure_modes"]:
        lines.append(
            f"| {e['agent']} | {e['episodes']} | {e['failed']} | {e['ran_away']} | {e['ended_within_0.1rad']} "
            f"| {e['other']} | {e['first_cycle_error_median_success']:.3g} | {e['first_cycle_error_median_failed']:.3g} |"
        )
    lines += [
        "",
        "## One-cycle contraction by error size",
        "",
        f"{data['contraction_states']} rest tasks per size (development seed {ANALYSIS_SEED}), errors times the factor;"
        " ratio = cycle-end distance / start distance.",
        "",
        "| agent | error factor | start distance (median) | ratio p10 / median / p90 | ratio < 0.5 | median action norm |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for seed, rows in data["contraction"].items():
        for r in rows:
            lines.append(
                f"| {seed} | {r['scale']:g} | {r['start_distance_median']:.3g} | {r['ratio_p10']:.2f} / "
                f"{r['ratio_median']:.2f} / {r['ratio_p90']:.2f} | {100 * r['fraction_below_half']:.0f} % "
                f"| {r['action_norm_median']:.3f} |"
            )
    lines += [
        "",
        "## The expert's maneuver against the error",
        "",
        "The expert's one-cycle solution at the same tasks, as an action of the policy (its null-space part).",
        "",
        "| error factor | labelled | median action norm | p10 action norm |",
        "|---:|---:|---:|---:|",
    ]
    for r in data["expert"]:
        lines.append(
            f"| {r['scale']:g} | {r['labelled']} | {r['action_norm_median']:.3f} | {r['action_norm_p10']:.3f} |"
        )
    d = data["local_descent"]
    lines += [
        "",
        "## Local descent per state",
        "",
        f"Adam on each state's own action ({d['states']} rest tasks, {d['steps']} steps from the zero action, the"
        " training loss): median start distance"
        f" {d['start_distance_median']:.3g}; end distance p10 / median / p90 {d['end_distance_p10']:.3g} /"
        f" {d['end_distance_median']:.3g} / {d['end_distance_p90']:.3g}; below 0.01: {100 * d['fraction_below_0.01']:.0f} %.",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="5 tasks, 50 states, 20 descent steps (smoke run)")
    parser.add_argument("--models", type=Path, default=MODELS, help="folder of the agent rows' seed folders")
    parser.add_argument("--name", default="learned_steering", help="results file stem")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    n_tasks, n_states, labels, descent = (5, 50, 5, 20) if args.quick else (100, 1000, 100, 300)
    folders = [
        p for row in AGENT_ROWS for p in sorted((args.models / row).glob("seed*")) if (p / "model.zip").is_file()
    ]
    command = " ".join(["python benchmarks/learned_steering.py", *(sys.argv[1:] if argv is None else argv)])
    names = [f"{p.parent.name}/{p.name}" for p in folders]
    runs = dict(zip(names, (evaluation(p, n_tasks) for p in folders), strict=True))
    per_seed = {name: run[1] for name, run in runs.items()}
    reps = compare.QUICK_BOOTSTRAP_REPS if args.quick else compare.BOOTSTRAP_REPS
    data: dict[str, Any] = {
        "command": command,
        "n_tasks": n_tasks,
        "contraction_states": n_states,
        "evaluation": {name: run[0] for name, run in runs.items()},
        "contraction": {f"{p.parent.name}/{p.name}": contraction(p, n_states) for p in folders},
        "episodes": per_seed,
        "bootstrap_reps": reps,
        "iqm": interquartile_means(per_seed, reps),
        "by_angle": success_by_angle(per_seed),
        "failure_modes": failure_modes(per_seed),
        "expert": expert_maneuvers(labels),
        "local_descent": local_descent(n_states // 4 if not args.quick else 8, descent),
    }
    write_results(args.name, markdown(data, command), data)
    print(markdown(data, command))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
