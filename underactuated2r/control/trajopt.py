"""The physical limit: time-optimal rest-to-rest maneuvers by multiple shooting (CasADi + IPOPT).

The transcription uses the env's own discretisation: ``N`` intervals of length ``h``,
the torque held over each interval, and RK4 with ``substeps`` substeps per interval,
the scheme of :func:`underactuated2r.model.step`. With a free final time ``T`` the
interval is ``h = T / N`` and ``T`` is a decision variable. The problem is

    min T     s.t.  x_{k+1} = F(x_k, tau_k, T / N),  |tau_k| <= torque_limit,
                    x_0 = (theta(0), 0, 0),  x_N = (theta_d, 0, 0),

or, at a fixed ``T``, the minimum-effort problem ``min sum tau_k^2 h``. The dynamics
are Eq. (1) written once more, symbolically (:func:`casadi_accelerations`), from the
same packed constants as the numba kernels of :mod:`underactuated2r.model`; a test
checks both agree to 1e-12.

The problem is nonconvex, so :class:`TimeOptimalPlanner` solves it from several
initialisations (the reference expert's plan for the same task, stretched to the
torque limit; a straight line; random torque profiles) and keeps the fastest one IPOPT
reports converged. It then refines it with intervals of about one env step, and re-solves
at ``T`` rounded up to whole env steps, with one interval per env step, so the torque
profile replays exactly in the env (:func:`replay`). ``T*`` is the best local optimum
found, not a certified global bound.

Without friction the rest-to-rest problem is homogeneous in time: ``tau(t / lambda) /
lambda^2`` solves it in time ``lambda T``. Hence ``T*`` scales as
``1 / sqrt(torque_limit)``, which the tests use as a check.

casadi is in the ``trajopt`` extra; it is imported lazily.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from underactuated2r.metrics import POS_TOL, VEL_TOL, episode_metrics, joint_errors, wrap_angle
from underactuated2r.model import ArmParameters, torque_for_acceleration
from underactuated2r.tasks import Task

FloatArray = NDArray[np.float64]

#: IPOPT return statuses counted as converged.
CONVERGED_STATUSES = frozenset({"Solve_Succeeded", "Solved_To_Acceptable_Level"})
OBJECTIVES = ("time", "effort")
FEEDBACKS = ("none", "theta1", "tvlqr")


def import_casadi() -> Any:
    """casadi, or an ImportError that names the extra to install."""
    try:
        import casadi
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "underactuated2r.control.trajopt needs casadi: pip install 'underactuated2r[trajopt]'"
        ) from exc
    return casadi


# --------------------------------------------------------------------------------------
# Symbolic dynamics: Eq. (1), the only second copy of the physics, checked against model.
# --------------------------------------------------------------------------------------


def coefficient_key(params: ArmParameters | ArrayLike) -> tuple[float, ...]:
    """The physical constants (a, b, d, b1, b2, c2, v_c) as a hashable tuple.

    Takes an :class:`ArmParameters`, its packed ``coefficients()`` (which append two
    reciprocals for the kernels) or such a tuple.
    """
    packed = params.coefficients() if isinstance(params, ArmParameters) else np.asarray(params, dtype=np.float64)
    if packed.shape not in ((7,), (ArmParameters().coefficients().size,)):
        raise ValueError(
            "params must be an ArmParameters, its packed coefficients() or the 7 constants "
            f"(a, b, d, b1, b2, c2, v_c), got shape {packed.shape}"
        )
    return tuple(float(v) for v in packed[:7])


def casadi_accelerations(params: ArmParameters | ArrayLike, x: Any, tau: Any) -> tuple[Any, Any]:
    """``(ddq1, ddq2)`` of Eq. (1) as CasADi expressions of a state ``x`` (4) and torque ``tau``.

    ``params`` is an :class:`ArmParameters` or its packed ``coefficients()``.

    Written as Cramer's rule on the 2x2 mass matrix, not as the model's PFL elimination,
    so the agreement test compares two different derivations of the same equations.
    """
    ca = import_casadi()
    a, b, d, b1, b2, c2, vc = coefficient_key(params)
    s, c = ca.sin(x[1]), ca.cos(x[1])
    dq1, dq2 = x[2], x[3]
    m11 = a + 2.0 * b * c
    m12 = d + b * c
    h1 = -b * s * (2.0 * dq1 * dq2 + dq2 * dq2)
    h2 = b * s * dq1 * dq1
    friction2 = b2 * dq2
    if c2 != 0.0:
        friction2 = friction2 + c2 * ca.tanh(dq2 / vc)
    r1 = tau - h1 - b1 * dq1
    r2 = -h2 - friction2
    det = m11 * d - m12 * m12
    return (d * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


def casadi_dynamics(params: ArmParameters | ArrayLike) -> Any:
    """``f(x, tau) -> dx/dt`` as a ``casadi.Function``."""
    ca = import_casadi()
    x, tau = ca.SX.sym("x", 4), ca.SX.sym("tau")
    ddq1, ddq2 = casadi_accelerations(params, x, tau)
    return ca.Function("f", [x, tau], [ca.vertcat(x[2], x[3], ddq1, ddq2)], ["x", "tau"], ["xdot"])


def casadi_step(params: ArmParameters | ArrayLike, substeps: int) -> Any:
    """``F(x, tau, h) -> x(h)``: RK4 with ``substeps`` substeps and the torque held, like ``model.step``."""
    ca = import_casadi()
    f = casadi_dynamics(params)
    x, tau, h = ca.SX.sym("x", 4), ca.SX.sym("tau"), ca.SX.sym("h")
    dt = h / substeps
    y = x
    for _ in range(substeps):
        k1 = f(y, tau)
        k2 = f(y + 0.5 * dt * k1, tau)
        k3 = f(y + 0.5 * dt * k2, tau)
        k4 = f(y + dt * k3, tau)
        y = y + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return ca.Function("F", [x, tau, h], [y], ["x", "tau", "h"], ["x_next"])


# --------------------------------------------------------------------------------------
# The rest-to-rest transcription
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SolverSettings:
    """IPOPT settings shared by the planner and the MPC.

    Attributes:
        max_iter: IPOPT iteration cap per solve.
        tol: IPOPT's convergence tolerance.
        constr_viol_tol: tolerated constraint violation (the end-state error of a plan).
    """

    max_iter: int = 1000
    tol: float = 1e-8
    constr_viol_tol: float = 1e-10

    def __post_init__(self) -> None:
        if isinstance(self.max_iter, bool) or not isinstance(self.max_iter, int) or self.max_iter < 1:
            raise ValueError(f"SolverSettings.max_iter must be an integer >= 1, got {self.max_iter!r}")
        for name in ("tol", "constr_viol_tol"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"SolverSettings.{name} must be a finite number > 0, got {value!r}")

    def ipopt_options(self) -> dict[str, Any]:
        return {
            "ipopt.print_level": 0,
            "print_time": False,
            # Random starts can integrate to NaN; IPOPT backtracks from those, so the warning is noise.
            "show_eval_warnings": False,
            "ipopt.sb": "yes",
            "ipopt.max_iter": self.max_iter,
            "ipopt.tol": self.tol,
            "ipopt.constr_viol_tol": self.constr_viol_tol,
            "ipopt.acceptable_tol": max(self.tol, 1e-6),
            "ipopt.acceptable_constr_viol_tol": max(self.constr_viol_tol, 1e-8),
        }


@lru_cache(maxsize=32)
def _rest_to_rest_solver(
    coefficients: tuple[float, ...], n: int, substeps: int, objective: str, settings: SolverSettings
) -> Any:
    """The NLP for one (model, N, substeps, objective), built once: building costs far more than a warm solve.

    Variables ``w = [vec(X) (4 (N+1)), U (N), T (1)]``; parameters ``p = [x0 (4), goal (4),
    T_fixed (1)]``. With ``objective == "time"`` the interval is ``w_T / N``, otherwise
    ``p_T / N`` and ``w_T`` is unused (fixed by its bounds).
    """
    ca = import_casadi()
    F = casadi_step(coefficients, substeps)
    X = ca.SX.sym("X", 4, n + 1)
    U = ca.SX.sym("U", n)
    T = ca.SX.sym("T")
    p = ca.SX.sym("p", 9)
    horizon = T if objective == "time" else p[8]
    h = horizon / n
    defects = [X[:, 0] - p[0:4]]
    for k in range(n):
        defects.append(F(X[:, k], U[k], h) - X[:, k + 1])
    defects.append(X[:, n] - p[4:8])
    # Both objectives are O(1) at the default arm, so IPOPT sees well-scaled gradients.
    cost = T if objective == "time" else ca.sumsqr(U) * h
    nlp = {"x": ca.vertcat(ca.vec(X), U, T), "p": p, "f": cost, "g": ca.vertcat(*defects)}
    return ca.nlpsol("rest_to_rest", "ipopt", nlp, settings.ipopt_options())


@dataclass
class TrajectorySolution:
    """One solve of the rest-to-rest NLP.

    Attributes:
        status: IPOPT's return status.
        T: maneuver time (s).
        states: ``(N + 1, 4)`` at the interval boundaries, angles unwrapped from the start.
        torques: ``(N,)`` held over each interval (N m).
        solve_time: wall time of the IPOPT call (s).
        iterations: IPOPT iterations.
        init: name of the initialisation it started from.
        objective: ``"time"`` or ``"effort"``.
    """

    status: str
    T: float
    states: FloatArray
    torques: FloatArray
    solve_time: float
    iterations: int
    init: str = ""
    objective: str = "time"

    @property
    def converged(self) -> bool:
        return self.status in CONVERGED_STATUSES

    @property
    def n_intervals(self) -> int:
        return int(self.torques.size)

    @property
    def interval(self) -> float:
        return self.T / self.n_intervals

    @property
    def times(self) -> FloatArray:
        return np.linspace(0.0, self.T, self.n_intervals + 1)

    @property
    def peak_torque(self) -> float:
        return float(np.max(np.abs(self.torques)))

    @property
    def effort(self) -> float:
        return float(np.sum(self.torques**2) * self.interval)


def rest_goal(initial_state: ArrayLike, target: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """``(x0, goal)``: the start at rest and the target at rest on the branch nearest the start."""
    x0 = np.asarray(initial_state, dtype=np.float64).reshape(-1)
    if x0.size == 2:
        x0 = np.concatenate([x0, [0.0, 0.0]])
    if x0.shape != (4,) or not np.all(np.isfinite(x0)):
        raise ValueError(f"initial_state must be 2 or 4 finite numbers, got {np.asarray(initial_state).tolist()}")
    tgt = np.asarray(target, dtype=np.float64).reshape(-1)
    if tgt.shape != (2,) or not np.all(np.isfinite(tgt)):
        raise ValueError(f"target must be 2 finite numbers, got {np.asarray(target).tolist()}")
    goal = np.zeros(4)
    goal[:2] = x0[:2] + np.asarray(wrap_angle(tgt - x0[:2]))
    return x0, goal


def resample(states: FloatArray, torques: FloatArray, T: float, n: int, T_new: float | None = None) -> tuple:
    """A guess on ``n`` intervals from a plan on its own grid, optionally time-stretched to ``T_new``.

    Stretching uses the frictionless homogeneity: speeds scale by ``T / T_new`` and torques
    by ``(T / T_new)^2``, so a stretched plan is again a (near-)solution.
    """
    T_new = T if T_new is None else T_new
    m = torques.size
    s_old = np.linspace(0.0, 1.0, m + 1)
    s_new = np.linspace(0.0, 1.0, n + 1)
    X = np.column_stack([np.interp(s_new, s_old, states[:, i]) for i in range(4)])
    X[:, 2:] *= T / T_new
    mid = 0.5 * (s_new[:-1] + s_new[1:])
    idx = np.minimum((mid * m).astype(int), m - 1)
    U = torques[idx] * (T / T_new) ** 2
    return X, U, T_new


def _split_states(states: FloatArray, m: int) -> FloatArray:
    """Boundary states of every interval split into ``m``, linearly interpolated inside each one."""
    if m == 1:
        return states.copy()
    n = states.shape[0] - 1
    s_old = np.arange(n + 1, dtype=np.float64)
    s_new = np.arange(n * m + 1, dtype=np.float64) / m
    return np.column_stack([np.interp(s_new, s_old, states[:, i]) for i in range(4)])


def solve_rest_to_rest(
    params: ArmParameters,
    initial_state: ArrayLike,
    target: ArrayLike,
    torque_limit: float,
    n_intervals: int,
    substeps: int,
    guess: tuple[FloatArray, FloatArray, float],
    *,
    objective: str = "time",
    T: float | None = None,
    T_bounds: tuple[float, float] = (0.05, 5.0),
    settings: SolverSettings | None = None,
    init: str = "",
) -> TrajectorySolution:
    """One IPOPT solve of the rest-to-rest NLP from ``guess = (X (N+1, 4), U (N,), T)``.

    ``objective="time"`` minimises the free final time within ``T_bounds``;
    ``objective="effort"`` minimises ``sum tau^2 h`` at the fixed time ``T``.
    """
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    _check_positive("torque_limit", torque_limit)
    _check_int("n_intervals", n_intervals, 2)
    _check_int("substeps", substeps, 1)
    if objective == "effort":
        if T is None:
            raise ValueError("T must be given for objective='effort' (the fixed final time, s)")
        _check_positive("T", T)
    lo, hi = (float(v) for v in T_bounds)
    if not (0.0 < lo < hi and math.isfinite(hi)):
        raise ValueError(f"T_bounds must satisfy 0 < low < high < inf, got {T_bounds!r}")
    x0, goal = rest_goal(initial_state, target)
    X, U, T_guess = guess
    X = np.asarray(X, dtype=np.float64)
    U = np.asarray(U, dtype=np.float64).reshape(-1)
    if X.shape != (n_intervals + 1, 4) or U.shape != (n_intervals,):
        raise ValueError(f"guess must have X of shape ({n_intervals + 1}, 4) and U of shape ({n_intervals},)")
    settings = settings or SolverSettings()
    solver = _rest_to_rest_solver(coefficient_key(params), int(n_intervals), int(substeps), objective, settings)
    n_x = 4 * (n_intervals + 1)
    inf = np.inf
    lbx = np.concatenate([np.full(n_x, -inf), np.full(n_intervals, -torque_limit), [lo]])
    ubx = np.concatenate([np.full(n_x, inf), np.full(n_intervals, torque_limit), [hi]])
    T_fixed = float(T) if objective == "effort" else 1.0
    if objective == "effort":
        lbx[-1] = ubx[-1] = T_fixed
        T_guess = T_fixed
    w0 = np.concatenate([X.reshape(-1), np.clip(U, -torque_limit, torque_limit), [np.clip(T_guess, lo, hi)]])
    started = time.perf_counter()
    sol = solver(x0=w0, p=np.concatenate([x0, goal, [T_fixed]]), lbx=lbx, ubx=ubx, lbg=0.0, ubg=0.0)
    elapsed = time.perf_counter() - started
    stats = solver.stats()
    w = np.asarray(sol["x"]).reshape(-1)
    status = str(stats.get("return_status", "unknown"))
    if not np.all(np.isfinite(w)):
        status = "non-finite solution"
    return TrajectorySolution(
        status=status,
        T=float(w[-1]),
        states=w[:n_x].reshape(n_intervals + 1, 4),
        torques=w[n_x:-1].copy(),
        solve_time=elapsed,
        iterations=int(stats.get("iter_count", -1)),
        init=init,
        objective=objective,
    )


# --------------------------------------------------------------------------------------
# The time-optimal planner
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrajoptConfig:
    """Settings of :class:`TimeOptimalPlanner`.

    Attributes:
        n_intervals: intervals of the multi-start (coarse) free-time stage.
        substeps: RK4 substeps per interval of the coarse stage.
        n_random: random initialisations besides the expert's plan and the straight line.
        use_expert: also start from the reference expert's plan for the task.
        refine: re-solve the best coarse optima on a grid of at most one env step per interval.
        refine_count: how many distinct coarse optima (fastest first) are refined.
        T_bounds: (low, high) bounds of the free final time (s).
        max_rounding_tries: extra env steps tried when the rounded fixed-time re-solve fails.
        seed: seed of the random initialisations.
        solver: IPOPT settings.
    """

    n_intervals: int = 30
    substeps: int = 4
    n_random: int = 8
    use_expert: bool = True
    refine: bool = True
    refine_count: int = 3
    T_bounds: tuple[float, float] = (0.05, 5.0)
    max_rounding_tries: int = 3
    seed: int = 0
    solver: SolverSettings = field(default_factory=SolverSettings)

    def __post_init__(self) -> None:
        _check_int("TrajoptConfig.n_intervals", self.n_intervals, 2)
        _check_int("TrajoptConfig.substeps", self.substeps, 1)
        _check_int("TrajoptConfig.n_random", self.n_random, 0)
        _check_int("TrajoptConfig.max_rounding_tries", self.max_rounding_tries, 1)
        _check_int("TrajoptConfig.refine_count", self.refine_count, 1)
        lo, hi = self.T_bounds
        if not (0.0 < lo < hi and math.isfinite(hi)):
            raise ValueError(f"TrajoptConfig.T_bounds must satisfy 0 < low < high < inf, got {self.T_bounds!r}")


@dataclass
class TimeOptimalResult:
    """The outcome of :meth:`TimeOptimalPlanner.solve` for one task.

    Attributes:
        free: the best free-time solution (refined when the config says so); ``T_star = free.T``.
        starts: every coarse solve, one per initialisation.
        replay: the fixed-time re-solve at ``T_star`` rounded up to whole env steps, one
            interval per env step (exactly what the env executes); None if none converged.
        solve_time: total wall time of all solves, NLP construction included (s).
        refined: the refinement solves of the best distinct coarse optima.
    """

    free: TrajectorySolution | None
    starts: list[TrajectorySolution]
    replay: TrajectorySolution | None
    solve_time: float
    refined: list[TrajectorySolution] = field(default_factory=list)

    @property
    def ipopt_time(self) -> float:
        """IPOPT wall time summed over every solve (s); ``solve_time`` adds building the NLPs."""
        solves = [*self.starts, *self.refined, *([self.replay] if self.replay is not None else [])]
        return float(sum(s.solve_time for s in solves))

    @property
    def coarse_T(self) -> float:
        """The fastest converged coarse (multi-start) time, before refinement (s)."""
        times = [s.T for s in self.starts if s.converged]
        return min(times) if times else math.nan

    @property
    def converged(self) -> bool:
        return self.free is not None and self.free.converged

    @property
    def T_star(self) -> float:
        return self.free.T if self.converged else math.nan

    @property
    def T_replay(self) -> float:
        return self.replay.T if self.replay is not None and self.replay.converged else math.nan

    @property
    def status(self) -> str:
        return self.free.status if self.free is not None else "no solve"

    @property
    def best_init(self) -> str:
        return self.free.init if self.free is not None else ""


class TimeOptimalPlanner:
    """Time-optimal rest-to-rest maneuvers of the arm under ``|tau| <= torque_limit``.

    Args:
        params: the arm (default the nominal one).
        torque_limit: N m.
        dt: the env's control step (s): the rounded replay holds the torque for one step.
        substeps: the env's RK4 substeps per control step.
        config: solver settings.
    """

    def __init__(
        self,
        params: ArmParameters | None = None,
        torque_limit: float = 5.0,
        dt: float = 0.01,
        substeps: int = 8,
        config: TrajoptConfig | None = None,
    ) -> None:
        if params is not None and not isinstance(params, ArmParameters):
            raise ValueError(f"params must be an ArmParameters, got {type(params).__name__}")
        _check_positive("torque_limit", torque_limit)
        _check_positive("dt", dt)
        _check_int("substeps", substeps, 1)
        self.params = params or ArmParameters()
        self.torque_limit, self.dt, self.substeps = float(torque_limit), float(dt), int(substeps)
        self.config = config or TrajoptConfig()

    @classmethod
    def from_env(cls, env: Any, **overrides: Any) -> TimeOptimalPlanner:
        base = env.unwrapped
        kwargs: dict[str, Any] = {
            "params": base.params,
            "torque_limit": base.torque_limit,
            "dt": base.dt,
            "substeps": base.substeps,
        }
        kwargs.update(overrides)
        return cls(**kwargs)

    # ----------------------------------------------------------------------------------

    def initial_guesses(self, initial_state: ArrayLike, target: ArrayLike) -> list[tuple[str, tuple]]:
        """Named guesses on the coarse grid: the expert's plan, a straight line, random torque profiles."""
        cfg = self.config
        n = cfg.n_intervals
        x0, goal = rest_goal(initial_state, target)
        guesses: list[tuple[str, tuple]] = []
        if cfg.use_expert:
            expert = self.expert_guess(x0, goal)
            if expert is not None:
                guesses.append(("expert", expert))
        s = np.linspace(0.0, 1.0, n + 1)[:, None]
        T_line = 1.0
        smooth = 0.5 - 0.5 * np.cos(np.pi * s)  # rest at both ends
        X_line = x0 + (goal - x0) * smooth
        X_line[:, 2:] = ((goal[:2] - x0[:2]) * 0.5 * np.pi * np.sin(np.pi * s)) / T_line
        guesses.append(("line", (X_line, np.zeros(n), T_line)))
        rng = np.random.default_rng(cfg.seed)
        k = np.arange(1, 5)
        mid = (np.arange(n) + 0.5) / n
        for i in range(cfg.n_random):
            # A few random sine modes: smooth, in the torque box, and different enough to land in other basins.
            amplitudes = rng.normal(size=k.size) / k
            U = np.sin(np.pi * np.outer(mid, k)) @ amplitudes
            U *= self.torque_limit * rng.uniform(0.3, 1.0) / max(np.max(np.abs(U)), 1e-9)
            T_rand = float(rng.uniform(0.4, 1.2))
            X = X_line.copy()
            X[:, 2:] *= T_line / T_rand
            X[:, :2] += rng.normal(scale=0.3, size=2) * np.sin(np.pi * s)
            guesses.append((f"random{i}", (X, U, T_rand)))
        return guesses

    def expert_guess(self, x0: FloatArray, goal: FloatArray) -> tuple | None:
        """The reference expert's one-cycle plan for the task, stretched so its peak torque is the limit."""
        from underactuated2r.control.expert import SteeringExpert

        expert = SteeringExpert(self.params, self.dt, self.torque_limit, identify=False, seed=self.config.seed)
        plan = expert.planner.plan(x0, goal[:2])
        if not plan.success or plan.via or plan.peak_torque <= 0.0:
            return None
        T_new = plan.period * math.sqrt(plan.peak_torque / self.torque_limit)
        states = plan.states.copy()
        # The plan is unwrapped from the measured start; shift it onto the goal's branch.
        states[:, :2] += x0[:2] - states[0, :2]
        return resample(states, plan.torques, plan.period, self.config.n_intervals, T_new)

    def coarse_solutions(self, x0: FloatArray, goal: FloatArray) -> list[TrajectorySolution]:
        """The free-time solve on the coarse grid from every initial guess (converged or not)."""
        cfg = self.config
        return [
            solve_rest_to_rest(
                self.params,
                x0,
                goal[:2],
                self.torque_limit,
                cfg.n_intervals,
                cfg.substeps,
                guess,
                objective="time",
                T_bounds=cfg.T_bounds,
                settings=cfg.solver,
                init=name,
            )
            for name, guess in self.initial_guesses(x0, goal[:2])
        ]

    def solve(self, initial_state: ArrayLike, target: ArrayLike) -> TimeOptimalResult:
        """Multi-start free-time solve, refinement, and the rounded fixed-time re-solve for replay."""
        cfg = self.config
        x0, goal = rest_goal(initial_state, target)
        started = time.perf_counter()
        starts = self.coarse_solutions(x0, goal)
        converged = sorted((s for s in starts if s.converged), key=lambda s: s.T)
        distinct: list[TrajectorySolution] = []
        for candidate in converged:  # several starts usually land on the same optimum; refine each one once
            if all(abs(candidate.T - other.T) > 1e-4 for other in distinct):
                distinct.append(candidate)
        refined: list[TrajectorySolution] = []
        if cfg.refine:
            for coarse in distinct[: cfg.refine_count]:
                # Split every coarse interval into m: the coarse optimum is then a feasible start on the fine grid.
                m = max(1, math.ceil(coarse.T / (coarse.n_intervals * self.dt) - 1e-9))
                n_fine = coarse.n_intervals * m
                guess = (
                    _split_states(coarse.states, m),
                    np.repeat(coarse.torques, m),
                    coarse.T,
                )
                refined.append(
                    solve_rest_to_rest(
                        self.params,
                        x0,
                        goal[:2],
                        self.torque_limit,
                        n_fine,
                        self.substeps,
                        guess,
                        objective="time",
                        T_bounds=cfg.T_bounds,
                        settings=cfg.solver,
                        init=coarse.init + "+refine",
                    )
                )
        good_refined = [r for r in refined if r.converged]
        if good_refined:
            free: TrajectorySolution | None = min(good_refined, key=lambda s: s.T)
        else:
            free = distinct[0] if distinct else (min(starts, key=lambda s: s.T) if starts else None)
        replay_solution = None
        if free is not None and free.converged:
            steps = max(2, math.ceil(free.T / self.dt - 1e-9))
            for extra in range(cfg.max_rounding_tries):
                n_steps = steps + extra
                trial = solve_rest_to_rest(
                    self.params,
                    x0,
                    goal[:2],
                    self.torque_limit,
                    n_steps,
                    self.substeps,
                    resample(free.states, free.torques, free.T, n_steps, n_steps * self.dt),
                    objective="effort",
                    T=n_steps * self.dt,
                    T_bounds=cfg.T_bounds,
                    settings=cfg.solver,
                    init=free.init + "+rounded",
                )
                replay_solution = trial
                if trial.converged:
                    break
        return TimeOptimalResult(free, starts, replay_solution, time.perf_counter() - started, refined)

    def solve_fixed_time(
        self,
        initial_state: ArrayLike,
        target: ArrayLike,
        T: float,
        n_intervals: int | None = None,
        guess: tuple[FloatArray, FloatArray, float] | None = None,
    ) -> TrajectorySolution:
        """Minimum-effort rest-to-rest maneuver at the fixed time ``T``.

        ``n_intervals`` defaults to ``T / dt`` rounded (one interval per env step); the
        default guess is the best of the planner's initialisations, stretched to ``T``.
        """
        _check_positive("T", T)
        n = max(2, round(T / self.dt)) if n_intervals is None else n_intervals
        _check_int("n_intervals", n, 2)
        x0, goal = rest_goal(initial_state, target)
        substeps = self.substeps if n_intervals is None else self.config.substeps
        candidates = (
            [("given", guess)] if guess is not None else self.initial_guesses(x0, goal[:2])[: 2 + self.config.n_random]
        )
        best: TrajectorySolution | None = None
        for name, (X, U, T_guess) in candidates:
            trial_guess = resample(X, U, T_guess, n, T)
            trial = solve_rest_to_rest(
                self.params,
                x0,
                goal[:2],
                self.torque_limit,
                n,
                substeps,
                trial_guess,
                objective="effort",
                T=T,
                T_bounds=(min(self.config.T_bounds[0], 0.5 * T), max(self.config.T_bounds[1], 2 * T)),
                settings=self.config.solver,
                init=name,
            )
            if best is None or (trial.converged and (not best.converged or trial.effort < best.effort)):
                best = trial
        assert best is not None
        return best


