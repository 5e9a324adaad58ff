"""Loop steering at longer periods: what the time scale changes, for the exact loops and for the committed policies.

    python benchmarks/loop_periods.py           # 400 targets near the branch switch, 200 tasks, every loop_cycle seed
    python benchmarks/loop_periods.py --quick   # a smoke run (not written to results/)

The arm has no gravity and, by default, no friction, so its dynamics are invariant under a
change of time scale. The cycle env's input is ``u(s) = basis(s) . (action *
coefficient_scale) / T^2`` in ``s = t / T``, and its joint-1 landing depends on the start
speed only through ``T dtheta1``. One action from one rest state therefore gives the same
path in ``s`` at every period ``T``, with speeds scaled by ``1 / T`` and torques by
``1 / T^2``. A longer period changes two things only: the torque limit, which for the
maneuver of the 1.25 s period is ``5 (T / 1.25)^2`` N m, and the cycles that fit in the
10 s episode. A policy trained at 1.25 s runs at ``T`` exactly as at 1.25 s once its
observed speeds are multiplied by ``T / 1.25``. Two measurements:

1. **The exact loop family, near the branch switch.** The loops and least-norm gains of
   ``baselines/loop_labels.py`` (the committed ``loop_family.pt``), ``L + G eps`` iterated for
   8 cycles from rest tasks whose errors are shrunk to 1 %, on targets with ``|theta2|`` in
   2.2 to 2.9 rad (``BRANCH_SWITCH`` = 2.53), at 1.25, 1.6 and 2.0 s. Per 0.1 rad band:
   success at 0.01 rad and the first cycle's median planned peak torque. This separates
   the bands that fail for lack of torque (they recover at a longer period) from those
   that fail through the first order's geometry (they do not).
2. **The committed policies at a longer period.** Each ``baselines/models/loop_cycle/seed*``
   policy on the cycle env at 1.25 and 1.6 s, its observed speeds scaled by ``T / 1.25``,
   from 200 development rest tasks (generator seed 1000): success at 0.01 and 0.1 rad after
   8 cycles and after the cycles that fit in 10 s, by target band, and the share of
   episodes in which some cycle planned a torque beyond the limit.

Development seeds only. Writes ``benchmarks/results/loop_periods.{md,json}``.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path
from typing import Any

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "baselines"))
sys.path.insert(0, str(ROOT / "benchmarks"))

import cycle_gradient as cg  # noqa: E402
import loop_labels as ll  # noqa: E402
import loop_steering as ls  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402

from underactuated2r.envs.cycle import Underactuated2RCycleEnv  # noqa: E402

from common import write_results  # noqa: E402

#: Generator seeds of the targets (section 1) and of the policies' tasks (section 2): development seeds.
FAMILY_SEED, POLICY_SEED = 7777, 1000
TRAINED_PERIOD = cg.LOOP_ENV_KWARGS["period"]
FAMILY_PERIODS = (TRAINED_PERIOD, 1.6, 2.0)
POLICY_PERIODS = (TRAINED_PERIOD, 1.6)
ERROR_SCALE = 0.01
CYCLES = 8
EPISODE_S = 10.0
FAMILY_BANDS = tuple((round(2.2 + 0.1 * i, 1), round(2.3 + 0.1 * i, 1)) for i in range(7))
POLICY_BANDS = ((0.0, 0.5 * math.pi), (0.5 * math.pi, 2.3), (2.3, 2.6), (2.6, math.pi))


def cycle_at(period: float) -> cg.TorchCycle:
    return cg.TorchCycle(Underactuated2RCycleEnv(**{**cg.LOOP_ENV_KWARGS, "period": period}))


@torch.no_grad()
def family_near_switch(family: ll.LoopFamily, n: int) -> list[dict[str, Any]]:
    candidates = 10 * n
    x0, target = cg.tasks_tensor(candidates, FAMILY_SEED)
    magnitude = target[:, 1].abs()
    keep = torch.nonzero((magnitude > FAMILY_BANDS[0][0]) & (magnitude < FAMILY_BANDS[-1][1])).flatten()[:n]
    x0, target, magnitude = x0[keep], target[keep], magnitude[keep]
    x0[:, :2] = target - ERROR_SCALE * cg.wrap(target - x0[:, :2])
    rows = []
    for period in FAMILY_PERIODS:
        cycle = cycle_at(period)
        loop, _ = family.at(cycle, target[:, 1], iterations=10)
        _, gain = ll.first_order_gain(cycle, loop, target[:, 1])
        x, first_peak = x0.clone(), None
        for _ in range(CYCLES):
            eps = torch.cat([cg.wrap(target - x[:, :2]), cycle.end_speed_weight * x[:, 2:]], dim=1)
            end, torques, _ = cycle.run(x, target, loop + (gain @ eps[:, :, None])[:, :, 0], 8, exact=True)
            x = torch.where(torch.isfinite(end).all(dim=1, keepdim=True), end, x)
            if first_peak is None:
                first_peak = torques.abs().nan_to_num(math.inf).max(dim=1).values
        success = cycle.success(x, target, 0.01, 0.05)
        for low, high in FAMILY_BANDS:
            inside = (magnitude >= low) & (magnitude < high)
            rows.append({
                "period": period, "band": [low, high], "targets": int(inside.sum()),
                "success": float(success[inside].double().mean()) if bool(inside.any()) else math.nan,
                "first_peak_torque_median": float(first_peak[inside].median()) if bool(inside.any()) else math.nan,
            })  # fmt: skip
    return rows


@torch.no_grad()
def policy_at_period(model: PPO, period: float, n: int) -> dict[str, Any]:
    cycle = cycle_at(period)
    x, target = cg.tasks_tensor(n, POLICY_SEED)
    magnitude = target[:, 1].abs()
    fit = min(CYCLES, int(EPISODE_S / period + 1e-9))
    clipped = torch.zeros(n, dtype=torch.bool)
    out: dict[str, Any] = {"period": period, "cycles_in_10s": fit}
    for k in range(1, CYCLES + 1):
        obs = cycle.observation(x, target)
        obs[:, 4:6] *= period / TRAINED_PERIOD  # the speeds of the 1.25 s maneuver this one is a slower copy of
        end, torques, _ = cycle.run(x, target, cg.deterministic_action(model, obs), 8, exact=True)
        x = torch.where(torch.isfinite(end).all(dim=1, keepdim=True), end, x)
        clipped |= torques.abs().nan_to_num(math.inf).max(dim=1).values > cycle.torque_limit
        labels = (["in_10s"] if k == fit else []) + ([f"after_{CYCLES}"] if k == CYCLES else [])
        fine, coarse = cycle.success(x, target, 0.01, 0.05), cycle.success(x, target, 0.1, 0.2)
        for label in labels:
            out[f"success_0.01_{label}"] = float(fine.double().mean())
            out[f"success_0.1_{label}"] = float(coarse.double().mean())
            out[f"bands_0.01_{label}"] = [
                float(fine[(magnitude >= low) & (magnitude < high)].double().mean()) for low, high in POLICY_BANDS
            ]
    out["clipped_episodes"] = float(clipped.double().mean())
    return out


def percent(value: float) -> str:
    return "—" if math.isnan(value) else f"{value:.0%}"


def markdown(data: dict[str, Any], command: str) -> str:
    lines = [
        "# Loop steering at longer periods",
        "",
        f"`{command}`. `Underactuated2RCycle-v0` with `{data['env_kwargs']}` and the period varied. Without gravity or "
        "friction one action gives the same path at every period in scaled time, torques times `1 / T^2`: a longer "
        "period removes torque clipping and leaves everything else as it was.",
        "",
        "## The exact loop family near the branch switch",
        "",
        f"`L + G eps` of the committed loop family, {CYCLES} cycles from rest tasks with errors shrunk to "
        f"{ERROR_SCALE:.0%} (development seed {FAMILY_SEED}); success at 0.01 rad / first cycle's median planned peak "
        "torque (N m), by the target's `|theta2|`.",
        "",
        "| target abs(theta2) (rad) | targets | " + " | ".join(f"{p:g} s" for p in FAMILY_PERIODS) + " |",
        "|---|---:|" + "---:|" * len(FAMILY_PERIODS),
    ]
    for low, high in FAMILY_BANDS:
        cells = [r for r in data["family"] if r["band"] == [low, high]]
        lines.append(
            f"| {low:.1f} to {high:.1f} | {cells[0]['targets']} | "
            + " | ".join(f"{percent(r['success'])} / {r['first_peak_torque_median']:.2f}" for r in cells)
            + " |"
        )
    bands = " | ".join(f"{low:.2f} to {high:.2f}" for low, high in POLICY_BANDS)
    lines += [
        "",
        "## The committed policies at a longer period",
        "",
        f"Each `loop_cycle` seed (trained at {TRAINED_PERIOD:g} s) with its observed speeds times `T / "
        f"{TRAINED_PERIOD:g}`, from {data['policy_tasks']} development rest tasks (seed {POLICY_SEED}). Success at "
        f"0.01 rad / 0.1 rad after {CYCLES} cycles and after the cycles that fit in 10 s; success at 0.01 rad after "
        f"{CYCLES} cycles by the target's `|theta2|` (rad); episodes in which some cycle planned a torque beyond the limit.",
        "",
        f"| seed | period (s) | after {CYCLES} cycles | in 10 s (cycles) | {bands} | clipped episodes |",
        "|---|---:|---:|---:|" + "---:|" * len(POLICY_BANDS) + "---:|",
    ]
    after = f"after_{CYCLES}"
    for row in data["policies"]:
        lines.append(
            f"| {row['seed']} | {row['period']:g} | {row[f'success_0.01_{after}']:.1%} / {row[f'success_0.1_{after}']:.1%} "
            f"| {row['success_0.01_in_10s']:.1%} / {row['success_0.1_in_10s']:.1%} ({row['cycles_in_10s']}) | "
            + " | ".join(percent(b) for b in row[f"bands_0.01_{after}"])
            + f" | {row['clipped_episodes']:.0%} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="14 targets, 8 tasks, one seed")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    n_targets, n_tasks = (14, 8) if args.quick else (400, 200)
    family = ls.family_for(cycle_at(TRAINED_PERIOD), ls.MODELS / "loop_cycle")
    seeds = sorted((ls.MODELS / "loop_cycle").glob("seed*/model.zip"))[: 1 if args.quick else None]
    policies = []
    for path in seeds:
        model = PPO.load(path, device="cpu")
        for period in POLICY_PERIODS:
            policies.append({"seed": path.parent.name, **policy_at_period(model, period, n_tasks)})
    data = {
        "env_kwargs": dict(cg.LOOP_ENV_KWARGS),
        "family": family_near_switch(family, n_targets),
        "policy_tasks": n_tasks,
        "policies": policies,
    }
    command = "python benchmarks/loop_periods.py" + (" --quick" if args.quick else "")
    # a smoke run must not overwrite the published results
    write_results("loop_periods", markdown(data, command), data, Path(tempfile.gettempdir()) if args.quick else None)
    print(markdown(data, command))
    return 0


if __name__ == "__main__":
    sys.exit(main())
