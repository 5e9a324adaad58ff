"""Branch-consistent cycle labels by continuation from full-size zero-displacement loops.

    python baselines/loop_labels.py --tasks 4000 --seed 0     # writes a label file and prints its summary

From rest at the target every small maneuver pushes the passive joint one way
(``benchmarks/steering_structure.py``), so a correction of a small error on the other side,
or any correction that must end at rest, is a maneuver of finite size. Its size does not
shrink with the error: the expert's least-effort choice among such maneuvers jumps between
branches, and a network cannot regress it. This module builds labels on one branch:

1. **Loops.** For each passive-joint angle ``theta2`` of the target a *loop*: an action of
   ``Underactuated2RCycle-v0`` (``joint1_to_target=True``) that starts and ends at rest
   at the target. It is found once, at a few angles, from the expert's solution for an
   error of 1e-3 rad; of the loops near it, the one whose first-order correction of a small
   error contracts best is kept, and followed along ``theta2`` by continuation. The arm's mirror
   symmetry, ``(theta1, theta2, u) -> (-theta1, -theta2, -u)``, gives the loop at
   ``-theta2`` as minus the loop at ``theta2``.
2. **Labels.** For a cycle-start state, the error (and the speed) is scaled from 0 to its
   value in ``STEPS`` steps; at each step the action is corrected to end the passive joint
   at rest at its target, starting from the previous step's. The first step is the loop.
3. **Subgoals.** Where that path folds (large errors, and the folded arm, whose loops need
   most of the torque budget), the same continuation towards a passive-joint target part of
   the way there gives a cycle that ends at rest nearer the target; the next cycle's error is
   smaller, and its label usually direct.
4. **A subgoal schedule.** Subgoals tried only where the direct label fails make the labels
   jump at the edge of that region. ``schedule=(reach, floor)`` instead aims every label at
   the passive-joint subgoal ``scheduled_fraction`` of the way: all of it within ``reach``
   (rad) of the target, falling continuously towards ``floor`` for larger errors, so the
   labels stay continuous in the state wherever the path does not fold.

Every correction is a least-norm Gauss-Newton step on the passive joint's end state (joint 1
is landed by the executor's ``joint1_corrections``), with forward-difference Jacobians, all
states and coordinates in one batched torch rollout, and of a few dampings the step that
lowers the residual most. The labels are thus continuous in the state, where the path from
the loop does not fold. A label is kept only where the residual is below ``TOLERANCE`` and
the action lies in the box.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import cycle_gradient as cg
import numpy as np
import torch

from underactuated2r.evaluation.loop_policy import BRANCH_SWITCH

__all__ = [
    "LoopFamily",
    "check_schedule",
    "continuation_labels",
    "loop_family",
    "passive_subgoal",
    "scheduled_fraction",
    "solve_passive",
]

DAMPINGS = (1e-10, 1e-6, 1e-3, 1e-1)
STEPS = 10
TOLERANCE = 1e-5
#: The second branch's grid starts this far (rad) beyond the switch, so that the loop at the switch is the first branch's.
SWITCH_GAP = 1e-9
#: Seeds of the loop families (rad) and the ranges of theta2 each one covers, for theta2 > 0. The
#: folded arm needs two: the family from 1.97 rad grows past the torque budget beyond ``BRANCH_SWITCH``.
SEGMENTS = (
    (0.785, 0.2, 0.5 * math.pi - 0.2), (1.97, 0.5 * math.pi + 0.2, BRANCH_SWITCH), (2.8, BRANCH_SWITCH + SWITCH_GAP, math.pi - 0.2),
)  # fmt: skip
GRID_POINTS = 41
#: Largest loop (action norm) a conditioned seed may be: larger loops are outside the first order's reach.
CONDITIONED_MAX_NORM = 0.5


def passive_residual(cycle: cg.TorchCycle, x: torch.Tensor, target: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """The passive joint's end error ``(B, 2)``: wrapped angle error and weighted speed, on the nominal plan."""
    end, _, _ = cycle.run(x, target, v, substeps=1)
    return torch.stack([cg.wrap(end[:, 1] - target[:, 1]), cycle.end_speed_weight * end[:, 3]], dim=1)


