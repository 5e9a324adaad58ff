"""The rest-to-rest NLP: multiple shooting on the env's own discretisation, solved by IPOPT.

The transcription uses ``N`` intervals of length ``h``, the torque held over each
interval, and RK4 with ``substeps`` substeps per interval, the scheme of
``underactuated2r.model.step``. With a free final time ``T`` the interval is
``h = T / N`` and ``T`` is a decision variable. The problem is

    min T     s.t.  x_{k+1} = F(x_k, tau_k, T / N),  |tau_k| <= torque_limit,
                    x_0 = (theta(0), 0, 0),  x_N = (theta_d, 0, 0),

or, at a fixed ``T``, the minimum-effort problem ``min sum tau_k^2 h``, with ``F`` from
``underactuated2r.control.trajopt.dynamics.casadi_step``.

Without friction the problem is homogeneous in time: ``tau(t / lambda) / lambda^2``
solves it in time ``lambda T``. ``resample`` uses this to stretch a plan onto another
maneuver time.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from underactuated2r._validate import choice, finite, finite_array, integer, positive
from underactuated2r.control.trajopt.dynamics import casadi_step, coefficient_key, import_casadi
from underactuated2r.metrics import wrap_angle
from underactuated2r.model import ArmParameters

__all__ = [
    "CONVERGED_STATUSES",
    "OBJECTIVES",
    "SolverSettings",
    "TrajectorySolution",
    "resample",
    "rest_goal",
    "solve_rest_to_rest",
    "split_states",
    "time_bounds",
]

FloatArray = NDArray[np.float64]

#: IPOPT return statuses counted as converged.
CONVERGED_STATUSES = frozenset({"Solve_Succeeded", "Solved_To_Acceptable_Level"})
OBJECTIVES = ("time", "effort")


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
        integer("SolverSettings.max_iter", self.max_iter, low=1)
        positive("SolverSettings.tol", self.tol)
        positive("SolverSettings.constr_viol_tol", self.constr_viol_tol)

    def ipopt_options(self) -> dict[str, Any]:
        """The options dict for ``casadi.nlpsol(..., "ipopt", ...)``: silent, with these tolerances."""
        return {
            "ipopt.print_level": 0,
            "print_time": False,
            # Random starts can integrate to NaN; IPOPT backtracks from those, so the warning is noise.
            "show_eval_warnings": False,
            "ipopt.sb": "yes",
            "ipopt.max_iter": int(self.max_iter),
            "ipopt.tol": float(self.tol),
            "ipopt.constr_viol_tol": float(self.constr_viol_tol),
            "ipopt.acceptable_tol": max(float(self.tol), 1e-6),
            "ipopt.acceptable_constr_viol_tol": max(float(self.constr_viol_tol), 1e-8),
        }


def time_bounds(name: str, bounds: Any) -> tuple[float, float]:
    """``bounds`` as ``(low, high)`` floats, checked to satisfy ``0 < low < high < inf``."""
    try:
        low, high = bounds
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (low, high) with 0 < low < high < inf, got {bounds!r}") from None
    low = positive(f"{name}[0]", low)
    return low, finite(f"{name}[1]", high, low=low, low_open=True)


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
    """``(x0, goal)``: the start at rest and the target at rest on the branch nearest the start.

    ``initial_state`` is 2 angles (at rest) or a full state of 4; ``target`` is 2 angles.
    """
    x0 = finite_array("initial_state", initial_state, sizes=(2, 4))
    if x0.size == 2:
        x0 = np.concatenate([x0, [0.0, 0.0]])
    tgt = finite_array("target", target, sizes=(2,))
    goal = np.zeros(4)
    goal[:2] = x0[:2] + np.asarray(wrap_angle(tgt - x0[:2]))
    return x0, goal


def resample(
    states: FloatArray, torques: FloatArray, T: float, n: int, T_new: float | None = None
) -> tuple[FloatArray, FloatArray, float]:
    """A guess ``(X, U, T_new)`` on ``n`` intervals from a plan on its own grid, optionally time-stretched to ``T_new``.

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


def split_states(states: FloatArray, m: int) -> FloatArray:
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
    choice("objective", objective, OBJECTIVES)
    torque_limit = positive("torque_limit", torque_limit)
    n_intervals = integer("n_intervals", n_intervals, low=2)
    substeps = integer("substeps", substeps, low=1)
    if objective == "effort":
        if T is None:
            raise ValueError("T must be given for objective='effort' (the fixed final time, s)")
        T = positive("T", T)
    lo, hi = time_bounds("T_bounds", T_bounds)
    x0, goal = rest_goal(initial_state, target)
    X, U, T_guess = guess
    X = finite_array("guess states", X, shape=(n_intervals + 1, 4))
    U = finite_array("guess torques", U, sizes=(n_intervals,))
    settings = settings or SolverSettings()
    solver = _rest_to_rest_solver(coefficient_key(params), n_intervals, substeps, objective, settings)
    n_x = 4 * (n_intervals + 1)
    inf = np.inf
    lbx = np.concatenate([np.full(n_x, -inf), np.full(n_intervals, -torque_limit), [lo]])
    ubx = np.concatenate([np.full(n_x, inf), np.full(n_intervals, torque_limit), [hi]])
    T_fixed = T if T is not None and objective == "effort" else 1.0
    if objective == "effort":
        lbx[-1] = ubx[-1] = T_fixed
        T_guess = T_fixed
    else:
        T_guess = finite("guess time", T_guess)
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
