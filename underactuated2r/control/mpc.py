"""A receding-horizon (MPC) baseline on the transcription of ``underactuated2r.control.trajopt.transcription``.

Every ``replan_every`` control steps the controller solves, from the measured state,

    min  sum_k h (w_p rho(e_k) + w_v rho(dq_k) + w_u (tau_k / tau_max)^2)
    s.t. x_{k+1} = F(x_k, tau_k, h),  |tau_k| <= tau_max,  x_0 = measured state,
         x_N = (theta_d, 0, 0)   (an exact L1 penalty, or a quadratic terminal cost),

with ``rho`` pseudo-Huber (or quadratic) on each component,
over ``N`` intervals of ``interval_steps`` env steps each, and ``e`` the joint errors to
the target on the branch nearest the measured state (wrapped errors, locally). The
model is the env's own discretisation (RK4, ``substeps`` per env step, torque held), so
on the nominal arm a prediction is exact. Between re-plans the planned torque is applied
open loop. Each solve is warm-started from the previous one shifted by the elapsed
intervals.

The linearisation at rest is not controllable, so a solve started from rest with a zero
or random guess tends to stop at the local optimum that only moves joint 1. The first
solve of an episode therefore starts from the coarse time-optimal rest-to-rest plan of
``underactuated2r.control.trajopt.planner.TimeOptimalPlanner``, stretched onto the MPC grid;
its cost is reported apart from the per-step solves (``diagnostics``).
"""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from underactuated2r._validate import choice, integer, nonnegative, positive
from underactuated2r.control.base import Controller
from underactuated2r.control.trajopt.dynamics import casadi_step, coefficient_key, import_casadi
from underactuated2r.control.trajopt.planner import TimeOptimalPlanner, TrajoptConfig
from underactuated2r.control.trajopt.transcription import CONVERGED_STATUSES, SolverSettings, resample, rest_goal
from underactuated2r.metrics import wrap_angle
from underactuated2r.model import ArmParameters

__all__ = [
    "TERMINALS",
    "TERMINAL_PENALTY",
    "MPCController",
    "MPCWeights",
]

FloatArray = NDArray[np.float64]
TERMINALS = ("constraint", "cost")
#: L1 weight of the terminal rest constraint: far above any running cost, so the penalty is exact.
TERMINAL_PENALTY = 1e4


@dataclass(frozen=True)
class MPCWeights:
    """Cost weights; errors in rad, speeds in rad/s, torque as a fraction of the limit.

    The defaults were picked on paper case 2 and tuning tasks ``random_suite(3, seed=0)``.

    Attributes:
        position: running weight on the squared joint errors (1 / (rad^2 s)).
        speed: running weight on the squared speeds.
        torque: running weight on ``(tau / torque_limit)^2``.
        terminal: weight on the squared end errors and end speeds when the controller's
            ``terminal`` is ``"cost"``; unused with the rest constraint.
        huber: 0 for quadratic running costs; > 0 for pseudo-Huber ones,
            ``delta^2 (sqrt(1 + (e / delta)^2) - 1)`` with ``delta = huber`` rad on errors
            and ``5 huber`` rad/s on speeds. Their slope does not vanish at small errors, so
            lingering near the target stays expensive: a receding horizon with quadratic
            costs keeps postponing the last centimetres.
    """

    position: float = 1000.0
    speed: float = 10.0
    torque: float = 1e-2
    terminal: float = 1e3
    huber: float = 0.01

    def __post_init__(self) -> None:
        for name in ("position", "speed", "torque", "terminal", "huber"):
            nonnegative(f"MPCWeights.{name}", getattr(self, name))


@lru_cache(maxsize=16)
def _mpc_solver(
    coefficients: tuple[float, ...],
    n: int,
    substeps: int,
    h: float,
    weights: MPCWeights,
    terminal: str,
    settings: SolverSettings,
) -> Any:
    """The MPC NLP, built once per configuration. ``w = [vec(X), U]``, ``p = [x0 (4), goal (4), tau_max]``."""
    ca = import_casadi()
    F = casadi_step(coefficients, substeps)
    X = ca.SX.sym("X", 4, n + 1)
    U = ca.SX.sym("U", n)
    slack = ca.SX.sym("slack", 8)  # >= 0: positive and negative parts of the terminal defect
    p = ca.SX.sym("p", 9)
    goal = p[4:8]
    cost = 0
    defects = [X[:, 0] - p[0:4]]

    def running(e: Any, delta: float) -> Any:
        if delta == 0.0:
            return ca.sumsqr(e)
        return delta * delta * ca.sum1(ca.sqrt(1.0 + (e / delta) ** 2) - 1.0)

    for k in range(n):
        e = X[:, k] - goal
        cost += h * (
            weights.position * running(e[0:2], weights.huber)
            + weights.speed * running(e[2:4], 5.0 * weights.huber)
            + weights.torque * (U[k] / p[8]) ** 2
        )
        defects.append(F(X[:, k], U[k], h) - X[:, k + 1])
    if terminal == "constraint":
        # An exact L1 penalty: equal to the hard rest constraint whenever that is feasible, yet
        # never infeasible, so IPOPT does not fall into its restoration phase near rest, where the
        # linearisation is uncontrollable and a hard end constraint is degenerate.
        defects.append(X[:, n] - goal - slack[0:4] + slack[4:8])
        cost += TERMINAL_PENALTY * ca.sum1(slack)
    else:
        cost += weights.terminal * ca.sumsqr(X[:, n] - goal)
        defects.append(slack)
    nlp = {"x": ca.vertcat(ca.vec(X), U, slack), "p": p, "f": cost, "g": ca.vertcat(*defects)}
    return ca.nlpsol("mpc", "ipopt", nlp, settings.ipopt_options())


