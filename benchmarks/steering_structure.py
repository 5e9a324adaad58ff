"""Why a learned cycle policy must be precise: the sign of small maneuvers, and the action precision one cycle needs.

    python benchmarks/steering_structure.py           # 16 configurations x 400 directions; 100 expert labels
    python benchmarks/steering_structure.py --quick   # a smoke run

1. **Small maneuvers push the passive joint one way only.** From rest at the target,
   ``Underactuated2RCycle-v0`` (``joint1_to_target=True``) runs the action ``eps * v``
   for random unit directions ``v`` of its null-space coordinates; joint 1 returns to its
   target, and the passive joint's end displacement ``e2`` and end speed ``dtheta2``
   scale as ``eps^2`` with one sign for every direction: the sign of ``sin(2 theta2)``
   up to the configuration's own factor. A rest-to-rest correction of the passive joint
   in the other direction, or one that ends at rest, is out of reach of small maneuvers:
   it needs a maneuver of finite size whose higher-order terms cancel.
2. **What that costs a learned policy.** At rest tasks whose errors are shrunk to 0.01 of
   the default distribution's (development seed 7777), the expert's one-cycle solution is
   a maneuver of finite size. Projected onto the policy's action coordinates it is polished
   by Gauss-Newton on the env's own execution (least-norm steps, ``POLISH_ITERATIONS``)
   into an exact solution of the cycle env. Perturbing it by ``delta`` in a random unit direction moves
   the cycle-end state (errors and weighted speeds) by ``gain * delta``; landing inside the 0.01 rad tolerance needs
   an action error below ``0.01 / gain``. The committed ``apg_cycle`` policies' action
   error at the same states (distance to the expert's solution) is reported beside it.

Writes ``benchmarks/results/steering_structure.{md,json}``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "baselines"))
sys.path.insert(0, str(ROOT / "benchmarks"))

import cycle_gradient as cg  # noqa: E402  (baselines/cycle_gradient.py: the torch cycle and the task tensors)
import imitation  # noqa: E402  (baselines/imitation.py: the expert as a teacher)

import underactuated2r  # noqa: E402, F401  (registers the envs)
from underactuated2r import CYCLE_ENV_ID  # noqa: E402
from underactuated2r.envs.cycle import Underactuated2RCycleEnv  # noqa: E402
from underactuated2r.evaluation.agents import SB3Agent  # noqa: E402
from underactuated2r.metrics import wrap_angle  # noqa: E402

from common import write_results  # noqa: E402

ANALYSIS_SEED = 7777
EPSILONS = (0.003, 0.01, 0.03)
ERROR_SCALE = 0.01
PERTURBATION = 1e-3
TOLERANCE = 0.01
POLISH_ITERATIONS = 8
DAMPINGS = (1e-8, 1e-5, 1e-3, 1e-1)


def end_residual(cycle: cg.TorchCycle, x: torch.Tensor, target: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """The cycle-end error ``(B, 4)``: wrapped joint errors and weighted speeds, on the env's exact execution."""
    end, _, _ = cycle.run(x, target, v, substeps=8, exact=True)
    return torch.cat([cg.wrap(target - end[:, :2]), cycle.end_speed_weight * end[:, 2:]], dim=1)