# --------------------------------------------------------------------------------------
# Verification by replay in the env
# --------------------------------------------------------------------------------------


@dataclass
class ReplayResult:
    """A torque profile executed in the env.

    Attributes:
        feedback: ``"none"`` (open loop), ``"theta1"`` (computed-torque PD on joint 1) or
            ``"tvlqr"`` (full-state TVLQR along the plan).
        final_error: max |wrapped joint error| at the end of the profile (rad).
        final_speed: max |speed| there (rad/s).
        success: inside the shared tolerance at the end.
        convergence_time: the shared metric over the replay (NaN if not a success at the end).
        times, states, torques: the executed trajectory.
    """

    feedback: str
    final_error: float
    final_speed: float
    success: bool
    convergence_time: float
    times: FloatArray
    states: FloatArray
    torques: FloatArray


def replay(
    solution: TrajectorySolution,
    task: Task,
    env_kwargs: dict[str, Any] | None = None,
    feedback: str = "none",
    *,
    bandwidth: float = 20.0,
    model: ArmParameters | None = None,
) -> ReplayResult:
    """Execute ``solution``'s torque profile in ``Underactuated2R-v0``, one interval per env step.

    The solution must have one interval per env step (``TimeOptimalResult.replay``).
    ``feedback="theta1"`` adds a computed-torque PD on joint 1 of ``bandwidth`` rad/s
    (critically damped); ``"tvlqr"`` adds the expert's TVLQR gains along the plan. Both use
    ``model`` (default: the env's nominal parameters) for the correction.
    """
    import gymnasium as gym

    from underactuated2r import ENV_ID
    from underactuated2r.control.tracking import state_deviation, tvlqr_gains

    if feedback not in FEEDBACKS:
        raise ValueError(f"feedback must be one of {FEEDBACKS}, got {feedback!r}")
    _check_positive("bandwidth", bandwidth)
    env = gym.make(ENV_ID, **(env_kwargs or {}))
    try:
        base = env.unwrapped
        if not math.isclose(solution.interval, base.dt, rel_tol=1e-9):
            raise ValueError(
                f"solution.interval must equal the env's dt = {base.dt} s to replay exactly, got {solution.interval}"
            )
        arm = model or base.params
        _, info = env.reset(options=task.options())
        plan_x, plan_u = solution.states, solution.torques
        gains = tvlqr_gains(arm, plan_x, plan_u, base.dt, base.substeps) if feedback == "tvlqr" else None
        times, states, torques = [0.0], [info["state"]], []
        for k in range(plan_u.size):
            x = info["state"]
            tau = float(plan_u[k])
            if feedback == "theta1":
                e = float(wrap_angle(plan_x[k, 0] - x[0]))
                de = plan_x[k, 2] - x[2]
                extra = bandwidth**2 * e + 2.0 * bandwidth * de
                tau += float(torque_for_acceleration(arm, x, extra)) - float(torque_for_acceleration(arm, x, 0.0))
            elif gains is not None:
                tau -= float(gains[k] @ state_deviation(x, plan_x[k]))
            action = np.array([tau / base.torque_limit], dtype=np.float32)
            _, _, _, _, info = env.step(action)
            times.append(info["time"])
            states.append(info["state"])
            torques.append(info["torque"])
        t, xs, us = np.asarray(times), np.asarray(states), np.asarray(torques)
        metrics = episode_metrics(t, xs, task.target, us, base.dt, base.pos_tol, base.vel_tol)
        err = np.abs(joint_errors(xs[-1], task.target))
        return ReplayResult(
            feedback=feedback,
            final_error=float(np.max(err)),
            final_speed=float(np.max(np.abs(xs[-1, 2:]))),
            success=bool(np.all(err <= base.pos_tol) and np.all(np.abs(xs[-1, 2:]) <= base.vel_tol)),
            convergence_time=metrics.convergence_time,
            times=t,
            states=xs,
            torques=us,
        )
    finally:
        env.close()


# --------------------------------------------------------------------------------------


def _check_positive(name: str, value: Any) -> None:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float, np.floating, np.integer))
        or not (math.isfinite(value) and value > 0)
    ):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def _check_int(name: str, value: Any, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")


__all__ = [
    "CONVERGED_STATUSES",
    "POS_TOL",
    "VEL_TOL",
    "ReplayResult",
    "SolverSettings",
    "TimeOptimalPlanner",
    "TimeOptimalResult",
    "TrajectorySolution",
    "TrajoptConfig",
    "casadi_accelerations",
    "casadi_dynamics",
    "casadi_step",
    "coefficient_key",
    "import_casadi",
    "replay",
    "resample",
    "rest_goal",
    "solve_rest_to_rest",
]