class MPCController(Controller):
    """Receding-horizon controller with the SB3 ``predict`` / ``reset`` interface.

    Args:
        params: the controller's model of the arm (default the nominal arm).
        dt: the env's control step (s).
        torque_limit: the env's torque limit (N m).
        horizon: prediction horizon (s); rounded to whole intervals.
        interval_steps: env steps per MPC interval (the torque is held over an interval).
        replan_every: control steps between solves; a multiple of ``interval_steps``.
        substeps: the env's RK4 substeps per control step (the model then is exact).
        speed_scale: the env's observation speed scale (rad/s).
        weights: cost weights.
        settings: IPOPT settings of the per-step solves.
        initial_config: settings of the time-optimal planner that seeds each episode's first solve.
        terminal: ``"constraint"``: the plan must end at rest at the target (the default,
            an exact L1 penalty; the horizon must exceed the maneuver time). ``"cost"``: a quadratic
            terminal penalty instead, which often stops at the local optimum near rest
            that leaves the passive joint's error uncorrected.
        hold_position_tolerance, hold_speed_tolerance: inside these (rad, rad/s; inside the
            success tolerance) the controller holds still instead of solving.
    """

    def __init__(
        self,
        params: ArmParameters | None = None,
        dt: float = 0.01,
        torque_limit: float = 5.0,
        *,
        horizon: float = 1.0,
        interval_steps: int = 2,
        replan_every: int = 4,
        substeps: int = 8,
        speed_scale: float = 10.0,
        weights: MPCWeights | None = None,
        settings: SolverSettings | None = None,
        initial_config: TrajoptConfig | None = None,
        terminal: str = "constraint",
        hold_position_tolerance: float = 1e-3,
        hold_speed_tolerance: float = 1e-2,
    ) -> None:
        super().__init__(dt, torque_limit, speed_scale)
        if params is not None and not isinstance(params, ArmParameters):
            raise ValueError(f"params must be an ArmParameters, got {type(params).__name__}")
        horizon = positive("horizon", horizon)
        interval_steps = integer("interval_steps", interval_steps, low=1)
        replan_every = integer("replan_every", replan_every, low=1)
        substeps = integer("substeps", substeps, low=1)
        if replan_every % interval_steps:
            raise ValueError(
                f"replan_every must be a multiple of interval_steps = {interval_steps}, got {replan_every}"
            )
        self.terminal = choice("terminal", terminal, TERMINALS)
        self.hold_position_tolerance = nonnegative("hold_position_tolerance", hold_position_tolerance)
        self.hold_speed_tolerance = nonnegative("hold_speed_tolerance", hold_speed_tolerance)
        self.params = params or ArmParameters()
        self.interval_steps, self.replan_every, self.substeps = interval_steps, replan_every, substeps
        self.interval = interval_steps * self.dt
        self.n_intervals = max(2, round(horizon / self.interval))
        if self.n_intervals * self.interval < replan_every * self.dt:
            raise ValueError(f"horizon must cover replan_every = {replan_every} steps, got {horizon!r} s")
        self.horizon = self.n_intervals * self.interval
        self.weights = weights or MPCWeights()
        self.settings = settings or SolverSettings(max_iter=100, tol=1e-6, constr_viol_tol=1e-8)
        self.initial_config = initial_config or TrajoptConfig(n_random=4, refine=False)
        self.reset()

    @classmethod
    def from_env(cls, env: Any, **overrides: Any) -> MPCController:
        """Build from the env's nominal parameters, ``dt``, substeps, torque limit and speed scale."""
        kwargs = {**cls.settings_from_env(env), "substeps": env.unwrapped.substeps}
        kwargs.update(overrides)
        return cls(**kwargs)

    def reset(self) -> None:
        super().reset()
        self._X: FloatArray | None = None
        self._U: FloatArray | None = None
        self._since_solve = 0
        self.diagnostics = {
            "solve_times": [],
            "iterations": [],
            "statuses": Counter(),
            "failures": 0,
            "initial_plan_time": math.nan,
            "initial_plan_status": "",
            "last_fault": "",
            "hold_steps": 0,
        }

    # ----------------------------------------------------------------------------------

    def compute_torque(self, state: FloatArray, target: FloatArray) -> float:
        if self._inside_hold(state, target):
            # At rest on the target there is nothing to plan, and the degenerate solve there is the
            # slowest of all; hold still and drop the plan, so leaving the band re-plans at once.
            self.diagnostics["hold_steps"] += 1
            if self._X is not None:
                self._X = np.tile(rest_goal(state, target)[1], (self.n_intervals + 1, 1))
                self._U = np.zeros(self.n_intervals)
            self._since_solve = self.replan_every
            return 0.0
        if self._U is None or self._since_solve >= self.replan_every:
            self._replan(state, target)
            self._since_solve = 0
        assert self._U is not None
        k = min(self._since_solve // self.interval_steps, self._U.size - 1)
        self._since_solve += 1
        return float(self._U[k])

    def _inside_hold(self, state: FloatArray, target: FloatArray) -> bool:
        e = np.abs(np.asarray(wrap_angle(np.asarray(target) - state[:2])))
        return bool(
            np.all(e <= self.hold_position_tolerance) and np.all(np.abs(state[2:]) <= self.hold_speed_tolerance)
        )

    def _replan(self, state: FloatArray, target: FloatArray) -> None:
        x0, goal = rest_goal(state, target)
        if self._X is None or self._U is None:
            guess_X, guess_U = self._initial_guess(x0, goal)
        else:
            guess_X, guess_U = self._shifted_guess(x0)
        solver = _mpc_solver(
            coefficient_key(self.params),
            self.n_intervals,
            self.substeps * self.interval_steps,
            self.interval,
            self.weights,
            self.terminal,
            self.settings,
        )
        n_x = 4 * (self.n_intervals + 1)
        n_u = self.n_intervals
        lbx = np.concatenate([np.full(n_x, -np.inf), np.full(n_u, -self.torque_limit), np.zeros(8)])
        ubx = np.concatenate([np.full(n_x, np.inf), np.full(n_u, self.torque_limit), np.full(8, np.inf)])
        w0 = np.concatenate([guess_X.reshape(-1), np.clip(guess_U, -self.torque_limit, self.torque_limit), np.zeros(8)])
        started = time.perf_counter()
        sol = solver(x0=w0, p=np.concatenate([x0, goal, [self.torque_limit]]), lbx=lbx, ubx=ubx, lbg=0.0, ubg=0.0)
        elapsed = time.perf_counter() - started
        stats = solver.stats()
        status = str(stats.get("return_status", "unknown"))
        w = np.asarray(sol["x"]).reshape(-1)
        d = self.diagnostics
        d["solve_times"].append(elapsed)
        d["iterations"].append(int(stats.get("iter_count", -1)))
        d["statuses"][status] += 1
        usable = np.all(np.isfinite(w)) and (
            status in CONVERGED_STATUSES
            or status in ("Maximum_Iterations_Exceeded", "Search_Direction_Becomes_Too_Small")
        )
        if usable:
            self._X, self._U = w[:n_x].reshape(self.n_intervals + 1, 4), w[n_x : n_x + n_u].copy()
        else:
            # Keep executing the previous (shifted) plan: better than a torque from a diverged solve.
            d["failures"] += 1
            d["last_fault"] = f"MPC solve failed ({status}): kept the shifted previous plan"
            self._X, self._U = guess_X, np.clip(guess_U, -self.torque_limit, self.torque_limit)

    def _shifted_guess(self, x0: FloatArray) -> tuple[FloatArray, FloatArray]:
        assert self._X is not None and self._U is not None
        shift = min(self._since_solve // self.interval_steps, self.n_intervals)
        X = np.concatenate([self._X[shift:], np.repeat(self._X[-1:], shift, axis=0)])
        U = np.concatenate([self._U[shift:], np.zeros(shift)])
        # The observation wraps angles; move the plan onto the measured state's branch.
        offset = x0[:2] - X[0, :2]
        X[:, :2] += offset - np.asarray(wrap_angle(offset))
        X[0] = x0
        return X, U

    def _initial_guess(self, x0: FloatArray, goal: FloatArray) -> tuple[FloatArray, FloatArray]:
        n = self.n_intervals
        rest = np.tile(goal, (n + 1, 1))
        if np.max(np.abs(goal - x0)) < 1e-6:
            return rest, np.zeros(n)
        started = time.perf_counter()
        planner = TimeOptimalPlanner(self.params, self.torque_limit, self.dt, self.substeps, self.initial_config)
        converged = [trial for trial in planner.coarse_solutions(x0, goal) if trial.converged]
        best = min(converged, key=lambda trial: trial.T) if converged else None
        self.diagnostics["initial_plan_time"] = time.perf_counter() - started
        self.diagnostics["initial_plan_status"] = best.status if best is not None else "no converged start"
        if best is None:
            # Start from a straight line: the solve may still find its way, or hold joint 1 near rest.
            s = np.linspace(0.0, 1.0, n + 1)[:, None]
            return x0 + (goal - x0) * s, np.zeros(n)
        m = min(n, math.ceil(best.T / self.interval - 1e-9))
        X, U, _ = resample(best.states, best.torques, best.T, m, m * self.interval)
        return np.concatenate([X, rest[: n - m]]), np.concatenate([U, np.zeros(n - m)])

    @property
    def solve_times(self) -> FloatArray:
        """Wall time (s) of every per-step solve of the current episode (the seeding plan excluded)."""
        return np.asarray(self.diagnostics["solve_times"], dtype=np.float64)