def polish(cycle: cg.TorchCycle, x: torch.Tensor, target: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Least-norm Gauss-Newton steps on each task's own residual, from the projected expert solution.

    The Jacobians are forward differences, every task and coordinate in one batched rollout.
    """
    v, k = v.clone(), v.shape[1]
    step = 1e-6
    with torch.no_grad():
        for _ in range(POLISH_ITERATIONS):
            probes = torch.cat([v[:, None, :], v[:, None, :] + step * torch.eye(k, dtype=v.dtype)], dim=1)
            flat = probes.reshape(-1, k)
            r = end_residual(cycle, x.repeat_interleave(k + 1, 0), target.repeat_interleave(k + 1, 0), flat)
            r = r.reshape(v.shape[0], k + 1, -1)
            jacobian = ((r[:, 1:] - r[:, :1]) / step).transpose(1, 2)  # (B, 4, k)
            current = r[:, 0].norm(dim=1)
            # Levenberg-Marquardt: of a few dampings, each task keeps the step that lowers its residual most.
            jtj, jtr = jacobian.transpose(1, 2) @ jacobian, jacobian.transpose(1, 2) @ r[:, 0, :, None]
            steps = [
                -torch.linalg.solve(jtj + damping * torch.eye(k, dtype=v.dtype), jtr)[..., 0] for damping in DAMPINGS
            ]
            trials = torch.stack([v + d for d in steps], dim=1)  # (B, n_damping, k)
            n_trials = trials.shape[1]
            tried = end_residual(
                cycle, x.repeat_interleave(n_trials, 0), target.repeat_interleave(n_trials, 0), trials.reshape(-1, k)
            ).reshape(v.shape[0], n_trials, -1)
            norms = tried.norm(dim=2)
            best = norms.argmin(dim=1)
            improved = norms[torch.arange(v.shape[0]), best] < current
            v = torch.where(improved[:, None], trials[torch.arange(v.shape[0]), best], v)
    return v.clamp(-1.0, 1.0)


def configurations(n: int) -> list[float]:
    """``n`` passive-joint angles, the same number in each quadrant, 0.3 rad clear of the singular multiples of pi/2."""
    per_quadrant = max(1, n // 4)
    offsets = np.linspace(0.3, 0.5 * math.pi - 0.3, per_quadrant)
    return [float(start + o) for start in (-math.pi, -0.5 * math.pi, 0.0, 0.5 * math.pi) for o in offsets]


def small_maneuvers(theta2: float, n_directions: int, rng: np.random.Generator) -> dict[str, Any]:
    env = gym.make(CYCLE_ENV_ID, **cg.ENV_KWARGS)
    directions = rng.normal(size=(n_directions, env.action_space.shape[0]))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    row: dict[str, Any] = {"theta2": theta2, "sign_sin_2theta2": int(np.sign(math.sin(2 * theta2)))}
    for eps in EPSILONS:
        displacement, speed, joint1 = [], [], []
        for v in directions:
            env.reset(seed=0, options={"initial_state": [0.0, theta2, 0.0, 0.0], "target": [0.0, theta2]})
            _, _, _, _, info = env.step((eps * v).astype(np.float32))
            end = info["state"]
            displacement.append(wrap_angle(end[1] - theta2) / eps**2)
            speed.append(end[3] / eps**2)
            joint1.append(abs(wrap_angle(end[0])))
        displacement, speed = np.asarray(displacement), np.asarray(speed)
        row[f"eps{eps:g}"] = {
            "displacement_over_eps2": [float(displacement.min()), float(displacement.max())],
            "speed_over_eps2": [float(speed.min()), float(speed.max())],
            "one_sign": bool(
                (np.all(displacement > 0) or np.all(displacement < 0)) and (np.all(speed > 0) or np.all(speed < 0))
            ),
            "sign": int(np.sign(np.median(speed))),
            "joint1_end_error_max": float(max(joint1)),
        }
    env.close()
    return row


def precision_needed(n: int, rng: np.random.Generator) -> dict[str, Any]:
    cycle = cg.TorchCycle(Underactuated2RCycleEnv(**cg.ENV_KWARGS))
    x, target = cg.tasks_tensor(n, ANALYSIS_SEED)
    x[:, :2] = target - ERROR_SCALE * cg.wrap(target - x[:, :2])
    teacher = imitation.Teacher()
    env = gym.make("Underactuated2R-v0")
    labels = []
    for i in range(n):
        obs, _ = env.reset(options={"initial_state": x[i].tolist(), "target": target[i].tolist()})
        label = teacher.expert_label(obs)
        labels.append(np.full(cycle.samples.shape[1], np.nan) if label is None else label)
    env.close()
    data = {"x": x, "target": target, "labels": torch.tensor(np.array(labels))}
    keep = torch.isfinite(data["labels"]).all(dim=1) & (data["labels"].abs().sum(dim=1) > 0)
    data = {k: t[keep] for k, t in data.items()}
    projected = cg.label_actions(cycle, data)
    with torch.no_grad():
        end, _, _ = cycle.run(data["x"], data["target"], projected, substeps=8, exact=True)
        projected_distance = cycle.distance(end, data["target"])
    v = polish(cycle, data["x"], data["target"], projected)
    with torch.no_grad():
        base, _, _ = cycle.run(data["x"], data["target"], v, substeps=8, exact=True)
        base_distance = cycle.distance(base, data["target"])
        direction = torch.tensor(rng.normal(size=tuple(v.shape)))
        direction /= direction.norm(dim=1, keepdim=True)
        residual = end_residual(cycle, data["x"], data["target"], v)
        moved = end_residual(cycle, data["x"], data["target"], v + PERTURBATION * direction)
        gain = (moved - residual).norm(dim=1) / PERTURBATION  # |J u|: how far the cycle end moves
    start = cycle.distance(data["x"], data["target"])
    out: dict[str, Any] = {
        "tasks": n,
        "labelled": int(keep.sum()),
        "start_distance_median": float(start.median()),
        "projected_end_distance_median": float(projected_distance.median()),
        "expert_end_distance_median": float(base_distance.median()),
        "polish_change_median": float((v - projected).norm(dim=1).median()),
        "maneuver_norm_median": float(v.norm(dim=1).median()),
        "gain_median": float(gain.median()),
        "gain_p90": float(gain.quantile(0.9)),
        "precision_needed_median": float(TOLERANCE / gain.median()),
        "agents": [],
    }
    for folder in sorted((ROOT / "baselines" / "models" / "apg_cycle").glob("seed*")):
        agent = SB3Agent.load(folder)
        with torch.no_grad():
            action = cg.deterministic_action(agent.model, cycle.observation(data["x"], data["target"]))
            end, _, _ = cycle.run(data["x"], data["target"], action, substeps=8, exact=True)
        error = (action - v).norm(dim=1)
        out["agents"].append({
            "agent": f"apg_cycle/{folder.name}",
            "action_error_median": float(error.median()),
            "end_distance_median": float(cycle.distance(end, data["target"]).median()),
        })  # fmt: skip
    return out


def markdown(data: dict[str, Any], command: str) -> str:
    lines = [
        "# The structure a learned cycle policy meets",
        "",
        f"`{command}`.",
        "",
        "## Small maneuvers from rest push the passive joint one way",
        "",
        f"`Underactuated2RCycle-v0` (`joint1_to_target=True`) from rest at the target, action `eps * v` for"
        f" {data['directions']} random unit directions `v`. Columns: the range over the directions of the passive"
        " joint's end displacement and end speed divided by `eps^2`, and whether each has one sign for every"
        " direction.",
        "",
        "| theta2 (rad) | sign of sin(2 theta2) | eps | e2 / eps^2 (min, max) | dtheta2 / eps^2 (min, max) | one sign |"
        " joint-1 end error max (rad) |",
        "|---:|---:|---:|---|---|---|---:|",
    ]
    for row in data["small_maneuvers"]:
        for eps in EPSILONS:
            cell = row[f"eps{eps:g}"]
            d, s = cell["displacement_over_eps2"], cell["speed_over_eps2"]
            lines.append(
                f"| {row['theta2']:.3f} | {row['sign_sin_2theta2']:+d} | {eps:g} | {d[0]:+.3g}, {d[1]:+.3g} |"
                f" {s[0]:+.3g}, {s[1]:+.3g} | {'yes' if cell['one_sign'] else 'no'} |"
                f" {cell['joint1_end_error_max']:.1e} |"
            )
    one_sign = sum(row[f"eps{eps:g}"]["one_sign"] for row in data["small_maneuvers"] for eps in EPSILONS)
    cells = len(data["small_maneuvers"]) * len(EPSILONS)
    agree = sum(
        row[f"eps{eps:g}"]["sign"] == row["sign_sin_2theta2"] for row in data["small_maneuvers"] for eps in EPSILONS
    )
    p = data["precision"]
    lines += [
        "",
        f"One sign in {one_sign} of {cells} (configuration, eps) cells; the sign is that of sin(2 theta2) in {agree}"
        f" of {cells}.",
        "",
        "## The action precision one cycle needs near the target",
        "",
        f"{p['labelled']} of {p['tasks']} rest tasks (errors x {ERROR_SCALE:g} of the default distribution's,"
        f" development seed {ANALYSIS_SEED}) with an expert one-cycle solution; median start distance"
        f" {p['start_distance_median']:.3g}. Projected onto the action coordinates and run open loop, the expert's"
        f" solution ends at a median distance {p['projected_end_distance_median']:.2g}; polished"
        f" (median change {p['polish_change_median']:.2g} action units) it ends at {p['expert_end_distance_median']:.2g}.",
        "",
        "| quantity | value |",
        "|---|---:|",
        f"| expert maneuver size, median `|v|` (action units) | {p['maneuver_norm_median']:.3f} |",
        f"| gain: cycle-end displacement per unit of action error, median (p90) | {p['gain_median']:.3g}"
        f" ({p['gain_p90']:.3g}) |",
        f"| action error that lands within {TOLERANCE:g} rad, median task | {p['precision_needed_median']:.2g} |",
        "",
        "| policy | action error vs the expert's solution, median | cycle-end distance, median |",
        "|---|---:|---:|",
    ]
    for agent in p["agents"]:
        lines.append(f"| {agent['agent']} | {agent['action_error_median']:.3g} | {agent['end_distance_median']:.3g} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="4 configurations, 20 directions, 10 tasks")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    rng = np.random.default_rng(ANALYSIS_SEED)
    n_config, n_directions, n_tasks = (4, 20, 10) if args.quick else (16, 400, 100)
    data: dict[str, Any] = {
        "directions": n_directions,
        "small_maneuvers": [small_maneuvers(t, n_directions, rng) for t in configurations(n_config)],
        "precision": precision_needed(n_tasks, rng),
    }
    command = "python benchmarks/steering_structure.py" + (" --quick" if args.quick else "")
    write_results("steering_structure", markdown(data, command), data)
    return 0


if __name__ == "__main__":
    sys.exit(main())