@torch.no_grad()
def solve_passive(
    cycle: cg.TorchCycle, x: torch.Tensor, target: torch.Tensor, v: torch.Tensor, iterations: int,
    max_step: float = 0.05, h: float = 1e-6,
) -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
    """Least-norm damped Gauss-Newton on each state's passive residual from ``v``: (actions, residual norms)."""
    b, k = v.shape
    eye = torch.eye(k, dtype=v.dtype)
    for _ in range(iterations):
        probes = torch.cat([v[:, None], v[:, None] + h * eye], dim=1).reshape(-1, k)
        r = passive_residual(cycle, x.repeat_interleave(k + 1, 0), target.repeat_interleave(k + 1, 0), probes)
        r = r.reshape(b, k + 1, 2)
        jacobian = ((r[:, 1:] - r[:, :1]) / h).transpose(1, 2)  # (B, 2, k)
        current = r[:, 0].norm(dim=1).nan_to_num(math.inf)
        gram = jacobian @ jacobian.transpose(1, 2)
        trials = []
        for damping in DAMPINGS:
            step = jacobian.transpose(1, 2) @ torch.linalg.solve(
                gram + damping * torch.eye(2, dtype=v.dtype), r[:, 0, :, None]
            )
            step = -step[..., 0].nan_to_num(0.0)
            norm = step.norm(dim=1, keepdim=True)
            trials.append(v + step * torch.clamp(max_step / (norm + 1e-30), max=1.0))
        stacked = torch.stack(trials, dim=1)
        n = len(DAMPINGS)
        tried = passive_residual(
            cycle, x.repeat_interleave(n, 0), target.repeat_interleave(n, 0), stacked.reshape(-1, k)
        ).reshape(b, n, 2)
        norms = tried.norm(dim=2).nan_to_num(math.inf)
        best = norms.argmin(dim=1)
        rows = torch.arange(b)
        better = norms[rows, best] < current
        v = torch.where(better[:, None], stacked[rows, best], v)
    return v, passive_residual(cycle, x, target, v).norm(dim=1)


