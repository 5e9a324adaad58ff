"""Cycle planner of the reference expert: exact-model shooting with a cyclic polynomial input.

One cycle of period ``T`` drives joint 1 with the acceleration

    u(s) = s (1 - s) sum_k a_k P_k(2 s - 1) / T^2,     s = t / T,

a Legendre-weighted enlargement of the paper's fifth-order input (33). The factor
``s (1 - s)`` keeps the paper's boundary conditions ``u(0) = u(T) = 0`` (28), so the torque
is continuous from one cycle to the next. The paper's family also builds ``dtheta1(T) =
dtheta1(0)`` into the polynomial, which leaves a nonzero start speed uncorrected; here ``dtheta1(T) = 0`` is one of the four shooting equations instead:

    theta_i(T) = theta_id - eta e_i(0)   (contraction, Eq. 29),   dtheta_1(T) = dtheta_2(T) = 0.

The flow map is the planning model's discrete flow: the computed torque of the planned
acceleration is held over each control step and integrated by RK4 with
``PlannerConfig.substeps`` substeps per step (4 by default; the env uses 8, and the
difference between the two flows is O(h^4) in the substep ``h``)
(``underactuated2r.model.rollout_acceleration_polynomial_zoh``), so a plan is exactly
executable on its model at the env's control rate, and within that discretisation
difference on the env. With ``K >= 4`` unknowns and 4
equations the solver takes least-norm damped Gauss-Newton (Levenberg-Marquardt) steps
with finite-difference Jacobians; every perturbation of every candidate goes into one
batched integration per iteration.

Without friction the equations are homogeneous of degree 2 in time derivatives, so in
the normalised coefficients ``a`` a rest-to-rest solution does not depend on ``T``: ``T``
only scales accelerations and torques by ``1 / T^2``. Feasibility is geometric, so the
planner solves in normalised time and then picks ``T``. With ``PlannerConfig.objective =
"time"`` (the default) it takes the solution of least normalised peak torque
(``normalised_peak``), lowers that peak further by minimax descent over the solution set
(sequential linear programming: the cycle has ``K - 4`` free directions), and runs it at
the shortest whole number of control steps whose peak fits ``time_torque_margin`` times the
limit, between a floor (``min_period``) and a ceiling (``max_period_factor`` times the
default period), re-solved and re-checked at that period (the control-step discretisation
and friction make the scaling inexact), and shorter while its re-solved peak allows. With
``"effort"`` it keeps the default period, stretched only when the torque needs it, and the
least-effort solution.
Warm starts come from the previous plan and from a library of rest-to-rest solutions over
``(theta2(0), e1, e2)`` (the problem is invariant under a shift of theta1 and under the
mirror ``theta -> -theta``), then from random multi-starts, then from intermediate
targets.

Every solve is also available as a generator (``CyclePlanner.plan_steps``) that pauses
whenever the kernel work charged to a ``PlanningWork`` account reaches the budget of the
current call, so a real-time caller can spread one plan over many control steps. The work
is counted from the model's own per-evaluation cost estimates, never timed, so where a
plan pauses, and hence what a real-time expert does, is the same on every machine. The
synchronous entry points (``plan``, ``solve_batch``) run the same generators with an
unlimited budget: one batch per kernel call, the same arithmetic, the same results.

The warm-start library is built once per ``H`` and cached on disk
(``default_library``, ``library_cache_root``). Its cache key covers everything
that determines it: the package version, the source of this module and of the model,
the ``.npz`` layout, the planner objective and the library's own settings, so a code
change never reuses a stale library.
"""

from __future__ import annotations

import hashlib
import math
import os
import time
from collections.abc import Callable, Generator
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

import underactuated2r
from underactuated2r import model as _model
from underactuated2r._progress import notice
from underactuated2r._validate import choice, finite, integer, positive
from underactuated2r.metrics import wrap_angle
from underactuated2r.model import (
    BLOCK_EVALUATION_NS,
    PARALLEL_MIN_NS,
    SCALAR_EVALUATION_NS,
    ArmParameters,
    integrate_acceleration_polynomial,
    rollout_acceleration_polynomial_zoh,
)
from underactuated2r.model.rollouts import basis_matrix

__all__ = [
    "LIBRARY_SCHEMA",
    "OBJECTIVES",
    "CyclePlan",
    "CyclePlanner",
    "PlannerConfig",
    "PlanningWork",
    "ShootingProblem",
    "SolutionLibrary",
    "basis_matrix",
    "build_library",
    "default_library",
    "library_cache_key",
    "library_cache_path",
    "library_cache_root",
    "library_source_files",
    "normalised_peak",
    "paper_family_coefficients",
    "run_to_end",
    "select_plan",
    "solve_batch",
    "solve_batch_steps",
    "with_H",
    "with_inertias",
]

FloatArray = NDArray[np.float64]
T = TypeVar("T")

#: Version of the library's ``.npz`` layout (the arrays ``SolutionLibrary.save`` writes).
LIBRARY_SCHEMA = 1

#: What a plan is chosen for: the shortest period the torque limit allows, or the least effort at the default period.
OBJECTIVES = ("time", "effort")


def paper_family_coefficients(a1: float, a2: float, a3: float) -> FloatArray:
    """The paper's input polynomial, Eq. (33), as ascending monomial coefficients ``[c0..c5]`` in ``s = t / T``.

    ``u(0) = u(1) = 0`` and ``int_0^1 u ds = 0``. The one definition of the paper's
    family: ``underactuated2r.control.paper_scheme`` plans with it, and the planner's
    Legendre basis contains it.
    """
    return np.array(
        [0.0, a1, a2, a3, -(10 * a1 + 5 * a2 + 2.5 * a3), 9 * a1 + 4 * a2 + 1.5 * a3],
        dtype=np.float64,
    )


def with_H(params: ArmParameters, H: float) -> ArmParameters:
    """The model with its passive-joint constant moved to ``H`` by scaling ``l1``.

    The planned motion depends on the arm only through ``H``; the torques also depend on
    the other inertias, which keep their nominal values.
    """
    H = positive("H", H)
    return params.scaled(l1=H / params.H)


