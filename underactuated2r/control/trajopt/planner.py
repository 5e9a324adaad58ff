"""The time-optimal planner: multi-start solves of the rest-to-rest NLP, refined and rounded for replay.

The rest-to-rest problem (``underactuated2r.control.trajopt.transcription``) is
nonconvex, so ``TimeOptimalPlanner`` solves it from several initialisations (the
reference expert's plan for the same task, stretched to the torque limit; a straight line;
random torque profiles) and keeps the fastest one IPOPT reports converged. It then refines
it with intervals of about one env step, and re-solves at ``T`` rounded up to whole env
steps, with one interval per env step, so the torque profile replays exactly in the env
(``underactuated2r.control.trajopt.verification.replay``). ``T*`` is the best local
optimum found, not a certified global bound.

Without friction ``T*`` scales as ``1 / sqrt(torque_limit)`` (the problem is homogeneous
in time), which the tests use as a check.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from underactuated2r._validate import integer, positive
from underactuated2r.control.trajopt.transcription import (
    SolverSettings,
    TrajectorySolution,
    resample,
    rest_goal,
    solve_rest_to_rest,
    split_states,
    time_bounds,
)
from underactuated2r.model import ArmParameters

__all__ = ["TimeOptimalPlanner", "TimeOptimalResult", "TrajoptConfig"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TrajoptConfig:
    """Settings of ``TimeOptimalPlanner``.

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
        integer("TrajoptConfig.n_intervals", self.n_intervals, low=2)
        integer("TrajoptConfig.substeps", self.substeps, low=1)
        integer("TrajoptConfig.n_random", self.n_random, low=0)
        integer("TrajoptConfig.max_rounding_tries", self.max_rounding_tries, low=1)
        integer("TrajoptConfig.refine_count", self.refine_count, low=1)
        time_bounds("TrajoptConfig.T_bounds", self.T_bounds)


@dataclass
class TimeOptimalResult:
    """The outcome of ``TimeOptimalPlanner.solve`` for one task.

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
        self.torque_limit = positive("torque_limit", torque_limit)
        self.dt = positive("dt", dt)
        self.substeps = integer("substeps", substeps, low=1)
        self.params = params or ArmParameters()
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
                    split_states(coarse.states, m),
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
        T = positive("T", T)
        n = max(2, round(T / self.dt)) if n_intervals is None else integer("n_intervals", n_intervals, low=2)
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