def _rest_at(theta2: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    target = torch.stack([torch.zeros_like(theta2), theta2], dim=1)
    return torch.cat([target, torch.zeros_like(target)], dim=1), target


def _expert_seed(cycle: cg.TorchCycle, theta2: float) -> torch.Tensor:
    """The expert's least-effort solution for an error of 1e-3 rad at ``theta2``, as an action."""
    import gymnasium as gym

    from underactuated2r.control import SteeringExpert

    env = gym.make("Underactuated2R-v0")
    planner = SteeringExpert.from_env(env, objective="effort").planner
    env.close()
    state, target = np.array([0.0, theta2 - 1e-3, 0.0, 0.0]), np.array([0.0, theta2])
    plan = planner.plan(state, target)
    if not plan.success:
        raise RuntimeError(f"the expert found no plan at theta2 = {theta2}")
    labels = torch.tensor(np.asarray(plan.coefficients)[None] / cycle.scale)
    data = {"x": torch.tensor(state[None]), "target": torch.tensor(target[None]), "labels": labels}
    return cg.label_actions(cycle, data)[0]


@torch.no_grad()
def first_order_gain(
    cycle: cg.TorchCycle, loop: torch.Tensor, theta2: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """At loops from rest at ``theta2``: ``J_v`` ``(B, 2, k)`` and the least-norm gain ``G = -pinv(J_v) J_eps`` ``(B, k, 4)``.

    ``J_v`` and ``J_eps`` are forward-difference Jacobians of the passive joint's end state in
    the action and in ``eps = (e1, e2, w dtheta1, w dtheta2)`` of the start (``e = target - x``,
    ``w`` the env's end-speed weight).
    """
    n, k = loop.shape
    rest, target = _rest_at(theta2)
    h, w = 1e-6, cycle.end_speed_weight
    shifts = torch.diag(torch.tensor([-h, -h, h / w, h / w], dtype=loop.dtype))
    flat_x = torch.cat([rest[:, None], rest[:, None].expand(-1, k, -1), rest[:, None] + shifts], 1).reshape(-1, 4)
    probes = loop[:, None] + h * torch.eye(k, dtype=loop.dtype)
    flat_v = torch.cat([loop[:, None], probes, loop[:, None].expand(-1, 4, -1)], 1).reshape(-1, k)
    r = passive_residual(cycle, flat_x, target.repeat_interleave(1 + k + 4, 0), flat_v).reshape(n, 1 + k + 4, 2)
    jacobian_v = ((r[:, 1 : 1 + k] - r[:, :1]) / h).transpose(1, 2)
    jacobian_eps = ((r[:, 1 + k :] - r[:, :1]) / h).transpose(1, 2)
    return jacobian_v, -torch.linalg.pinv(jacobian_v) @ jacobian_eps


@torch.no_grad()
def first_order_score(
    cycle: cg.TorchCycle, loop: torch.Tensor, theta2: torch.Tensor, error: float = 0.01, directions: int = 8
) -> torch.Tensor:
    """The worst one-cycle distance ratio of ``loop + G eps`` over start errors of size ``error`` in a fan of directions."""
    _, gain = first_order_gain(cycle, loop, theta2)
    worst = torch.zeros(len(loop), dtype=loop.dtype)
    for j in range(directions):
        angle = 2.0 * math.pi * (j + 0.5) / directions
        _, target = _rest_at(theta2)
        e = error * torch.tensor([math.cos(angle), math.sin(angle)], dtype=loop.dtype)
        x = torch.cat([target - e, torch.zeros_like(target)], dim=1)
        eps = torch.cat([e.expand(len(loop), 2), torch.zeros_like(target)], dim=1)
        end, _, _ = cycle.run(x, target, loop + (gain @ eps[:, :, None])[:, :, 0], substeps=1)
        ratio = cycle.distance(end, target) / cycle.distance(x, target)
        worst = torch.maximum(worst, ratio.nan_to_num(math.inf))
    return worst


def _conditioned_seed(cycle: cg.TorchCycle, loop: torch.Tensor, theta2: float, candidates: int = 96) -> torch.Tensor:
    """Of loops found from random perturbations of ``loop``, the one whose first order contracts best.

    Loops of at most ``CONDITIONED_MAX_NORM`` and a peak torque within 60 % of the limit compete.
    """
    generator = torch.Generator().manual_seed(0)
    angle = torch.full((candidates,), theta2, dtype=torch.float64)
    direction = torch.randn(candidates, loop.numel(), generator=generator, dtype=torch.float64)
    size = torch.linspace(0.0, 0.4, candidates, dtype=torch.float64)[:, None]
    rest, target = _rest_at(angle)
    v, residual = solve_passive(
        cycle, rest, target, loop[None] + size * direction / direction.norm(dim=1, keepdim=True), 25, 0.1
    )
    with torch.no_grad():
        _, torques, _ = cycle.run(rest, target, v, substeps=1)
    peak = torques.abs().max(dim=1).values
    ok = (residual < 1e-8) & (v.norm(dim=1) > 0.04) & (v.norm(dim=1) < CONDITIONED_MAX_NORM)
    ok &= (v.abs() <= 1.0).all(dim=1) & (peak < 0.6 * cycle.torque_limit)
    score = torch.where(ok, first_order_score(cycle, v, angle), torch.full_like(residual, math.inf))
    return v[int(score.argmin())] if bool(ok.any()) else loop


class LoopFamily:
    """Loops on a grid of ``theta2 > 0``, and the loop at any target angle (mirrored for ``theta2 < 0``)."""

    def __init__(self, grid: torch.Tensor, loops: torch.Tensor) -> None:
        self.grid, self.loops = grid, loops

    def initial(self, theta2: torch.Tensor) -> torch.Tensor:
        """The grid loops interpolated linearly at each angle (minus the mirror's for negative angles).

        Interpolation, rather than the nearest grid loop, makes the polished loop continuous in
        the angle: a loop is one point of a manifold of loops, and the polish keeps the part of
        its start that lies along it. Across a branch switch or a singular band (neighbours far
        apart) the nearer grid loop is taken.
        """
        sign = torch.where(theta2 < 0, -1.0, 1.0).to(self.loops.dtype)
        if len(self.grid) == 1:
            return sign[:, None] * self.loops[[0] * len(theta2)]
        magnitude = theta2.abs().to(self.grid.dtype)
        upper = torch.searchsorted(self.grid, magnitude).clamp(1, len(self.grid) - 1)
        lower = upper - 1
        low, high = self.grid[lower], self.grid[upper]
        weight = ((magnitude - low) / (high - low)).clamp(0.0, 1.0)[:, None]
        interpolated = (1 - weight) * self.loops[lower] + weight * self.loops[upper]
        near = torch.where(weight < 0.5, lower[:, None], upper[:, None])[:, 0]
        # between the last loop of one branch and the first of the next, switch where the policy does
        switch = (low < BRANCH_SWITCH) & (high > BRANCH_SWITCH)
        near = torch.where(switch, torch.where(magnitude < BRANCH_SWITCH, lower, upper), near)
        apart = (self.loops[upper] - self.loops[lower]).norm(dim=1) > 0.05
        chosen = torch.where(apart[:, None], self.loops[near], interpolated)
        return sign[:, None] * chosen

    def at(self, cycle: cg.TorchCycle, theta2: torch.Tensor, iterations: int = 8) -> tuple[torch.Tensor, torch.Tensor]:
        """The loop at each target angle, polished there: (actions, residual norms)."""
        x, target = _rest_at(theta2)
        return solve_passive(cycle, x, target, self.initial(theta2), iterations)


def loop_family(
    cycle: cg.TorchCycle, points: int = GRID_POINTS, conditioned: bool = True, verbose: bool = False
) -> LoopFamily:
    """Follow a loop along ``theta2`` in each of ``SEGMENTS``, and keep per grid angle the lower-torque valid one.

    With ``conditioned`` (the default) each segment starts, instead of from the expert's loop,
    from the loop near it whose first-order correction contracts best (``_conditioned_seed``):
    the loops of a manifold differ by a factor of several in the conditioning of their
    Jacobian, and the gain ``G`` a small error needs shrinks with it.
    """
    start = time.perf_counter()
    grids = [torch.linspace(low, high, points, dtype=torch.float64) for _, low, high in SEGMENTS]
    seed_index = [int(torch.argmin((g - s).abs())) for g, (s, _, _) in zip(grids, SEGMENTS, strict=True)]
    loops = torch.full((len(SEGMENTS), points, cycle.null_space.shape[1]), math.nan, dtype=torch.float64)
    residual = torch.full((len(SEGMENTS), points), math.inf, dtype=torch.float64)
    seeds = torch.stack([_expert_seed(cycle, float(g[i])) for g, i in zip(grids, seed_index, strict=True)])
    x, target = _rest_at(torch.stack([g[i] for g, i in zip(grids, seed_index, strict=True)]))
    polished, r = solve_passive(cycle, x, target, seeds, 20)
    if conditioned:
        seeds = torch.stack([_conditioned_seed(cycle, polished[s], float(x[s, 1])) for s in range(len(SEGMENTS))])
        polished, r = solve_passive(cycle, x, target, seeds, 10)
    rows = torch.arange(len(SEGMENTS))
    loops[rows, seed_index], residual[rows, seed_index] = polished, r
    for direction in (1, -1):
        current = polished.clone()
        for offset in range(1, points):
            index = [min(max(i + direction * offset, 0), points - 1) for i in seed_index]
            x, target = _rest_at(torch.stack([g[j] for g, j in zip(grids, index, strict=True)]))
            current, r = solve_passive(cycle, x, target, current, 5)
            for s, j in enumerate(index):
                if j != seed_index[s] and math.isinf(float(residual[s, j])):
                    loops[s, j], residual[s, j] = current[s], r[s]
    all_grid = torch.cat(grids)
    candidates = loops.reshape(-1, loops.shape[-1])
    ok = residual.reshape(-1) < TOLERANCE
    order = torch.argsort(all_grid[ok])
    family = LoopFamily(all_grid[ok][order], candidates[ok][order])
    if verbose:
        print(f"loop family: {int(ok.sum())} of {ok.numel()} grid loops valid in {time.perf_counter() - start:.0f} s")
    return family


def _continue_from_loop(
    cycle: cg.TorchCycle, family: LoopFamily, x: torch.Tensor, target: torch.Tensor, steps: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """From the loop at each target's ``theta2``, the error scaled from 0 to its value: (actions, valid)."""
    v, _ = family.at(cycle, target[:, 1])
    error = cg.wrap(x[:, :2] - target)
    for step in range(1, steps + 1):
        fraction = step / steps
        partial = torch.cat([target + fraction * error, fraction * x[:, 2:]], dim=1)
        v, r = solve_passive(cycle, partial, target, v, 3 if step < steps else 8)
    valid = (r < TOLERANCE) & (v.abs() <= 1.0).all(dim=1) & torch.isfinite(v).all(dim=1)
    return v, valid


def passive_subgoal(x: torch.Tensor, target: torch.Tensor, fraction: float | torch.Tensor) -> torch.Tensor:
    """The target with its ``theta2`` at ``fraction`` (a number, or one per state) of the way from the start's.

    Joint 1 keeps its target.

    The executor lands joint 1 at its target whatever the action (``joint1_to_target``), so
    only the passive joint can stop short.
    """
    remaining = cg.wrap(target[:, 1] - x[:, 1])
    return torch.stack([target[:, 0], cg.wrap(x[:, 1] + fraction * remaining)], dim=1)


def check_schedule(reach: float, floor: float) -> None:
    """``ValueError`` naming the field unless ``reach > 0`` (rad) and ``floor`` lies in ``(0, 1]``."""
    if not reach > 0.0:
        raise ValueError(f"schedule reach must be > 0 rad, got {reach}")
    if not 0.0 < floor <= 1.0:
        raise ValueError(f"schedule floor must lie in (0, 1], got {floor}")


def scheduled_fraction(x: torch.Tensor, target: torch.Tensor, reach: float, floor: float) -> torch.Tensor:
    """How far towards the passive joint's target a scheduled label goes, per state ``(B,)``.

    ``floor + (1 - floor) reach / max(d, reach)`` of the passive joint's distance ``d`` to its
    target: the whole way within ``reach`` (rad), then a share that falls continuously towards
    ``floor``, so that the remaining distance ``(1 - f) d`` grows with ``d`` but stays below it.
    """
    check_schedule(reach, floor)
    distance = cg.wrap(target[:, 1] - x[:, 1]).abs()
    return floor + (1.0 - floor) * reach / distance.clamp(min=reach)


@torch.no_grad()
def continuation_labels(
    cycle: cg.TorchCycle, family: LoopFamily, x: torch.Tensor, target: torch.Tensor, steps: int = STEPS,
    subgoals: tuple[float, ...] = (), direct: bool = True, schedule: tuple[float, float] | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
    """Labels ``(B, k)`` for cycle-start states ``x`` and targets, and which are valid ``(B,)``.

    Where the continuation to the target folds or leaves the box, each fraction of
    ``subgoals`` is tried in turn: the label then ends the cycle at rest at
    ``passive_subgoal(x, target, fraction)``, part of the way to the target, and the next
    cycle starts from a smaller error. The first valid one is kept, so the labels stay a
    function of the state. ``direct=False`` tries the subgoals only (for states already
    known to have no direct label). ``schedule=(reach, floor)``: the first try aims at the
    passive-joint subgoal ``scheduled_fraction(x, target, reach, floor)`` of the way instead of
    the target itself.
    """
    if direct:
        goal = target if schedule is None else passive_subgoal(x, target, scheduled_fraction(x, target, *schedule))
        v, valid = _continue_from_loop(cycle, family, x, goal, steps)
    else:
        v = torch.full((len(x), cycle.null_space.shape[1]), math.nan, dtype=x.dtype)
        valid = torch.zeros(len(x), dtype=torch.bool)
    for fraction in subgoals:
        missing = torch.nonzero(~valid).flatten()
        if len(missing) == 0:
            break
        sub = passive_subgoal(x[missing], target[missing], fraction)
        v_sub, valid_sub = _continue_from_loop(cycle, family, x[missing], sub, steps)
        found = missing[valid_sub]
        v[found], valid[found] = v_sub[valid_sub], True
    return v, valid


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=256)
    parser.add_argument("--seed", type=int, default=0, help="task generator seed (below 10 000)")
    parser.add_argument("--min-error-scale", type=float, default=0.003)
    parser.add_argument("--output", type=Path, default=Path("/tmp/loop_labels.npz"))
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    from underactuated2r.envs.cycle import Underactuated2RCycleEnv

    cycle = cg.TorchCycle(Underactuated2RCycleEnv(**cg.LOOP_ENV_KWARGS))
    family = loop_family(cycle, verbose=True)
    x, target = cg.tasks_tensor(args.tasks, cg.LABEL_SEED_BASE + args.seed, args.min_error_scale)
    start = time.perf_counter()
    v, valid = continuation_labels(cycle, family, x, target)
    print(f"labels: {int(valid.sum())} of {len(valid)} valid in {time.perf_counter() - start:.0f} s")
    np.savez_compressed(args.output, x=x.numpy(), target=target.numpy(), actions=v.numpy(), valid=valid.numpy())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