@dataclass(frozen=True)
class PlannerConfig:
    """Tuning of ``CyclePlanner`` (defaults chosen on tuning seeds < 10_000).

    Attributes:
        objective: ``"time"``: each cycle runs at the shortest period (whole control steps,
            at least ``min_period``) whose planned peak torque fits ``time_torque_margin``,
            with the plan of least normalised peak torque (``normalised_peak``), improved by
            a minimax descent; ``"effort"``: the default period, stretched only when the
            torque needs it, and the least-effort plan.
        n_basis: number of Legendre terms ``K`` (>= 4: four shooting equations).
        substeps: RK4 substeps per control step of the planning model's discrete flow.
        torque_margin: plans of the ``"effort"`` objective keep ``peak |tau| <= torque_margin * torque_limit``.
        time_torque_margin: the same bound for the ``"time"`` objective, whose period is set
            by it. The tracking loop needs less headroom than 0.1 x the limit: on development
            seeds 0.95 kept every exact-model and ±10 % mismatch episode successful, 0.97 lost
            one mismatch task in 20.
        max_period_factor: the period never grows beyond this multiple of the default
            (the ceiling of both objectives).
        min_period: the shortest period (s) of the ``"time"`` objective (the floor).
        tolerance: shooting residual accepted (rad, and rad for speed times ``T``).
        max_iterations: LM iterations per solve.
        extension_iterations: when no start of a coarse search converged, the closest
            ``polish_count`` go on for this many more iterations (0: none). On 35 hard
            development tasks (initial plans that failed or needed an intermediate target,
            all with ``|theta2| > 2.3`` rad) 80 solved 26 where none solved 21, for 30 % more time.
        coarse_steps: RK4 steps per period of the continuous model used for the search.
        coarse_tolerance: residual at which a coarse solution is handed to the exact polish.
        polish_count: how many coarse solutions are polished on the exact discrete flow.
        n_random: random multi-starts when warm starts fail.
        random_scale: (low, high) of the log-uniform scale of random normalised starts.
        library_candidates: library solutions tried per solve.
        minimax_candidates: ``"time"``: how many of the least-peak solutions the minimax descent improves.
        minimax_iterations: ``"time"``: descent iterations per candidate (0: select only);
            60 rather than 20 shortened the median first period by 1 % on development seeds.
    """

    objective: str = "time"
    n_basis: int = 8
    substeps: int = 4
    torque_margin: float = 0.9
    time_torque_margin: float = 0.95
    max_period_factor: float = 4.0
    tolerance: float = 1e-9
    max_iterations: int = 40
    coarse_steps: int = 60
    coarse_tolerance: float = 1e-5
    polish_count: int = 4
    n_random: int = 24
    random_scale: tuple[float, float] = (20.0, 600.0)
    library_candidates: int = 6
    min_period: float = 0.1
    minimax_candidates: int = 1
    minimax_iterations: int = 60
    extension_iterations: int = 80

    def __post_init__(self) -> None:
        choice("PlannerConfig.objective", self.objective, OBJECTIVES)
        integer("PlannerConfig.n_basis", self.n_basis, low=4, high=16)
        integer("PlannerConfig.substeps", self.substeps, low=1, high=1000)
        finite("PlannerConfig.torque_margin", self.torque_margin, low=0.0, high=1.0, low_open=True)
        finite("PlannerConfig.time_torque_margin", self.time_torque_margin, low=0.0, high=1.0, low_open=True)
        finite("PlannerConfig.max_period_factor", self.max_period_factor, low=1.0)
        finite("PlannerConfig.min_period", self.min_period, low=0.0, high=100.0, low_open=True)
        integer("PlannerConfig.minimax_candidates", self.minimax_candidates, low=1, high=100)
        integer("PlannerConfig.minimax_iterations", self.minimax_iterations, low=0, high=1000)
        integer("PlannerConfig.extension_iterations", self.extension_iterations, low=0, high=10_000)


@dataclass
class CyclePlan:
    """One solved (or failed) cycle: the normalised coefficients, the period and the planned rollout."""

    success: bool
    reason: str
    coefficients: FloatArray  # normalised a_k, shape (K,)
    period: float
    goal: FloatArray  # planned end state (4,)
    states: FloatArray = field(default_factory=lambda: np.zeros((0, 4)))  # (n + 1, 4)
    torques: FloatArray = field(default_factory=lambda: np.zeros(0))  # (n,)
    residual: float = math.inf
    iterations: int = 0
    candidates: int = 0
    solve_time: float = 0.0
    via: bool = False  # True when the plan stops at an intermediate target

    @property
    def peak_torque(self) -> float:
        return float(np.max(np.abs(self.torques))) if self.torques.size else 0.0

    def effort(self, dt: float) -> float:
        return float(np.sum(self.torques**2) * dt)


def normalised_peak(torques: FloatArray, period: float) -> FloatArray:
    """``max |tau| * T^2`` of each row of ``torques`` ``(N, n)`` planned at period ``T``.

    Without friction a rest-to-rest plan in normalised time runs at any period with torques
    ``proportional to 1 / T^2``, so this is the peak it needs at ``T = 1 s``, and the shortest
    period whose peak fits a bound ``L`` is ``sqrt(normalised_peak / L)``.
    """
    tau = np.atleast_2d(np.asarray(torques, dtype=np.float64))
    return np.asarray(np.max(np.abs(tau), axis=1) * period**2)


def select_plan(objective: str, torques: FloatArray, period: float, dt: float, limit: float) -> int | None:
    """The row of ``torques`` ``(N, n)`` (solutions planned at ``period``) that ``objective`` picks.

    ``"time"``: the least normalised peak torque, the plan that fits ``limit`` at the
    shortest period. ``"effort"``: the least effort (``sum tau^2 dt``) among the rows whose
    peak is within ``limit``; None when none is.
    """
    objective = choice("objective", objective, OBJECTIVES)
    tau = np.atleast_2d(np.asarray(torques, dtype=np.float64))
    if tau.shape[0] == 0:
        return None
    if objective == "time":
        return int(np.argmin(normalised_peak(tau, period)))
    feasible = np.max(np.abs(tau), axis=1) <= limit
    if not np.any(feasible):
        return None
    effort = np.sum(tau**2, axis=1) * dt
    return int(np.flatnonzero(feasible)[np.argmin(effort[feasible])])


# The fixed costs below are the CPU time the Python around the kernels takes on the project's 2-core
# Xeon (solve_batch_steps and residual_steps at 1 to 30 rows, measured). Without them a real-time
# call's charge would bound its kernel work but not its length: small batches are mostly overhead.
#: Work (estimated ns, like the kernel costs) of one solver iteration's dense algebra and bookkeeping.
ITERATION_OVERHEAD_WORK = 150_000.0
#: A retried plan's search runs ``1 + RETRY_ITERATION_GROWTH * retry`` times the iterations (``plan_steps``).
RETRY_ITERATION_GROWTH = 2
#: The retry level beyond which the search grows no more.
MAX_RETRY_LEVEL = 3
#: Work of one kernel call's Python wrapper (validation, broadcasting, dispatch).
KERNEL_CALL_WORK = 100_000.0
#: Work per control step of one exact-rollout kernel call that does not depend on its rows.
ZOH_STEP_CALL_WORK = 300.0
#: Work of one iteration of Lawson's algorithm in a minimax step (a few small dense products and a 4 x 4 solve).
LAWSON_ITERATION_WORK = 70_000.0
#: Lawson iterations per minimax step.
LAWSON_ITERATIONS = 30
#: Chord iterations that bring a minimax step back onto the solution set of the cycle equations.
RESTORATION_ITERATIONS = 8


class PlanningWork:
    """The work account of a resumable computation: kernel work charged per call and in total.

    Work is in estimated nanoseconds of kernel time, from the same per-evaluation costs the
    model's batch dispatcher uses (``underactuated2r.model.SCALAR_EVALUATION_NS``,
    ``BLOCK_EVALUATION_NS``), plus fixed costs per kernel call and per solver iteration
    (``KERNEL_CALL_WORK``, ``ZOH_STEP_CALL_WORK``, ``ITERATION_OVERHEAD_WORK``). It is
    counted, never measured: a computation driven with the same budgets pauses at the same
    points on every machine.

    With a finite budget, no kernel call gets more than ``chunk`` work (default: less than
    the batch dispatcher's threshold for splitting over threads), so each chunk runs on the
    calling thread: a hand-off to a worker thread on a busy core can wait for milliseconds.

    Args:
        budget: work allowed per call (``math.inf``: run to the end in one call).
        chunk: the most work per kernel call when the budget is finite.
    """

    def __init__(self, budget: float = math.inf, chunk: float = 2 * PARALLEL_MIN_NS - 1) -> None:
        unlimited = isinstance(budget, (int, float)) and budget == math.inf
        self.budget = math.inf if unlimited else positive("PlanningWork.budget", budget)
        self.chunk = positive("PlanningWork.chunk", chunk)
        self.spent = 0.0  # in the current call
        self.total = 0.0
        self.calls = 0
        self.peak = 0.0  # the most work charged in one call

    def start_call(self) -> None:
        """Open a new call with a fresh budget."""
        self.spent = 0.0
        self.calls += 1

    @property
    def exhausted(self) -> bool:
        return self.spent >= self.budget

    def rows(self, row_cost: float, left: int, call_cost: float = 0.0) -> int:
        """How many rows of ``row_cost`` each one kernel call (``call_cost``) runs now: what fits, at least one."""
        if math.isinf(self.budget):
            return left
        room = min(self.budget - self.spent - call_cost, self.chunk)
        return max(1, min(left, int(room // row_cost)))

    def charge(self, cost: float) -> None:
        self.spent += cost
        self.total += cost
        self.peak = max(self.peak, self.spent)


def run_to_end(steps: Generator[None, None, T]) -> T:
    """The result of a resumable computation run without pausing (its account has no budget limit)."""
    while True:
        try:
            next(steps)
        except StopIteration as stop:
            return stop.value  # type: ignore[no-any-return]


class ShootingProblem:
    """Residuals of the four cycle equations for a batch of coefficient sets, one model and one period.

    With ``coarse_steps`` the flow is the continuous PFL model integrated by RK4 in that
    many steps (about 10x cheaper): the search runs there, and the polish on the exact
    discrete (ZOH) flow then needs only a few iterations.
    """

    def __init__(
        self, params: ArmParameters, dt: float, substeps: int, n_basis: int, period: float, coarse_steps: int = 0
    ) -> None:
        self.params, self.dt, self.substeps, self.period = params, dt, substeps, period
        self.coarse_steps = coarse_steps
        self.basis = basis_matrix(n_basis) / period**2

    @property
    def n_control(self) -> int:
        return round(self.period / self.dt)

    @property
    def row_cost(self) -> float:
        """Estimated work of one coefficient set's residual, as the batch dispatcher estimates it."""
        if self.coarse_steps:
            return 4.0 * self.coarse_steps * SCALAR_EVALUATION_NS
        return self.n_control * (4.0 * self.substeps * BLOCK_EVALUATION_NS + SCALAR_EVALUATION_NS)

    @property
    def call_cost(self) -> float:
        """Estimated work of one kernel call over and above its rows."""
        if self.coarse_steps:
            return KERNEL_CALL_WORK
        return KERNEL_CALL_WORK + self.n_control * ZOH_STEP_CALL_WORK

    def rollout(self, x0: FloatArray, a: FloatArray) -> tuple[FloatArray, FloatArray]:
        return rollout_acceleration_polynomial_zoh(
            self.params, x0, np.atleast_2d(a) @ self.basis, self.period, self.dt, self.substeps
        )

    def rollout_steps(
        self, x0: FloatArray, a: FloatArray, work: PlanningWork
    ) -> Generator[None, None, tuple[FloatArray, FloatArray]]:
        """``rollout`` in row chunks that fit ``work``'s budget; the same numbers (the kernels are row-wise)."""
        # The polynomial coefficients of the whole batch at once: a matrix product's last bits depend on its size.
        coeffs = np.atleast_2d(a) @ self.basis
        n = coeffs.shape[0]
        x0 = np.broadcast_to(x0, (n, 4))
        if math.isinf(work.budget):
            work.charge(self.call_cost + n * self.row_cost)
            return rollout_acceleration_polynomial_zoh(self.params, x0, coeffs, self.period, self.dt, self.substeps)
        states = np.empty((n, self.n_control + 1, 4))
        torques = np.empty((n, self.n_control))
        start = 0
        while start < n:
            if work.exhausted:
                yield
            stop = start + work.rows(self.row_cost, n - start, self.call_cost)
            states[start:stop], torques[start:stop] = rollout_acceleration_polynomial_zoh(
                self.params, x0[start:stop], coeffs[start:stop], self.period, self.dt, self.substeps
            )
            work.charge(self.call_cost + (stop - start) * self.row_cost)
            start = stop
        return states, torques

    def residuals(self, x0: FloatArray, goal: FloatArray, a: FloatArray) -> FloatArray:
        """``(N, 4)``: end-state error, speeds times ``T`` so every entry is in rad."""
        return run_to_end(self.residual_steps(x0, goal, a, PlanningWork()))

    def residual_steps(
        self, x0: FloatArray, goal: FloatArray, a: FloatArray, work: PlanningWork
    ) -> Generator[None, None, FloatArray]:
        """``residuals`` in row chunks that fit ``work``'s budget; the same numbers."""
        if self.coarse_steps:
            coeffs = np.atleast_2d(a) @ self.basis
            n = coeffs.shape[0]
            if math.isinf(work.budget):
                work.charge(self.call_cost + n * self.row_cost)
                end = integrate_acceleration_polynomial(self.params, x0, coeffs, self.period, self.coarse_steps)
            else:
                x0 = np.broadcast_to(x0, (n, 4))
                end = np.empty((n, 4))
                start = 0
                while start < n:
                    if work.exhausted:
                        yield
                    stop = start + work.rows(self.row_cost, n - start, self.call_cost)
                    end[start:stop] = integrate_acceleration_polynomial(
                        self.params, x0[start:stop], coeffs[start:stop], self.period, self.coarse_steps
                    )
                    work.charge(self.call_cost + (stop - start) * self.row_cost)
                    start = stop
            r = end - goal
        else:
            states, _ = yield from self.rollout_steps(x0, a, work)
            r = states[:, -1, :] - goal
        r[:, 2:] *= self.period
        return r


def solve_batch(
    problem: ShootingProblem,
    x0: FloatArray,
    goal: FloatArray,
    a0: FloatArray,
    tolerance: float,
    max_iterations: int,
) -> tuple[FloatArray, FloatArray, int]:
    """Least-norm Levenberg-Marquardt on many starts at once (``solve_batch_steps`` run to the end).

    ``x0`` and ``goal`` are ``(N, 4)`` (or broadcastable), ``a0`` is ``(N, K)``. The step is
    ``-J^T (J J^T + mu I)^-1 r``: with more unknowns than equations it is the smallest
    change of the coefficients that cancels the linearised residual, so a warm start stays
    near its own (low-effort) branch. SciPy's LM needs at least as many residuals as
    unknowns, so the iteration is written out here; each iteration is one batched
    integration of all forward-difference perturbations plus one of the trial steps.
    Returns the coefficients, the residual norms and the iterations used.
    """
    return run_to_end(solve_batch_steps(problem, x0, goal, a0, tolerance, max_iterations, PlanningWork()))


def solve_batch_steps(
    problem: ShootingProblem,
    x0: FloatArray,
    goal: FloatArray,
    a0: FloatArray,
    tolerance: float,
    max_iterations: int,
    work: PlanningWork,
) -> Generator[None, None, tuple[FloatArray, FloatArray, int]]:
    """``solve_batch`` as a resumable computation that pauses when ``work``'s call budget is spent."""
    a = np.array(a0, dtype=np.float64, copy=True)
    n, k = a.shape
    x0 = np.ascontiguousarray(np.broadcast_to(x0, (n, 4)))
    goal = np.ascontiguousarray(np.broadcast_to(goal, (n, 4)))
    r = yield from problem.residual_steps(x0, goal, a, work)
    norm = np.linalg.norm(r, axis=1)
    norm[~np.isfinite(norm)] = np.inf
    mu = np.full(n, 1e-3)
    alive = np.isfinite(norm)
    eye_k, eye_4 = np.eye(k), np.eye(4)
    iterations = 0
    for iterations in range(1, max_iterations + 1):  # noqa: B007
        idx = np.flatnonzero(alive & (norm > tolerance))
        if idx.size == 0:
            break
        m = idx.size
        h = 1e-6 * (1.0 + np.max(np.abs(a[idx]), axis=1))
        perturbed = (a[idx, None, :] + h[:, None, None] * eye_k).reshape(m * k, k)
        work.charge(ITERATION_OVERHEAD_WORK)
        rp = yield from problem.residual_steps(
            np.repeat(x0[idx], k, axis=0), np.repeat(goal[idx], k, axis=0), perturbed, work
        )
        jac = ((rp.reshape(m, k, 4) - r[idx, None, :]) / h[:, None, None]).transpose(0, 2, 1)  # (m, 4, k)
        jjt = jac @ jac.transpose(0, 2, 1)
        scale = np.trace(jjt, axis1=1, axis2=2) / 4.0 + 1e-300
        system = jjt + (mu[idx] * scale)[:, None, None] * eye_4
        try:
            step = -np.einsum("mik,mi->mk", jac, np.linalg.solve(system, r[idx][..., None])[..., 0])
        except np.linalg.LinAlgError:
            alive[idx] = False
            break
        trial = a[idx] + step
        rt = yield from problem.residual_steps(x0[idx], goal[idx], trial, work)
        nt = np.linalg.norm(rt, axis=1)
        nt[~np.isfinite(nt)] = np.inf
        better = nt < norm[idx]
        good, bad = idx[better], idx[~better]
        a[good], r[good], norm[good] = trial[better], rt[better], nt[better]
        mu[good] = np.maximum(mu[good] / 5.0, 1e-12)
        mu[bad] *= 8.0
        alive[bad[mu[bad] > 1e8]] = False
    return a, norm, iterations


def _mirror_sign(theta2: float) -> float:
    return 1.0 if wrap_angle(float(theta2)) >= 0.0 else -1.0


@dataclass(frozen=True)
class SolutionLibrary:
    """Rest-to-rest solutions (``eta = 0``, normalised time) on a grid over ``theta2(0) in [0, pi]`` and ``(e1, e2)``.

    ``coefficients[i, j, l]`` solves the problem at ``theta2_grid[i]``, ``e_grid[j]``,
    ``e_grid[l]`` (NaN where none was found), on a model with constant ``H``.
    """

    H: float
    theta2_grid: FloatArray
    e_grid: FloatArray
    coefficients: FloatArray  # (n_theta2, n_e, n_e, K)

    def candidates(self, theta2: float, e1: float, e2: float, count: int) -> FloatArray:
        """Up to ``count`` stored solutions of the nearest grid points, mirrored for ``theta2 < 0``."""
        sign = _mirror_sign(theta2)
        t2, d1, d2 = abs(float(wrap_angle(float(theta2)))), sign * e1, sign * e2
        dist = (
            ((self.theta2_grid[:, None, None] - t2) / 0.3) ** 2
            + ((self.e_grid[None, :, None] - d1) / 0.5) ** 2
            + ((self.e_grid[None, None, :] - d2) / 0.5) ** 2
        )
        valid = np.all(np.isfinite(self.coefficients), axis=-1)
        dist = np.where(valid, dist, np.inf).reshape(-1)
        order = np.argsort(dist)[:count]
        order = order[np.isfinite(dist[order])]
        return sign * self.coefficients.reshape(-1, self.coefficients.shape[-1])[order]

    def save(self, path: str) -> None:
        np.savez_compressed(
            path, H=self.H, theta2_grid=self.theta2_grid, e_grid=self.e_grid, coefficients=self.coefficients
        )

    @classmethod
    def load(cls, path: str) -> SolutionLibrary:
        with np.load(path) as data:
            return cls(float(data["H"]), data["theta2_grid"], data["e_grid"], data["coefficients"])


def build_library(
    params: ArmParameters,
    dt: float = 0.01,
    config: PlannerConfig | None = None,
    theta2_grid: FloatArray | None = None,
    e_grid: FloatArray | None = None,
    n_random: int = 6,
    seed: int = 0,
    sweeps: int = 2,
) -> SolutionLibrary:
    """Solve the rest-to-rest problem on a grid: random starts everywhere, then neighbour continuation.

    Each grid point keeps its least-peak-torque solution; since torques scale as ``1 / T^2``
    that is also the one needing the shortest period.
    """
    cfg = config or PlannerConfig()
    t2 = np.linspace(0.0, math.pi, 13) if theta2_grid is None else np.asarray(theta2_grid, dtype=np.float64)
    eg = np.linspace(-1.0, 1.0, 9) if e_grid is None else np.asarray(e_grid, dtype=np.float64)
    k = cfg.n_basis
    problem = ShootingProblem(params, dt, cfg.substeps, k, 1.0, cfg.coarse_steps)
    grid = np.stack(np.meshgrid(t2, eg, eg, indexing="ij"), -1).reshape(-1, 3)
    x0 = np.zeros((len(grid), 4))
    x0[:, 1] = grid[:, 0]
    goal = x0.copy()
    goal[:, 0] += grid[:, 1]
    goal[:, 1] += grid[:, 2]
    best = np.full((len(grid), k), np.nan)
    best_peak = np.full(len(grid), np.inf)
    rng = np.random.default_rng(seed)

    def offer(points: FloatArray, starts: FloatArray) -> None:
        a, norm, _ = solve_batch(problem, x0[points], goal[points], starts, cfg.coarse_tolerance, cfg.max_iterations)
        ok = norm <= cfg.coarse_tolerance
        if not np.any(ok):
            return
        _, torques = problem.rollout(x0[points[ok]], a[ok])
        peak = np.max(np.abs(torques), axis=1)
        for p, coeff, pk in zip(points[ok], a[ok], peak, strict=True):
            if pk < best_peak[p]:
                best_peak[p], best[p] = pk, coeff

    lo, hi = np.log(cfg.random_scale[0]), np.log(cfg.random_scale[1])
    points = np.repeat(np.arange(len(grid)), n_random)
    starts = rng.normal(size=(len(points), k)) * np.exp(rng.uniform(lo, hi, (len(points), 1)))
    offer(points, starts)
    shape = (len(t2), len(eg), len(eg))
    for _ in range(sweeps):
        index = np.arange(len(grid)).reshape(shape)
        pts, sts = [], []
        for axis in range(3):
            for shift in (-1, 1):
                src = np.roll(index, shift, axis=axis)
                edge = [slice(None)] * 3
                edge[axis] = 0 if shift == 1 else -1
                valid = np.ones(shape, dtype=bool)
                valid[tuple(edge)] = False
                dst, srcs = index[valid], src[valid]
                has = np.isfinite(best[srcs, 0])
                pts.append(dst[has])
                sts.append(best[srcs[has]])
        offer(np.concatenate(pts), np.concatenate(sts))
    return SolutionLibrary(params.H, t2, eg, best.reshape(*shape, k))


class CyclePlanner:
    """Plans one steering cycle from a measured state; see the module docstring.

    Args:
        params: the planning model (possibly wrong; ``H`` can be overridden per call).
        dt: control step (s); the period is rounded up to a whole number of steps.
        torque_limit: the plant's torque limit (N m).
        period: the default period ``T`` (s).
        eta: contraction ratio of the joint errors per cycle, in ``[0, 1)``.
        config: solver settings.
        library: warm-start library (None: random starts only).
        seed: seed of the multi-start generator.
    """

    def __init__(
        self,
        params: ArmParameters,
        dt: float,
        torque_limit: float,
        period: float = 1.0,
        eta: float = 0.0,
        config: PlannerConfig | None = None,
        library: SolutionLibrary | None = None,
        seed: int = 0,
    ) -> None:
        period = positive("period", period)
        eta = finite("eta", eta, low=0.0, high=1.0, high_open=True)
        dt = finite("dt", dt, low=0.0, high=period, low_open=True)
        torque_limit = positive("torque_limit", torque_limit)
        self.params, self.dt, self.torque_limit = params, dt, torque_limit
        self.period, self.eta = self._round_period(period), eta
        self.config = config or PlannerConfig()
        self.library = library
        self.rng = np.random.default_rng(seed)

    def _round_period(self, period: float) -> float:
        return max(1, math.ceil(period / self.dt - 1e-9)) * self.dt

    def goal(self, state: FloatArray, target: FloatArray, eta: float | None = None) -> FloatArray:
        """The contracted end state (29), unwrapped next to ``state``: ``theta_i(0) + (1 - eta) e_i(0)``, at rest."""
        e = np.asarray(wrap_angle(np.asarray(target, dtype=np.float64) - state[:2]))
        g = np.zeros(4)
        g[:2] = state[:2] + (1.0 - (self.eta if eta is None else eta)) * e
        return g

    def plan(
        self,
        state: FloatArray,
        target: FloatArray,
        H: float | None = None,
        previous: FloatArray | None = None,
        model: ArmParameters | None = None,
        minimax_iterations: int | None = None,
        retry: int = 0,
    ) -> CyclePlan:
        """Solve one cycle from ``state`` (4,) towards ``target`` (2,). Never raises on a hard problem.

        ``H`` overrides the model's passive-joint constant; ``model`` replaces the model;
        ``minimax_iterations`` the config's; ``retry`` the failed plans before this one (see ``plan_steps``).
        """
        started = time.perf_counter()
        plan = run_to_end(
            self.plan_steps(state, target, H, previous, model, minimax_iterations=minimax_iterations, retry=retry)
        )
        plan.solve_time = time.perf_counter() - started
        return plan

    def plan_steps(
        self,
        state: FloatArray,
        target: FloatArray,
        H: float | None = None,
        previous: FloatArray | None = None,
        model: ArmParameters | None = None,
        work: PlanningWork | None = None,
        minimax_iterations: int | None = None,
        retry: int = 0,
    ) -> Generator[None, None, CyclePlan]:
        """``plan`` as a resumable computation: it pauses whenever ``work``'s call budget is spent.

        Drive it with ``next`` after ``work.start_call()`` until it returns the plan
        (``StopIteration.value``). With the same budgets and the same random generator
        state it returns exactly ``plan``'s result; ``solve_time`` is left to the caller.
        ``minimax_iterations`` replaces the config's for this plan (a caller with a
        deadline, such as a plan made ahead of its cycle, spends less on the descent).
        ``retry`` counts the plans from this state that failed before: each one multiplies
        the search's iterations by ``1 + RETRY_ITERATION_GROWTH`` more (up to
        ``MAX_RETRY_LEVEL``), since a plain retry from the same state at rest repeats a search
        that converged too slowly (near the folded arm).
        """
        work = work or PlanningWork()
        if minimax_iterations is not None:
            minimax_iterations = integer("minimax_iterations", minimax_iterations, low=0, high=1000)
        growth = 1 + RETRY_ITERATION_GROWTH * min(integer("retry", retry, low=0), MAX_RETRY_LEVEL)
        x0 = np.asarray(state, dtype=np.float64).reshape(4)
        if model is None:
            model = self.params if H is None or H == self.params.H else with_H(self.params, H)
        goal = self.goal(x0, np.asarray(target, dtype=np.float64))
        plan = yield from self._solve(model, x0, goal, previous, work, minimax_iterations, growth)
        if not plan.success:
            # Intermediate targets: part of the way first (continuation over the error), then the rest next cycle.
            for fraction in (0.5, 0.25):
                via = x0.copy()
                via[2:] = 0.0
                via[:2] += fraction * (goal[:2] - x0[:2])
                trial = yield from self._solve(model, x0, via, None, work, minimax_iterations, growth)
                trial.candidates += plan.candidates
                if trial.success:
                    trial.via, trial.reason = True, f"intermediate target at {fraction:.2f} of the error"
                    plan = trial
                    break
        return plan

    def sensitivity_steps(
        self, plan: CyclePlan, model: ArmParameters, work: PlanningWork
    ) -> Generator[None, None, FloatArray]:
        """The Jacobian ``(4, K)`` of ``plan``'s shooting residuals in its coefficients on ``model``.

        By forward differences on the exact flow, with the solver's step; made once after a
        plan, it lets ``refine_steps`` move the plan to a nearby start state or model with
        one rollout per iteration.
        """
        cfg = self.config
        exact = ShootingProblem(model, self.dt, cfg.substeps, cfg.n_basis, plan.period)
        a = plan.coefficients
        h = 1e-6 * (1.0 + float(np.max(np.abs(a))))
        rows = np.vstack([a, a + h * np.eye(a.size)])
        work.charge(ITERATION_OVERHEAD_WORK)
        r = yield from exact.residual_steps(plan.states[0], plan.goal, rows, work)
        return np.asarray(((r[1:] - r[0]) / h).T)

    def refine_steps(
        self,
        plan: CyclePlan,
        jacobian: FloatArray,
        state: FloatArray,
        model: ArmParameters,
        iterations: int,
        tolerance: float,
        work: PlanningWork,
    ) -> Generator[None, None, CyclePlan | None]:
        """At most ``iterations`` rollouts of Gauss-Newton on ``plan`` from ``state`` on ``model``, ``jacobian`` held fixed.

        The Jacobian is ``sensitivity_steps``' (of the plan as made): each iteration is one
        exact rollout and the least-norm step ``-J^T (J J^T)^-1 r``, a chord method that
        converges linearly at a rate set by how far ``state`` and ``model`` are from the
        plan's. The period and the end state ``plan.goal`` are kept. Returns the best
        iterate (the plan itself, rolled out from ``state``, if no step improves it), with
        ``success`` when its residual is within ``tolerance`` and its torque within the
        margin (the ``"effort"`` objective) or the limit (``"time"``, whose plans already
        spend the margin); None when no rollout was finite.
        """
        cfg = self.config
        x0 = np.asarray(state, dtype=np.float64).reshape(4)
        exact = ShootingProblem(model, self.dt, cfg.substeps, cfg.n_basis, plan.period)
        system = jacobian @ jacobian.T
        a = plan.coefficients.copy()
        best: tuple[float, FloatArray, FloatArray, FloatArray] | None = None
        for _ in range(iterations):
            states, torques = yield from exact.rollout_steps(x0, a[None], work)
            r = states[0, -1] - plan.goal
            r[2:] *= plan.period
            norm = float(np.linalg.norm(r))
            if not math.isfinite(norm):
                break
            if best is None or norm < best[0]:
                best = (norm, a.copy(), states[0], torques[0])
            if norm <= cfg.tolerance:
                break
            work.charge(ITERATION_OVERHEAD_WORK)
            try:
                a = a - jacobian.T @ np.linalg.solve(system, r)
            except np.linalg.LinAlgError:
                break
        if best is None:
            return None
        norm, a, states, torques = best
        # A plan of the time objective already spends the margin; the small move of a refinement may use the
        # headroom above it, up to the limit itself.
        bound = self.torque_limit if cfg.objective == "time" else cfg.torque_margin * self.torque_limit
        success = norm <= tolerance and float(np.max(np.abs(torques))) <= bound
        return CyclePlan(
            success, plan.reason, a, plan.period, plan.goal, states, torques, norm,
            plan.iterations, plan.candidates, plan.solve_time, plan.via,
        )  # fmt: skip

    def _starts(self, x0: FloatArray, goal: FloatArray, previous: FloatArray | None, model_H: float) -> FloatArray:
        cfg, parts = self.config, []
        if previous is not None and previous.shape == (cfg.n_basis,) and np.all(np.isfinite(previous)):
            parts.append(previous[None])
        if self.library is not None and self.library.coefficients.shape[-1] <= cfg.n_basis:
            e = goal[:2] - x0[:2]
            found = self.library.candidates(x0[1], e[0], e[1], cfg.library_candidates)
            # The Legendre basis is nested: a solution in fewer terms is one in more, with the extra ones zero.
            parts.append(np.pad(found, ((0, 0), (0, cfg.n_basis - found.shape[1]))))
        return np.concatenate(parts) if parts else np.zeros((0, cfg.n_basis))

    def _random(self, count: int) -> FloatArray:
        lo, hi = np.log(self.config.random_scale[0]), np.log(self.config.random_scale[1])
        return self.rng.normal(size=(count, self.config.n_basis)) * np.exp(self.rng.uniform(lo, hi, (count, 1)))

    def _converge(
        self,
        model: ArmParameters,
        x0: FloatArray,
        goal: FloatArray,
        starts: FloatArray,
        period: float,
        work: PlanningWork,
        growth: int = 1,
    ) -> Generator[None, None, tuple[FloatArray, FloatArray, FloatArray, FloatArray, int]]:
        """Coarse search from every start, exact polish of the lowest-norm few; returns the exact solutions.

        ``growth`` multiplies the coarse search's iterations and its extension (a retry's).
        """
        cfg = self.config
        coarse = ShootingProblem(model, self.dt, cfg.substeps, cfg.n_basis, period, cfg.coarse_steps)
        a, norm, its = yield from solve_batch_steps(
            coarse, x0, goal, starts, cfg.coarse_tolerance, growth * cfg.max_iterations, work
        )
        ok = np.flatnonzero(norm <= cfg.coarse_tolerance)
        empty = np.zeros((0, cfg.n_basis))
        if ok.size == 0 and cfg.extension_iterations > 0:
            # Near the folded arm (|theta2| > 2.3 rad) the search converges slowly rather than not at all:
            # the closest few go on, far cheaper than more starts (which find no more solutions there).
            closest = np.flatnonzero(np.isfinite(norm))
            closest = closest[np.argsort(norm[closest])[: cfg.polish_count]]
            if closest.size:
                a_more, norm_more, its_more = yield from solve_batch_steps(
                    coarse, x0, goal, a[closest], cfg.coarse_tolerance, growth * cfg.extension_iterations, work
                )
                its += its_more
                a, norm = a_more, norm_more
                ok = np.flatnonzero(norm <= cfg.coarse_tolerance)
        if ok.size == 0:
            return empty, np.zeros(0), np.zeros((0, 0, 4)), np.zeros((0, 0)), its
        # ||a||^2 tracks the effort (the Legendre terms are nearly orthogonal): polish the cheapest.
        ok = ok[np.argsort(np.sum(a[ok] ** 2, axis=1))[: cfg.polish_count]]
        exact = ShootingProblem(model, self.dt, cfg.substeps, cfg.n_basis, period)
        a2, n2, its2 = yield from solve_batch_steps(
            exact, x0, goal, a[ok], cfg.tolerance, cfg.max_iterations // 2, work
        )
        good = n2 <= cfg.tolerance
        if not np.any(good):
            return empty, np.zeros(0), np.zeros((0, 0, 4)), np.zeros((0, 0)), its + its2
        states, torques = yield from exact.rollout_steps(x0, a2[good], work)
        return a2[good], n2[good], states, torques, its + its2

    def _solve(
        self,
        model: ArmParameters,
        x0: FloatArray,
        goal: FloatArray,
        previous: FloatArray | None,
        work: PlanningWork,
        minimax_iterations: int | None = None,
        growth: int = 1,
    ) -> Generator[None, None, CyclePlan]:
        if self.config.objective == "time":
            return (yield from self._solve_time(model, x0, goal, previous, work, minimax_iterations, growth))
        return (yield from self._solve_effort(model, x0, goal, previous, work, growth))

    def _search(
        self,
        model: ArmParameters,
        x0: FloatArray,
        goal: FloatArray,
        previous: FloatArray | None,
        work: PlanningWork,
        growth: int,
        finish: Callable[[FloatArray, FloatArray, FloatArray, FloatArray], Generator[None, None, CyclePlan]],
    ) -> Generator[None, None, CyclePlan]:
        """Converge from the informed starts, then from random ones; the first set that ``finish`` turns into a plan wins.

        The informed starts are the previous plan and the library's candidates. ``finish``
        receives the exact solutions found at the default period (coefficients, residual
        norms, states, torques) and returns the objective's plan, with the iterations it ran.
        """
        cfg = self.config
        total_candidates, total_iterations = 0, 0
        for starts in (self._starts(x0, goal, previous, model.H), self._random(cfg.n_random)):
            if starts.shape[0] == 0:
                continue
            total_candidates += starts.shape[0]
            a, norm, states, torques, its = yield from self._converge(
                model, x0, goal, starts, self.period, work, growth
            )
            total_iterations += its
            if a.shape[0] == 0:
                continue
            plan = yield from finish(a, norm, states, torques)
            total_iterations += plan.iterations
            plan.iterations, plan.candidates = total_iterations, total_candidates
            if plan.success:
                return plan
        return CyclePlan(
            False, "no solution inside the torque limit", np.full(cfg.n_basis, np.nan), self.period, goal,
            iterations=total_iterations, candidates=total_candidates,
        )  # fmt: skip

    def _solve_time(
        self,
        model: ArmParameters,
        x0: FloatArray,
        goal: FloatArray,
        previous: FloatArray | None,
        work: PlanningWork,
        minimax_iterations: int | None = None,
        growth: int = 1,
    ) -> Generator[None, None, CyclePlan]:
        """The least-normalised-peak solution, improved by minimax descent, at the shortest period that fits.

        The search and the descent run at the default period (in normalised time its
        discretisation is fine enough to rank plans); the chosen plan is then solved
        again at its own period, whose peak is checked: the control-step discretisation,
        and friction where the model has it, make the ``1 / T^2`` scaling inexact, so a
        period whose re-solved peak is over the margin grows and is solved again.
        """
        cfg = self.config
        limit = cfg.time_torque_margin * self.torque_limit
        reference = self.period
        exact = ShootingProblem(model, self.dt, cfg.substeps, cfg.n_basis, reference)

        def finish(
            a: FloatArray, norm: FloatArray, states: FloatArray, torques: FloatArray
        ) -> Generator[None, None, CyclePlan]:
            best: tuple[float, FloatArray] | None = None
            iterations = 0
            for i in np.argsort(normalised_peak(torques, reference))[: cfg.minimax_candidates]:
                a_i, tau_i, its = yield from self._minimax_steps(
                    exact, x0, goal, a[i], states[i], torques[i], work, minimax_iterations
                )
                iterations += its
                peak = float(normalised_peak(tau_i[None], reference)[0])
                if best is None or peak < best[0]:
                    best = (peak, a_i)
            assert best is not None
            plan = yield from self._at_shortest_period(model, x0, goal, best[1], best[0], limit, work)
            plan.iterations += iterations
            return plan

        return (yield from self._search(model, x0, goal, previous, work, growth, finish))

    def period_for(self, peak: float, limit: float) -> float:
        """The shortest period, in whole control steps within the floor and the ceiling, for a plan of this normalised peak."""
        cfg = self.config
        floor = self._round_period(cfg.min_period)
        period = self._round_period(math.sqrt(max(peak, 0.0) / limit))
        return min(max(period, floor), self._ceiling())

    def _ceiling(self) -> float:
        return math.floor(self.config.max_period_factor * self.period / self.dt + 1e-9) * self.dt

    def _at_shortest_period(
        self,
        model: ArmParameters,
        x0: FloatArray,
        goal: FloatArray,
        a: FloatArray,
        peak: float,
        limit: float,
        work: PlanningWork,
    ) -> Generator[None, None, CyclePlan]:
        """Solve again at ``period_for(peak)`` and check the peak; a step longer (or as the peak says) while over.

        A plan that fits at the first period it is solved at is tried at the period its own
        re-solved peak gives, while that is shorter and fits: the normalised peak of the search
        (at the default period) is not exactly that of the plan re-solved at its period, and
        rounded up to whole steps, the difference can be a step.
        """
        cfg = self.config
        period = self.period_for(peak, limit)
        iterations = 0
        for attempt in range(4):
            a2, n2, st, tq, its = yield from self._converge(model, x0, goal, a[None], period, work)
            iterations += its
            if a2.shape[0] == 0:
                break
            pk = float(np.max(np.abs(tq[0])))
            if pk <= limit:
                fits = (a2[0], st[0], tq[0], float(n2[0]))
                # Only after a fit at the first period tried: after one over the margin, shorter ones are over too.
                shorter = self.period_for(pk * period**2, limit) if attempt == 0 else period
                while shorter < period - 1e-9:
                    a3, n3, st3, tq3, its = yield from self._converge(model, x0, goal, fits[0][None], shorter, work)
                    iterations += its
                    if a3.shape[0] == 0 or (pk := float(np.max(np.abs(tq3[0])))) > limit:
                        break
                    period, fits = shorter, (a3[0], st3[0], tq3[0], float(n3[0]))
                    shorter = self.period_for(pk * period**2, limit)
                return CyclePlan(
                    True, f"solved at the shortest period, {period:.2f} s", fits[0], period, goal, fits[1], fits[2],
                    fits[3], iterations,
                )  # fmt: skip
            a = a2[0]
            longer = max(period + self.dt, self._round_period(period * math.sqrt(pk / limit)))
            if longer > self._ceiling() + 1e-9:
                break
            period = longer
        return CyclePlan(
            False, "no solution inside the torque limit", np.full(cfg.n_basis, np.nan), period, goal,
            iterations=iterations,
        )  # fmt: skip

    def _minimax_steps(
        self,
        problem: ShootingProblem,
        x0: FloatArray,
        goal: FloatArray,
        a: FloatArray,
        states: FloatArray,
        torques: FloatArray,
        work: PlanningWork,
        max_iterations: int | None = None,
    ) -> Generator[None, None, tuple[FloatArray, FloatArray, int]]:
        """Lower the peak torque of the solution ``a`` while keeping it a solution (sequential linear programming).

        Each iteration linearises the torque profile and the shoot residuals by forward
        differences (one batched rollout), takes the step of least linearised peak that also
        cancels the linearised residual, inside a trust region, and brings it back onto the
        solution set with a few chord Gauss-Newton iterations. A step is kept when the peak
        falls by at least a tenth of what the linearisation promised. At most
        ``max_iterations`` iterations (default ``minimax_iterations``). Returns the
        coefficients, their torques and the iterations run.
        """
        cfg = self.config
        k = a.size
        a, tau = a.copy(), torques.copy()
        r = states[-1] - goal
        r[2:] *= problem.period
        peak = float(np.max(np.abs(tau)))
        radius = 0.1 * (1.0 + float(np.max(np.abs(a))))
        weights = np.full(tau.size, 1.0 / tau.size)
        iterations = 0
        limit = cfg.minimax_iterations if max_iterations is None else max_iterations
        for iterations in range(1, limit + 1):  # noqa: B007
            h = 1e-6 * (1.0 + float(np.max(np.abs(a))))
            if work.exhausted:
                yield
            work.charge(ITERATION_OVERHEAD_WORK)
            st, tq = yield from problem.rollout_steps(x0, a[None] + h * np.eye(k), work)
            rp = st[:, -1] - goal
            rp[:, 2:] *= problem.period
            jr = ((rp - r) / h).T
            jt = ((tq - tau) / h).T
            step, predicted, weights = yield from _least_peak_step(jt, tau, jr, r, radius, weights, work)
            if step is None:
                radius *= 0.5
                continue
            trial, restored = a + step, None
            system = jr @ jr.T
            for _ in range(RESTORATION_ITERATIONS):
                st2, tq2 = yield from problem.rollout_steps(x0, trial[None], work)
                r2 = st2[0, -1] - goal
                r2[2:] *= problem.period
                if np.linalg.norm(r2) <= 1e-7:
                    restored = (r2, tq2[0])
                    break
                if work.exhausted:
                    yield
                work.charge(ITERATION_OVERHEAD_WORK)
                try:
                    trial = trial - jr.T @ np.linalg.solve(system, r2)
                except np.linalg.LinAlgError:
                    break
            if restored is not None and peak - float(np.max(np.abs(restored[1]))) > 0.1 * predicted:
                gain = peak - float(np.max(np.abs(restored[1])))
                a, (r, tau), peak = trial, restored, float(np.max(np.abs(restored[1])))
                if gain > 0.6 * predicted:
                    radius *= 2.0
            else:
                radius *= 0.4
            if predicted < 1e-3 * peak:
                break
        return a, tau, iterations

    def _solve_effort(
        self,
        model: ArmParameters,
        x0: FloatArray,
        goal: FloatArray,
        previous: FloatArray | None,
        work: PlanningWork,
        growth: int = 1,
    ) -> Generator[None, None, CyclePlan]:
        """The least-effort solution inside the torque margin, at the default period or stretched until one fits."""
        cfg = self.config
        limit = cfg.torque_margin * self.torque_limit
        period = self.period

        def finish(
            a: FloatArray, norm: FloatArray, states: FloatArray, torques: FloatArray
        ) -> Generator[None, None, CyclePlan]:
            peak = np.max(np.abs(torques), axis=1)
            effort = np.sum(torques**2, axis=1)
            feasible = peak <= limit
            if np.any(feasible):
                i = int(np.flatnonzero(feasible)[np.argmin(effort[feasible])])
                return CyclePlan(True, "solved", a[i], period, goal, states[i], torques[i], float(norm[i]))
            # Torques scale as 1/T^2 (exactly from rest): stretch the period and re-converge.
            best = a[int(np.argmin(peak))][None]
            stretched = self._round_period(period * math.sqrt(float(np.min(peak)) / limit))
            iterations = 0
            for _ in range(3):
                if stretched > cfg.max_period_factor * self.period + 1e-9:
                    break
                a2, n2, st, tq, its = yield from self._converge(model, x0, goal, best, stretched, work)
                iterations += its
                if a2.shape[0] == 0:
                    break
                pk = float(np.max(np.abs(tq[0])))
                if pk <= limit:
                    return CyclePlan(
                        True, f"solved with period stretched to {stretched:.2f} s", a2[0], stretched, goal,
                        st[0], tq[0], float(n2[0]), iterations,
                    )  # fmt: skip
                best = a2[:1]
                stretched = self._round_period(stretched * math.sqrt(pk / limit) * 1.01)
            return CyclePlan(
                False, "no solution inside the torque limit", np.full(cfg.n_basis, np.nan), period, goal,
                iterations=iterations,
            )  # fmt: skip

        return (yield from self._search(model, x0, goal, previous, work, growth, finish))


def _least_peak_step(
    jt: FloatArray,
    tau: FloatArray,
    jr: FloatArray,
    r: FloatArray,
    radius: float,
    weights: FloatArray,
    work: PlanningWork,
) -> Generator[None, None, tuple[FloatArray | None, float, FloatArray]]:
    """A step ``d`` of least linearised peak ``max |tau + jt d|`` with ``jr d = -r``, and the reduction it predicts.

    The equality is solved by the least-norm step plus the null space of ``jr``, which
    leaves a linear Chebyshev problem in ``K - 4`` unknowns, solved by Lawson's algorithm
    (iteratively reweighted least squares whose weights converge to the active peaks). It
    is made of small dense products, so it pauses between iterations like every other
    part of a plan (a linear-programming solver would run in one piece). The step is
    scaled back into the trust region ``max |d_k| <= radius``: the linearised peak is
    convex, so a shortened step still predicts a fraction of the reduction. ``weights``
    (one per control step, summing to 1) start Lawson's iteration: the previous step's
    final weights, since the peaks that are active change little from one step to the next.
    Returns the step (None if the algebra failed), the predicted reduction and the weights.
    """
    try:
        d0 = -jr.T @ np.linalg.solve(jr @ jr.T, r)
        _, _, vt = np.linalg.svd(jr)
    except np.linalg.LinAlgError:
        return None, 0.0, weights
    null = vt[jr.shape[0] :].T
    c = tau + jt @ d0
    g = jt @ null
    start = weights
    ridge = 1e-12 * float(np.sum(g * g)) + 1e-300
    z = np.zeros(null.shape[1])
    for _ in range(LAWSON_ITERATIONS):
        if work.exhausted:
            yield
        work.charge(LAWSON_ITERATION_WORK)
        system = g.T @ (weights[:, None] * g) + ridge * np.eye(z.size)
        try:
            z = -np.linalg.solve(system, g.T @ (weights * c))
        except np.linalg.LinAlgError:
            break
        weights = weights * np.abs(c + g @ z)
        total = float(np.sum(weights))
        if not (total > 0.0 and math.isfinite(total)):
            weights = start
            break
        # A floor keeps every control step able to become active again at the next step.
        weights = np.maximum(weights / total, 1e-9)
        weights /= np.sum(weights)
    step = d0 + null @ z
    size = float(np.max(np.abs(step)))
    if not math.isfinite(size):
        return None, 0.0, start
    if size > radius:
        step *= radius / size
    return step, float(np.max(np.abs(tau)) - np.max(np.abs(tau + jt @ step))), weights


#: Rough wall time of one library build on 2 cores, for the notice the user sees.
LIBRARY_BUILD_TIME = "about a minute"


def library_cache_root() -> Path:
    """Where libraries are cached: ``$UNDERACTUATED2R_CACHE``, else ``$XDG_CACHE_HOME/underactuated2r``, else ``~/.cache/underactuated2r``."""
    explicit = os.environ.get("UNDERACTUATED2R_CACHE")
    if explicit:
        return Path(explicit)
    xdg = os.environ.get("XDG_CACHE_HOME")
    # The XDG spec says a relative XDG_CACHE_HOME is invalid and must be ignored.
    if xdg and os.path.isabs(xdg):
        return Path(xdg) / "underactuated2r"
    return Path.home() / ".cache" / "underactuated2r"


def library_source_files() -> list[Path]:
    """The source files that determine a library: this module and the model (every ``*.py`` of its package)."""
    model_file = Path(_model.__file__)
    model_files = sorted(model_file.parent.rglob("*.py")) if model_file.name == "__init__.py" else [model_file]
    return [Path(__file__), *model_files]


def library_cache_key(H: float, n_basis: int, coarse_steps: int, objective: str = "time") -> str:
    """A digest of everything a cached library depends on: settings, objective, version, layout and source code."""
    objective = choice("objective", objective, OBJECTIVES)
    digest = hashlib.sha256()
    digest.update(f"schema={LIBRARY_SCHEMA};version={underactuated2r.__version__};".encode())
    digest.update(f"H={H:.6f};n_basis={n_basis};coarse_steps={coarse_steps};objective={objective};".encode())
    for path in library_source_files():
        source = path.read_bytes()
        digest.update(f"{path.name}:{len(source)}:".encode())
        digest.update(source)
    return digest.hexdigest()[:16]


def library_cache_path(key: str) -> Path:
    """The ``.npz`` file of the library with cache key ``key``."""
    return library_cache_root() / f"steering_library_{key}.npz"


@lru_cache(maxsize=4)
def default_library(
    H: float = 1.5, n_basis: int = 8, coarse_steps: int = 60, objective: str = "time"
) -> SolutionLibrary:
    """The warm-start library for a model with this ``H`` and planner objective, built once and cached on disk.

    The rest-to-rest problem in normalised time depends on the arm only through ``H``, so
    one library serves every period and torque limit. Each grid point keeps its
    least-peak solution, the warm start both objectives use; the objective is part of
    the cache key so that a library built for one objective is never served to the other
    once their builds differ. The build is deterministic (seeded multi-starts), so the
    same code gives the same library on every machine; it prints one line on stderr while
    it runs. The cache lives in ``library_cache_root``.
    """
    path = library_cache_path(library_cache_key(H, n_basis, coarse_steps, objective))
    if path.exists():
        try:
            return SolutionLibrary.load(str(path))
        except (OSError, ValueError, KeyError):
            pass  # a corrupt cache is rebuilt below
    notice(
        f"building the expert's warm-start library for H = {H:g} (once, {LIBRARY_BUILD_TIME});"
        f" it will be cached at {path}"
    )
    # Any arm with this H gives the same planned motion; uniform rods with l1 scaled give it.
    base = ArmParameters()
    config = PlannerConfig(objective=objective, n_basis=n_basis, coarse_steps=coarse_steps)
    library = build_library(with_H(base, H), config=config, theta2_grid=np.linspace(0.0, math.pi, 19))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npz")
        library.save(str(tmp))
        os.replace(tmp, path)
    except OSError:
        pass  # caching is an optimisation only
    return library


def with_inertias(params: ArmParameters, H: float, a: float, d: float) -> ArmParameters:
    """A model whose packed constants are ``a``, ``b = H d`` and ``d``, keeping ``m1, lc1, I1, lc2``.

    ``m2 l1^2 = a - I1 - m1 lc1^2 - d`` and ``m2 l1 = b / lc2`` fix ``l1`` and ``m2``, then
    ``I2 = d - m2 lc2^2``. Falls back to ``with_H`` when no valid arm has these constants.
    """
    b = H * d
    s = a - params.I1 - params.m1 * params.lc1**2 - d
    if not (s > 0 and b > 0):
        return with_H(params, H)
    l1 = s * params.lc2 / b
    m2 = b / (params.lc2 * l1)
    try:
        return params.replace(l1=l1, m2=m2, I2=d - m2 * params.lc2**2)
    except ValueError:
        return with_H(params, H)
