"""The reference expert: iterative steering with a cyclic polynomial input, solved on the exact model.

Every cycle (iterative steering):

1. **Plan** from the measured state: ``underactuated2r.control.planner.CyclePlanner``
   solves the cycle equations by shooting through the model's discrete flow (torque held
   over each control step, RK4 with 4 substeps per step by default), with the current
   estimate of ``H``. The env integrates with 8 substeps; the difference between the two
   flows is O(h^4) in the substep ``h`` and the tracking loop absorbs it.
2. **Execute** at the control rate: computed-torque feedforward from the plan plus a
   full-state time-varying LQR along the planned trajectory
   (``underactuated2r.control.tracking``).
3. **Identify** ``H`` from the cycle's measured trajectory
   (``underactuated2r.control.identification``) for the next plan.

Inside a tight tolerance and at rest the expert holds still. When no plan is found it
brakes joint 1 to rest and tries again, each retry with a longer search (``retry`` of
``CyclePlanner.plan_steps``); it never raises in the middle of an episode. Inside the
success tolerance it stops trying once every search length has failed (``_plan_failed``).

**Sensors and delay.** Each measurement goes through
``underactuated2r.control.state_estimation.SensorFrontEnd`` first. Exact state passes
through unchanged. With ``sensors="auto"`` (the default) an encoder is recognised from its
readings (angles in whole counts, from the first reading at rest, or speeds that are the
difference of the angles) and from then on an extended Kalman filter on the expert's model
gives the state. Told the
loop delay (``delay_steps``, control steps between a measurement and the torque it
causes), the expert plans and tracks from the state the model predicts for the moment its
torque acts, through the torques it has already commanded (Smith-predictor style). With
``identify_delay`` (default) it also finds the delay itself from exact readings, starting
from the one told (``underactuated2r.control.delay_identification``): a delayed drive and a
late sensor are both found within the first cycle, typically after 40 steps of
motion. A first-order actuator lag (``actuator_time_constant``, or found with
``identify_lag``, the default: ``underactuated2r.control.actuator_lag``) is inverted in the
commands, so the drive applies the torque planned; while one is in use no cycle is shorter
than ``period``. A cycle during which either estimate changed feeds no identification and
cannot stop the correction cycles.

**Dead band.** No correction cycle starts for an error the sensors cannot resolve: the
expert holds when every joint's error lies within the larger of the hold tolerance and
``DEAD_BAND_COUNTS`` (2) position resolutions of the front end, and its speed within the
largest of the hold tolerance, the filter's 3-sigma speed and two resolutions per period.
For exact state the resolution is zero and only the hold tolerances count; with an
encoder the position resolution is at least one count.

**The episode's end** (``horizon_steps``, which ``from_env`` reads). Success is judged
held to the end, and only a cycle removes the passive joint's residual speed, which a
hold leaves to drift. So:

- no cycle starts that would end, loop delay included, after the episode (a plan that
  would is dropped and the final hold begins);
- with cycles of a known length (the effort objective, or the time objective once an
  encoder raises its floor to ``period``), the last cycle that fits waits, holding, so
  that it ends ``LAST_CYCLE_MARGIN`` (0.2 s) before the episode rather than up to a
  period earlier;
- in the final hold (no cycle fits any more) joint 1 shares the passive joint's
  remaining drift, so that both joints end about equally far from the target
  (``_final_hold_torque``), once the plain hold's predicted final error exceeds
  ``FINAL_HOLD_FRACTION`` (a quarter) of the tolerance; an arm that settled well inside
  keeps the plain hold.

**Friction.** With ``identify_friction`` (default) the passive joint's viscous and
Coulomb friction are fitted with ``H`` from each cycle (``HEstimator(friction=True)``), and
the next plan and its tracking use them.

**Real time** (``realtime=True``): no ``predict`` call runs a whole plan.
Planning is incremental with a counted amount of work per call: the planner is a
generator (``CyclePlanner.plan_steps``) that pauses whenever the kernel work charged in
the current call reaches ``planning_budget``, and each ``predict`` resumes it once. The
work is counted from the model's per-evaluation cost estimates and never timed, so where a
plan pauses, and so the whole trajectory, is the same on every machine and under any load;
a slow machine makes calls longer, never a different trajectory. A worker thread was the
alternative: it would need a fixed hand-over step and a blocking join when late, and on a
busy 2-core machine its hand-offs cost milliseconds themselves.

- **Plan ahead.** When the plan being executed ends away from the target (an
  intermediate target, or ``eta > 0``), the next cycle is planned during this one, from the
  plan's own predicted end state ``plan.states[-1]`` and with the ``H`` estimate of this
  cycle's start. When the plan ends at the target there is nothing to plan ahead: the
  next cycle, if any, corrects a deviation that only the measurement at the cycle end
  shows (a model error; a plan from ``plan.states[-1]``, the target at rest, would be the
  null maneuver), so it is planned from that measurement, after the cycle-end decisions.
- **Plans from a measured state** (the first cycle, corrections, retries) are made while
  joint 1 holds. When the arm moves, a plan is made for the state the model predicts
  ``planning_lead`` later under the hold law, and the cycle starts then at the earliest;
  at rest, as soon as the plan is ready.
- **Cycle start.** At most ``refine_iterations`` Gauss-Newton iterations, one rollout each
  with the Jacobian computed with the plan, move the plan to start at the measured state
  on the current model (this cycle's ``H`` update included, so the one-cycle lag of a plan
  made ahead is corrected). A refinement that falls short is retried from its best
  iterate at the next steps (``max_catch_ups``); then a plan made ahead is discarded and
  the cycle planned from the measurement. With ``refine_iterations=0`` TVLQR tracks the
  plan as made.
- **Cycle-end decisions** are those of the synchronous expert: identification first, then
  brake, hold or start; a plan made ahead is discarded when the expert holds or brakes,
  and one that failed leaves the decision to a plan from the measured state.
- **The first cycle** has no previous one: the arm starts at rest and holds (zero torque)
  for the few steps its plan takes, then runs the very cycle the synchronous expert runs
  at t = 0, as many control steps later (median 0.3 s at the default budget with the
  time objective, whose minimax descent is most of the work).

``realtime=False`` (the default) plans synchronously at the cycle start: one call then
takes the whole plan (tens of milliseconds to about a second). It is the default because its
first cycle starts at t = 0, which the published convergence times measure; on a real
loop with a fixed period, pass ``realtime=True`` (``benchmarks/results/latency.md``).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Generator
from typing import Any

import numpy as np
from numpy.typing import NDArray

from underactuated2r._validate import choice, finite, integer, positive
from underactuated2r.control.actuator_lag import DEFAULT_TIME_CONSTANTS, LagCompensator, LagIdentifier
from underactuated2r.control.base import OBSERVATION_DIM, Controller
from underactuated2r.control.delay_identification import DEFAULT_MAX_DELAY_STEPS
from underactuated2r.control.identification import HEstimator, InertiaEstimator
from underactuated2r.control.planner import (
    ITERATION_OVERHEAD_WORK,
    MAX_RETRY_LEVEL,
    OBJECTIVES,
    CyclePlan,
    CyclePlanner,
    PlannerConfig,
    PlanningWork,
    ShootingProblem,
    SolutionLibrary,
    default_library,
    run_to_end,
    with_H,
    with_inertias,
)
from underactuated2r.control.state_estimation import SensorFrontEnd
from underactuated2r.control.tracking import TrackingWeights, state_deviation, tvlqr_gains, tvlqr_gains_steps
from underactuated2r.metrics import POS_TOL, VEL_TOL, joint_errors
from underactuated2r.model import (
    BLOCK_EVALUATION_NS,
    ArmParameters,
    step,
    step_batch_into,
    torque_for_acceleration,
    validate_friction_stiffness,
)

#: Width of the dead band in sensor resolutions (see ``_should_hold``).
DEAD_BAND_COUNTS = 2.0
#: Rate (1/s) at which the hold damps joint 1's speed (``_hold_torque``).
HOLD_DAMPING = 5.0
#: The final hold balances the passive joint's drift once the plain hold's predicted final error
#: exceeds this fraction of the success tolerance (``_final_hold_torque``).
FINAL_HOLD_FRACTION = 0.25
#: Bandwidth (1/s) of joint 1's critically damped servo in the balanced final hold.
FINAL_HOLD_BANDWIDTH = 6.0
#: Below this coupling ``|a|`` the final hold's joint-1 share fades linearly to zero (``balanced_share``).
SHARE_FADE_COUPLING = 0.25
#: With cycles of a known length, the last one is timed to end this long (s) before the episode:
#: long enough for the hold to settle the speeds a cycle leaves under model error (joint 1
#: damped at 5/s, the passive joint slowed by its friction), short enough that the passive
#: joint's drift stays small. On development tasks of the combined rig 0.2 s beat 0.05, 0.1 and 0.3 s.
LAST_CYCLE_MARGIN = 0.2
#: Legendre terms of the warm-start library that a larger basis of the time objective pads with zeros.
LIBRARY_BASIS = 8
#: Minimax descent iterations of a real-time plan made ahead, which must be ready when the running cycle ends.
#: The descent is most of a plan's work and the time objective's cycles are short: with the planner's 60, the
#: intermediate-target task of ``tests/test_realtime.py`` starts its next cycle 3 to 5 steps late, while the
#: iterations beyond 20 shorten a period by about 1 % (under one step).
AHEAD_MINIMAX_ITERATIONS = 20

__all__ = [
    "SteeringExpert",
]

FloatArray = NDArray[np.float64]

#: Work (estimated ns, as ``PlanningWork`` counts it) of one step of the TVLQR Riccati recursion in Python
#: (35 us of CPU per step measured on the project's 2-core Xeon).
RICCATI_STEP_WORK = 35_000.0
#: Work of one predicted control step of the held arm (a computed torque and one model step, in Python; 55 us measured).
PREDICTION_STEP_WORK = 55_000.0


_WARMED: set[tuple[int, int]] = set()


def _warm_up(params: ArmParameters, dt: float, config: PlannerConfig) -> None:
    """Compile or load, once per process, everything a real-time call runs, so that no ``predict`` pays for it.

    The first use of each compiled kernel and of the basis costs up to tens of milliseconds.
    """
    key = (config.n_basis, config.substeps)
    if key in _WARMED:
        return
    x = np.zeros(4)
    joint_errors(x, np.zeros(2))
    torque_for_acceleration(params, x, 0.0)
    step(params, x, 0.0, dt, config.substeps)
    states = np.zeros((2, 4))  # the lag identifier's replay
    step_batch_into(params.coefficients(), states, np.zeros(2), dt, config.substeps, np.empty_like(states))
    for coarse_steps in (2, 0):
        problem = ShootingProblem(params, dt, config.substeps, config.n_basis, 2 * dt, coarse_steps)
        run_to_end(problem.residual_steps(np.zeros((2, 4)), x, np.zeros((2, config.n_basis)), PlanningWork(1e12)))
    tvlqr_gains(params, np.zeros((3, 4)), np.zeros(2), dt, config.substeps)
    _WARMED.add(key)


class _PlanJob:
    """One plan with its TVLQR gains and its sensitivity, computed a budget at a time, and where it came from."""

    def __init__(
        self,
        steps: Generator[None, None, tuple[CyclePlan, FloatArray, FloatArray]],
        work: PlanningWork,
        model: ArmParameters,
        requested_step: int,
        ahead: bool,
        lead: int = 0,
    ) -> None:
        self.steps, self.work, self.model = steps, work, model
        self.requested_step, self.ahead, self.lead = requested_step, ahead, lead
        self.requested_H = model.H
        self.plan: CyclePlan | None = None
        self.gains = np.zeros((0, 4))
        self.jacobian = np.zeros((4, 0))
        self.wall = 0.0
        self.catch_ups = 0  # refinements that fell short, each followed by a re-anchored retry

    def advance(self) -> None:
        """Resume the job for one call's budget (nothing once it is done)."""
        if self.plan is not None:
            return
        self.work.start_call()
        started = time.perf_counter()
        try:
            next(self.steps)
        except StopIteration as stop:
            self.plan, self.gains, self.jacobian = stop.value
        self.wall += time.perf_counter() - started


def _inside_tolerance(state: FloatArray, target: FloatArray) -> bool:
    """Whether both joints are inside the success tolerance (``POS_TOL`` and ``VEL_TOL``)."""
    e = np.abs(joint_errors(state, target))
    return bool(np.all(e <= POS_TOL) and np.all(np.abs(state[2:]) <= VEL_TOL))


def balanced_share(z_final: float, a: float) -> float:
    """Joint 1's final error in the balanced hold: ``e1`` with ``e2 = z_final - a e1`` (``a = 1 + H cos q2``).

    For ``|a| >= SHARE_FADE_COUPLING`` it is ``sign(a) z_final / (1 + |a|)``, where ``|e1| = |e2|``,
    the least largest final error. Nearer ``a = 0`` joint 1 barely moves the passive joint, the
    sign of ``a`` is uncertain under model error, and the equal share would jump between
    ``+-z_final`` as it flips: the share fades to zero with ``|a|``, continuous in ``a``.
    """
    fade = min(1.0, abs(a) / SHARE_FADE_COUPLING)
    return math.copysign(fade, a) * z_final / (1.0 + abs(a))


class SteeringExpert(Controller):
    """Iterative-steering expert with the SB3 ``predict`` / ``reset`` interface.

    Args:
        params: the expert's model of the arm (possibly wrong); default the nominal arm.
        dt: control step (s) of the env it drives.
        torque_limit: the env's torque limit (N m).
        period: the cycle period ``T`` (s) of the ``"effort"`` objective, stretched per cycle
            when the torque needs it; with ``"time"`` the reference at which plans are
            searched and ranked, and ``max_period_factor`` times it is the ceiling.
        eta: error contraction per cycle (29), in ``[0, 1)``. Default 0: one-cycle
            rest-to-rest. A rest-to-rest maneuver does not shrink with the error (the
            system is not small-time locally controllable), so contracting in several cycles costs more cycles without making any of
            them smaller or safer.
        substeps: RK4 substeps per control step of the planning model (default 4, while
            the env uses 8: the plan differs from the env's flow by O(h^4), which the
            TVLQR absorbs; ``benchmarks/planning_substeps.py`` compares 4 with 8).
        speed_scale: the env's observation speed scale (rad/s).
        identify: estimate ``H`` online and plan with the estimate.
        library: warm-start library: True builds/loads the default one for the model's
            ``H``, None disables it, or pass a ``SolutionLibrary``.
        planner_config: solver settings.
        tracking: TVLQR weights.
        hold_position_tolerance, hold_speed_tolerance: inside these (rad, rad/s) the
            expert holds still instead of starting another cycle.
        brake_time: how long (s) joint 1 is braked after a failed plan before retrying.
        horizon_steps: episode length in control steps, if known (``from_env`` reads the
            env's time limit). No cycle is started that could not end, loop delay
            included, before the episode does; see "The episode's end" above.
        seed: seed of the planner's multi-starts (reset with every episode).
        realtime: plan incrementally, ``planning_budget`` of work per call (see the module
            docstring); False (default) plans each cycle synchronously at its start.
        delay_steps: total loop delay (control steps) between a measurement and the torque
            it causes, in [0, 1000]; the expert predicts through it.
        identify_delay: refine the delay online from exact readings
            (``underactuated2r.control.delay_identification``), starting from
            ``delay_steps``; True by default. An encoder's readings keep the delay given.
        max_delay_steps: the largest delay identified, in [delay_steps, 1000] (default 10).
        sensors: ``"auto"`` (recognise an encoder), ``"exact"`` (trust every measurement) or
            ``"encoder"`` (always filter); see ``SensorFrontEnd``.
        encoder_counts: the encoder's counts per turn, if known (default: from its readings).
        identify_friction: fit the passive joint's friction with ``H`` (needs ``identify``).
        objective: ``"time"`` (default): each cycle runs at the shortest period, in whole
            control steps, whose planned peak torque fits the planner's
            ``time_torque_margin`` (0.95) times the limit, with the plan of least normalised
            peak torque; ``"effort"``: the least-effort plan at ``period``, inside
            ``torque_margin`` (0.9) times the limit, stretched only when the torque needs it.
            Overrides ``planner_config.objective``. With ``"time"``,
            ``PlannerConfig(n_basis=10)`` plans shorter cycles still, at a higher planning
            cost and a lower success under model mismatch (``docs/expert.md``).
        min_period: the floor (s) of the ``"time"`` objective's period (default: the
            planner config's, 0.1 s); at least ``dt``. Once the front end recognises an
            encoder, the floor rises to ``period`` for the rest of the episode: its
            differenced speeds need long cycles to average over. The front end recognises
            an encoder from the first reading, at rest, when its angles lie on an encoder's
            grid, so the first cycle is planned with the raised floor and the encoder's
            dead band too.
        planning_budget: planning work per control step, in milliseconds of the model's
            estimated kernel time (counted, not timed; one estimated millisecond took a median
            1.1 to 1.6 ms of CPU time on the project's shared 2-core Xeon, with another process
            on the second core).
        refine_iterations: at most this many Gauss-Newton iterations (one rollout each) at a
            cycle start, from the measured state on the current model; 0 tracks the plan as
            made with TVLQR.
        refine_tolerance: a refined plan is used when its shooting residual is within this
            (rad). Otherwise the best iterate is re-anchored at the measured state and refined
            again at the next step, up to ``max_catch_ups`` times; then a plan made ahead is
            discarded and the cycle planned afresh, and a plan made from a measured state
            counts as a failed plan (brake, retry).
        max_catch_ups: see ``refine_tolerance``.
        planning_lead: a plan from a measured state of a moving arm is made for the state the
            model predicts this long (s) later while the expert holds, and the cycle starts
            then at the earliest. A plan that takes longer than its lead and then cannot
            be refined is made again, with a lead twice as long as it took.
        actuator_time_constant: the drive's first-order lag (s, in [0, 10]) if known: the
            expert commands its inverse (``underactuated2r.control.actuator_lag``), so the
            lag applies the torques planned. Default 0: no lag.
        identify_lag: refine the lag online from exact readings (``LagIdentifier``, candidates
            ``DEFAULT_TIME_CONSTANTS`` and the one told), starting from
            ``actuator_time_constant``; True by default. An encoder's readings keep the lag told.
    """

    def __init__(
        self,
        params: ArmParameters | None = None,
        dt: float = 0.01,
        torque_limit: float = 5.0,
        period: float = 1.0,
        eta: float = 0.0,
        *,
        substeps: int = 4,
        speed_scale: float = 10.0,
        identify: bool = True,
        library: bool | SolutionLibrary | None = True,
        planner_config: PlannerConfig | None = None,
        tracking: TrackingWeights | None = None,
        hold_position_tolerance: float = 2e-5,
        hold_speed_tolerance: float = 2e-4,
        brake_time: float = 0.3,
        horizon_steps: int | None = None,
        seed: int = 0,
        realtime: bool = False,
        planning_budget: float = 2.5,
        refine_iterations: int = 8,
        refine_tolerance: float = 1e-6,
        max_catch_ups: int = 5,
        planning_lead: float = 0.25,
        delay_steps: int = 0,
        sensors: str = "auto",
        encoder_counts: int | None = None,
        identify_delay: bool = True,
        max_delay_steps: int = DEFAULT_MAX_DELAY_STEPS,
        identify_friction: bool = True,
        objective: str = "time",
        min_period: float | None = None,
        actuator_time_constant: float = 0.0,
        identify_lag: bool = True,
    ) -> None:
        super().__init__(dt, torque_limit, speed_scale)
        if params is not None and not isinstance(params, ArmParameters):
            raise ValueError(f"params must be an ArmParameters, got {type(params).__name__}")
        period = positive("period", period)
        if period < self.dt:
            raise ValueError(f"period must be >= dt = {self.dt} s, got {period!r}")
        eta = finite("eta", eta, low=0.0, high=1.0, high_open=True)
        substeps = integer("substeps", substeps, low=1, high=1000)
        hold_position_tolerance = positive("hold_position_tolerance", hold_position_tolerance)
        hold_speed_tolerance = positive("hold_speed_tolerance", hold_speed_tolerance)
        brake_time = positive("brake_time", brake_time)
        self.realtime = bool(choice("realtime", realtime, (True, False)))
        self.planning_budget = finite("planning_budget", planning_budget, low=0.0, high=1000.0, low_open=True)
        self.refine_iterations = integer("refine_iterations", refine_iterations, low=0, high=100)
        self.refine_tolerance = positive("refine_tolerance", refine_tolerance)
        self.max_catch_ups = integer("max_catch_ups", max_catch_ups, low=0, high=1000)
        planning_lead = positive("planning_lead", planning_lead)
        self.lead_steps = max(1, round(planning_lead / self.dt))
        self.max_lead_steps = max(self.lead_steps, round(4.0 * period / self.dt))
        self.params = params or ArmParameters()
        self.period, self.eta = period, eta
        self.identify = bool(identify)
        self.hold_position_tolerance = hold_position_tolerance
        self.hold_speed_tolerance = hold_speed_tolerance
        self.brake_steps = max(1, round(brake_time / self.dt))
        self.tracking = tracking or TrackingWeights()
        self.seed = int(seed)
        self.horizon_steps = None if horizon_steps is None else int(horizon_steps)
        self.objective = choice("objective", objective, OBJECTIVES)
        cfg = planner_config or PlannerConfig(substeps=substeps)
        if min_period is not None:
            min_period = finite("min_period", min_period, low=self.dt, high=100.0)
        cfg = dataclasses.replace(cfg, objective=self.objective, min_period=min_period or cfg.min_period)
        if library is True:
            # A larger basis of the time objective starts from the 8-term library, padded with zeros.
            library_basis = min(cfg.n_basis, LIBRARY_BASIS) if self.objective == "time" else cfg.n_basis
            library = default_library(round(self.params.H, 6), library_basis, cfg.coarse_steps, self.objective)
        elif library is False:
            library = None
        self.planner = CyclePlanner(self.params, dt, torque_limit, period, eta, cfg, library, seed)
        self._planner_config = self.planner.config
        coefficients = self.params.coefficients()
        self.identify_friction = bool(choice("identify_friction", identify_friction, (True, False)))
        self.estimator = HEstimator(
            self.params.H,
            friction=self.identify_friction,
            nominal_friction=(self.params.b2 / coefficients[2], self.params.coulomb2 / coefficients[2]),
            coulomb_velocity=self.params.coulomb_velocity,
        )
        self.front_end = SensorFrontEnd(
            self.params,
            dt,
            substeps,
            mode=sensors,
            delay_steps=delay_steps,
            counts=encoder_counts,
            identify_delay=bool(choice("identify_delay", identify_delay, (True, False))),
            max_delay_steps=max_delay_steps,
        )
        self.inertia_estimator = InertiaEstimator(coefficients[0], coefficients[2])
        self.told_time_constant = finite("actuator_time_constant (s)", actuator_time_constant, low=0.0, high=10.0)
        self.lag_compensator = LagCompensator(self.told_time_constant, self.dt, self.torque_limit)
        self.lag_identifier: LagIdentifier | None = None
        if choice("identify_lag", identify_lag, (True, False)):
            candidates = tuple(sorted({*DEFAULT_TIME_CONSTANTS, self.told_time_constant}))
            identifier = self.front_end.delay_identifier
            max_delay = identifier.max_delay_steps if identifier is not None else self.front_end.told_delay_steps
            self.lag_identifier = LagIdentifier(
                self.params, dt, substeps, time_constants=candidates,
                initial_time_constant=self.told_time_constant, max_delay_steps=max_delay,
            )  # fmt: skip
        if self.realtime:
            _warm_up(self.params, self.dt, cfg)
            if library is not None:
                library.candidates(0.0, 0.0, 0.0, 1)  # its first look-up touches every array once
        self.reset()

    @property
    def delay_steps(self) -> int:
        """The loop delay (control steps) the expert predicts through: the one given, or the one identified."""
        return self.front_end.delay_steps

    @classmethod
    def from_env(cls, env: Any, **overrides: Any) -> SteeringExpert:
        """Build from the env's nominal parameters, ``dt``, torque limit, speed scale and time limit.

        The planning model keeps its own ``substeps`` (4 unless overridden), not the env's.
        """
        kwargs = cls.settings_from_env(env)
        spec = getattr(env, "spec", None)
        if spec is not None and spec.max_episode_steps:
            kwargs["horizon_steps"] = int(spec.max_episode_steps)
        kwargs.update(overrides)
        return cls(**kwargs)

    @property
    def H_estimate(self) -> float:
        """The ``H`` the next plan will use (the nominal one when identification is off)."""
        if not self.identify:
            return self.params.H
        # Clamped as well as guarded at each cycle start (_guard_estimate): a plan is never made on an absurd H.
        low, high = (factor * self.params.H for factor in self.estimator.bounds)
        H = self.estimator.estimate
        return min(max(H, low), high) if math.isfinite(H) else self.params.H

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], Any]:
        """SB3's ``predict``; every fault is also appended to ``diagnostics["faults"]`` with its time."""
        shape = np.shape(observation)
        if shape not in ((OBSERVATION_DIM,), (1, OBSERVATION_DIM)) and not (
            len(shape) == 2 and shape[1] == OBSERVATION_DIM
        ):
            # Checked here so that the message names the shape as given, e.g. a transposed (12, 1).
            raise ValueError(f"observation must have shape ({OBSERVATION_DIM},) or (1, {OBSERVATION_DIM}), got {shape}")
        action, state = super().predict(observation, state, episode_start, deterministic)
        obs = np.asarray(observation, dtype=np.float64)
        if not np.all(np.isfinite(obs)):
            # The base class held still; this cycle's record now has a gap, so it must not feed the identification.
            self.diagnostics["nonfinite_observations"] += 1
            self._cycle_corrupted = True
            self.front_end.observe(None)  # the plant still receives this step's (zero) torque
            if self.lag_identifier is not None:
                self.lag_identifier.observe(None, self.delay_steps)
                self.lag_identifier.commanded(0.0)
            self.front_end.commanded(self.lag_compensator.commanded(0.0))
        fault = self.diagnostics["last_fault"]
        faults = self.diagnostics["faults"]
        if fault and (not faults or faults[-1][1] != fault) and len(faults) < 100:
            faults.append(((self.step_count - 1) * self.dt, fault))
        return action, state

    def reset(self) -> None:
        super().reset()
        self.planner.rng = np.random.default_rng(self.seed)
        if hasattr(self, "_planner_config"):
            self.planner.config = self._planner_config  # an encoder's period floor lasts one episode
        if hasattr(self, "estimator"):
            self.estimator.reset()
            self.inertia_estimator.reset()
            self.front_end.reset()
            self.lag_compensator.set_time_constant(self.told_time_constant)
            self.lag_compensator.reset()
            if self.lag_identifier is not None:
                self.lag_identifier.reset()
        self._raised_floor = False  # the period floor of an encoder or a lagging drive is in force
        self._late_plan = False  # a plan would have ended after the episode: the final hold has begun
        self._balancing = False  # the final hold shares the passive joint's drift with joint 1
        self._cycle_torques: list[float] = []
        self._recording = False
        self._plan: CyclePlan | None = None
        self._gains = np.zeros((0, 4))
        self._k = 0
        self._cycle_states: list[FloatArray] = []
        self._brake_left = 0
        self._failed_in_row = 0  # plans from measured states that failed since the last cycle started
        self._last_start_error = math.inf
        self._stop_correcting = False
        self._cycle_corrupted = False
        self._cycle_delay_steps = self.delay_steps
        self._cycle_time_constant = self.lag_compensator.time_constant
        self._job: _PlanJob | None = None
        self._model_key: tuple[Any, ...] | None = None
        self._model = self.params
        self.diagnostics = {
            "mode": "idle",
            "cycles": [],
            "clipped_steps": 0,
            "planner_failures": 0,
            "H_fallbacks": 0,
            "nonfinite_observations": 0,
            "last_fault": "",
            "faults": [],
            "H_estimate": self.params.H,
            "realtime": self.realtime,
            # Planning work charged in the last call and the most in any call (estimated ns; realtime only).
            "step_work": 0.0,
            "max_step_work": 0.0,
            "plans_discarded": 0,
            "refine_failures": 0,
            # Plans that would have ended after the episode, so not started.
            "late_plans": 0,
            # When the final hold began to share the passive joint's drift with joint 1 (None: it did not).
            "balanced_hold_time": None,
        }

    # ----------------------------------------------------------------------------------

    def model(self) -> ArmParameters:
        """The model the next plan uses: nominal, or with the identified ``H`` (inertias, friction)."""
        if not self.identify:
            return self.params
        H = self.H_estimate
        inertias = self.inertia_estimator.estimate
        # The estimates change at cycle ends only, while the hold law asks for the model every step.
        key = (H, None if inertias is None else tuple(inertias), self.estimator.friction_estimate)
        if key != self._model_key:
            self._model_key, self._model = key, self._identified_model(H, inertias)
        return self._model

    def _identified_model(self, H: float, inertias: FloatArray | None) -> ArmParameters:
        if inertias is not None:
            model = with_inertias(self.params, H, float(inertias[0]), float(inertias[1]))
        else:
            model = self.params if H == self.params.H else with_H(self.params, H)
        if not self.identify_friction or self.estimator.friction_estimate == self.estimator.nominal_friction:
            return model
        beta, gamma = self.estimator.friction_estimate
        d = model.coefficients()[2]
        with_friction = model.replace(b2=beta * d, coulomb2=gamma * d)
        try:
            validate_friction_stiffness(with_friction, self.dt, self.planner.config.substeps)
        except ValueError:
            self.diagnostics["last_fault"] = "identified friction too stiff for the planning model: not used"
            return model
        return with_friction

    def compute_torque(self, state: FloatArray, target: FloatArray) -> float:
        reading = state
        state = self.front_end.observe(reading)
        if self.lag_identifier is not None:
            # The replay needs exact readings; an encoder's are a lost reading to it, as to the delay's.
            exact = self.front_end.in_use == "exact"
            delays = self.front_end.delay_identifier
            rival = float(np.min(delays.costs)) / delays.windows if delays is not None and delays.windows else None
            tau = self.lag_identifier.observe(reading if exact else None, self.delay_steps, rival)
            if tau != self.lag_compensator.time_constant:
                self.lag_compensator.set_time_constant(tau, self.lag_identifier.applied_torque())
                self.diagnostics["lag_time_constant"] = tau
        # Differenced encoder speeds need long cycles to average over: with an encoder the time objective's
        # period floor rises to ``period`` (4096 counts: 63 % success at the 0.1 s floor). The front end can
        # know that from the first reading, before the first plan, and can take it back at the first move
        # (exact angles that fitted an encoder's grid by chance): the floor follows it. A lagging drive needs
        # the same floor: its inverse commands about tau times the torque's rate beyond the plan, which a
        # short cycle at the time objective's torque margin does not leave (30 ms at the 0.48 s cycles of
        # the 0.1 s floor: the tracking saturates and the error stalls near 1e-3 rad).
        slow = self.front_end.in_use == "encoder" or self.lag_compensator.alpha < 1.0
        if slow != self._raised_floor:
            self._raised_floor = slow
            floor = self._planner_config.min_period
            self.planner.config = dataclasses.replace(
                self.planner.config, min_period=max(floor, self.period) if slow else floor
            )
        self._recording = False
        self._step_work = 0.0
        try:
            torque = self._torque(state, target)
        except Exception as exc:  # never raise mid-episode: brake and report instead
            self.diagnostics["last_fault"] = f"{type(exc).__name__}: {exc}"
            self._plan, self._brake_left, self._recording = None, self.brake_steps, False
            self._job = None
            torque = self._brake(state)
        torque = self._limit(torque)
        # What the drive receives: the env's action is float32 and clipped to the limit; through its lag it
        # applies ``applied``, which the delay prediction and the identification must see.
        command = self.lag_compensator.command(torque)
        action = float(np.float32(min(max(command / self.torque_limit, -1.0), 1.0)))
        applied = self.lag_compensator.commanded(action * self.torque_limit)
        if self.lag_identifier is not None:
            self.lag_identifier.commanded(action * self.torque_limit)
        self.front_end.commanded(applied)
        if self._recording:
            self._cycle_torques.append(applied if self.lag_compensator.alpha < 1.0 else torque)
        if self.realtime:
            self.diagnostics["step_work"] = self._step_work
            self.diagnostics["max_step_work"] = max(self.diagnostics["max_step_work"], self._step_work)
        return action * self.torque_limit

    def _torque(self, state: FloatArray, target: FloatArray) -> float:
        if self._plan is not None and self._k < self._plan.torques.size:
            torque = self._track(state)
            if self._job is not None:
                self._advance(self._job)
            return torque
        ended = self._plan is not None
        if ended:
            self._finish_cycle(state, target)
        if self._brake_left > 0:
            self._discard_job()
            self._brake_left -= 1
            self.diagnostics["mode"] = "brake"
            return self._brake(state)
        if self._should_hold(state, target):
            self._discard_job()
            self.diagnostics["mode"] = "hold"
            return self._final_hold_torque(state, target)
        wait = self._last_cycle_wait()
        if wait > 0 and not self.realtime:
            self.diagnostics["mode"] = "hold"
            return self._hold_torque(state)
        if wait > 0 and (self._job is None or self._job.ahead):
            # The last cycle's plan is made now for the state the hold leads to, and starts then.
            self._discard_job()
            self._guard_estimate()
            self._job = self._new_job(state, target, self.model(), ahead=False, lead=wait)
        if self.realtime:
            return self._start_cycle_realtime(state, target, ended)
        return self._start_cycle(state, target)

    def _hold_torque(self, state: FloatArray) -> float:
        # Damp joint 1 only: the passive joint's residual speed can only be removed by a maneuver.
        return float(torque_for_acceleration(self.model(), state, -HOLD_DAMPING * state[2]))

    def _remaining_steps(self) -> int | None:
        """Control steps from the moment this call's torque acts to the episode's end (None: no horizon)."""
        if self.horizon_steps is None:
            return None
        return self.horizon_steps - self.step_count - self.delay_steps

    def _no_cycle_fits(self) -> bool:
        """Whether no cycle can end before the episode does: the final hold."""
        remaining = self._remaining_steps()
        if remaining is None:
            return False
        return self._late_plan or remaining < round(self.planner.period / self.dt)

    def _last_cycle_wait(self) -> int:
        """Steps to hold before the episode's last cycle, so that it ends ``LAST_CYCLE_MARGIN`` before the episode.

        The passive joint drifts at the residual speed a cycle leaves until the episode ends,
        and only a cycle removes that speed; so the last cycle should end late. That needs
        the cycles' length in advance: the effort objective's period, or the time
        objective's once its floor is the period (an encoder's). Zero while another cycle
        could still follow this one, and for any other period. In real time the last
        cycle's plan is made at once, for the state ``wait`` steps later (a planning lead).
        """
        remaining = self._remaining_steps()
        known_length = self.objective == "effort" or self.planner.config.min_period >= self.period
        if remaining is None or not known_length:
            return 0
        cycle_steps = round(self.planner.period / self.dt)
        if remaining >= 2 * cycle_steps:
            return 0
        return max(remaining - cycle_steps - round(LAST_CYCLE_MARGIN / self.dt), 0)

    def _ends_in_time(self, plan: CyclePlan) -> bool:
        """Whether ``plan``, started by this call's torque, ends before the episode does."""
        remaining = self._remaining_steps()
        return remaining is None or plan.torques.size <= remaining

    def _hold_late(self, state: FloatArray, target: FloatArray) -> float:
        """A plan would end after the episode: no cycle starts any more, the final hold begins."""
        self._late_plan = True
        self.diagnostics["late_plans"] += 1
        self.diagnostics["mode"] = "hold"
        return self._final_hold_torque(state, target)

    def _final_hold_torque(self, state: FloatArray, target: FloatArray) -> float:
        """The hold; in the final hold, joint 1 also shares the passive joint's drift when it matters.

        Near rest the passive joint obeys ``ddq2 = -a ddq1`` with ``a = 1 + H cos q2`` (its
        momentum ``dq2 + a dq1`` changes only with friction and terms quadratic in the speeds),
        so ``Z = e2 + a e1`` moves only with that momentum, whatever joint 1 does: it ends at
        ``Z_f = Z - (dq2 + a dq1) R`` after the remaining time ``R``. The plain hold stops
        joint 1 where it is and leaves all of ``Z_f`` to the passive joint; the errors
        ``e1_f = sign(a) Z_f / (1 + |a|)`` and ``e2_f = Z_f - a e1_f`` share it equally, the
        least largest final error. Once the plain hold's predicted final error exceeds
        ``FINAL_HOLD_FRACTION`` of the tolerance, a critically damped servo moves joint 1 to
        that share for the rest of the episode (recomputed every step from the estimate).
        An arm that settles well inside the tolerance keeps the plain hold.
        """
        remaining = self._remaining_steps()
        if remaining is None or not self._no_cycle_fits():
            return self._hold_torque(state)
        model = self.model()
        coefficients = model.coefficients()
        a = 1.0 + coefficients[1] / coefficients[2] * math.cos(state[1])
        e = joint_errors(state, target)
        drift = (state[3] + a * state[2]) * max(remaining, 0) * self.dt
        z_final = float(e[1] + a * e[0] - drift)
        if not self._balancing:
            e1_plain = float(e[0] - state[2] / HOLD_DAMPING)
            plain = max(abs(e1_plain), abs(z_final - a * e1_plain))
            if plain <= FINAL_HOLD_FRACTION * POS_TOL:
                return self._hold_torque(state)
            self._balancing = True
            self.diagnostics["balanced_hold_time"] = self.step_count * self.dt
        e1_goal = balanced_share(z_final, a)
        k = FINAL_HOLD_BANDWIDTH
        ddq1 = k * k * (float(e[0]) - e1_goal) - 2.0 * k * state[2]
        return float(torque_for_acceleration(model, state, ddq1))

    def _should_hold(self, state: FloatArray, target: FloatArray) -> bool:
        e = np.abs(joint_errors(state, target))
        speed = np.abs(state[2:])
        resolution = self.front_end.resolution
        # The dead band: an error the sensors cannot resolve is no reason for a maneuver. A reading is
        # a count either side of the angle, and a speed below two counts per period moves the arm by
        # less than the sensors can see within a cycle.
        position_band = np.maximum(self.hold_position_tolerance, DEAD_BAND_COUNTS * resolution.position)
        speed_band = np.maximum(
            self.hold_speed_tolerance,
            np.maximum(resolution.speed, DEAD_BAND_COUNTS * resolution.position / self.planner.period),
        )
        if np.all(e <= position_band) and np.all(speed <= speed_band):
            return True
        # A cycle that cannot end before the episode does would leave the arm mid-maneuver; its
        # torques act only after the loop delay.
        if self._no_cycle_fits():
            return True
        # Inside the success tolerance, a correction cycle that failed to improve is not repeated:
        # each cycle is a large maneuver, and a model error makes it land no closer.
        if not _inside_tolerance(state, target):
            return False
        if self._stop_correcting and self.objective == "time" and self.horizon_steps is not None:
            # The hold damps joint 1 only, so the passive joint drifts at its speed: stop correcting only if
            # that drift stays inside the tolerance until the episode ends. The short cycles of the time
            # objective leave residual speeds of about 1e-3 rad/s under model error, enough to drift out.
            remaining = max(self.horizon_steps - self.step_count, 0) * self.dt
            if e[1] + speed[1] * remaining > POS_TOL:
                return False
        return self._stop_correcting

    def _guard_estimate(self) -> None:
        """A diverged or corrupted estimate of ``H`` goes back to nominal, and the diagnostics say so."""
        if not self.identify or self.estimator.in_bounds(self.estimator.estimate):
            return
        low, high = (factor * self.params.H for factor in self.estimator.bounds)
        bad = self.estimator.estimate
        self.estimator.reset()
        self.inertia_estimator.reset()
        self.diagnostics["H_fallbacks"] += 1
        self.diagnostics["last_fault"] = (
            f"H estimate {bad:.4g} outside [{low:.4g}, {high:.4g}]: back to nominal H = {self.params.H:.4g}"
        )

    def _start_cycle(self, state: FloatArray, target: FloatArray) -> float:
        self._guard_estimate()
        H = self.H_estimate
        model = self.model()
        plan = self.planner.plan(state, target, model=model, retry=self._failed_in_row)
        if plan.success and not self._ends_in_time(plan):
            return self._hold_late(state, target)
        record = self._cycle_record(state, target, plan, H)
        if not plan.success:
            return self._plan_failed(state, target, plan)
        self._begin_cycle(state, plan, model, record)
        return self._track(state)

    def _cycle_record(self, state: FloatArray, target: FloatArray, plan: CyclePlan, H: float) -> dict[str, Any]:
        record = {
            "start_time": self.step_count * self.dt,
            "start_error": float(np.max(np.abs(joint_errors(state, target)))),
            "start_speed": float(np.max(np.abs(state[2:]))),
            "success": plan.success,
            "reason": plan.reason,
            "period": plan.period,
            "solve_time": plan.solve_time,
            "candidates": plan.candidates,
            "iterations": plan.iterations,
            "peak_planned_torque": plan.peak_torque,
            "H_used": H,
            "friction_used": self.estimator.friction_estimate,
            "via": plan.via,
        }
        self.diagnostics["cycles"].append(record)
        return record

    def _plan_failed(self, state: FloatArray, target: FloatArray, plan: CyclePlan) -> float:
        self.diagnostics["planner_failures"] += 1
        self._failed_in_row += 1
        if self._failed_in_row > MAX_RETRY_LEVEL and _inside_tolerance(state, target):
            # Every search length has failed, and the arm is already inside the success tolerance: a
            # finite maneuver for an error this small is not found here, and each further search costs
            # seconds (on development tasks with bearing friction, two thirds of the expert's time).
            self._stop_correcting = True
        self.diagnostics["last_fault"] = f"planner failed ({plan.reason}): braking, retry in {self.brake_steps} steps"
        self._brake_left = self.brake_steps - 1
        self.diagnostics["mode"] = "brake"
        return self._brake(state)

    def _begin_cycle(
        self,
        state: FloatArray,
        plan: CyclePlan,
        model: ArmParameters,
        record: dict[str, Any],
        gains: FloatArray | None = None,
    ) -> None:
        if gains is None:
            gains = tvlqr_gains(model, plan.states, plan.torques, self.dt, self.planner.config.substeps, self.tracking)
        self._gains = gains
        self._plan, self._k, self._cycle_states, self._cycle_torques = plan, 0, [], []
        self._failed_in_row = 0
        self._cycle_corrupted = False
        self._cycle_delay_steps = self.delay_steps
        self._cycle_time_constant = self.lag_compensator.time_constant
        self._cycle_start_error = record["start_error"]
        self.diagnostics["mode"] = "steer"

    # ---------------------------------------------------------------- real-time planning

    def _new_job(
        self, state: FloatArray, target: FloatArray, model: ArmParameters, ahead: bool, lead: int = 0
    ) -> _PlanJob:
        work = PlanningWork(self.planning_budget * 1e6)
        steps = self._job_steps(
            state,
            target,
            model,
            work,
            lead,
            AHEAD_MINIMAX_ITERATIONS if ahead else None,
            0 if ahead else self._failed_in_row,
        )
        return _PlanJob(steps, work, model, self.step_count, ahead, lead)

    def _measured_job(self, state: FloatArray, target: FloatArray, lead: int | None = None) -> _PlanJob:
        """A plan from a measured state: for the state ``lead`` steps later when the arm moves, else for this one."""
        moving = bool(np.any(np.abs(state[2:]) > self.hold_speed_tolerance))
        lead = (self.lead_steps if lead is None else lead) if moving else 0
        return self._new_job(state, target, self.model(), ahead=False, lead=lead)

    def _job_steps(
        self,
        state: FloatArray,
        target: FloatArray,
        model: ArmParameters,
        work: PlanningWork,
        lead: int,
        minimax_iterations: int | None = None,
        retry: int = 0,
    ) -> Generator[None, None, tuple[CyclePlan, FloatArray, FloatArray]]:
        """The start state, the plan, its TVLQR gains (resumable too), its sensitivity."""
        if lead:
            state = yield from self._predict_hold(state, lead, model, work)
        plan = yield from self.planner.plan_steps(
            state, target, model=model, work=work, minimax_iterations=minimax_iterations, retry=retry
        )
        if not plan.success:
            return plan, np.zeros((0, 4)), np.zeros((4, 0))
        substeps = self.planner.config.substeps
        if work.spent + plan.torques.size * 40.0 * substeps * BLOCK_EVALUATION_NS > work.budget:
            yield  # the linearisation is one batch: it starts a call
        gains = yield from tvlqr_gains_steps(
            model, plan.states, plan.torques, self.dt, substeps, self.tracking,
            work, 40.0 * substeps * BLOCK_EVALUATION_NS, RICCATI_STEP_WORK,
        )  # fmt: skip
        jacobian = np.zeros((4, 0))
        if self.refine_iterations:
            jacobian = yield from self.planner.sensitivity_steps(plan, model, work)
        return plan, gains, jacobian

    def _predict_hold(
        self, state: FloatArray, steps: int, model: ArmParameters, work: PlanningWork
    ) -> Generator[None, None, FloatArray]:
        """The state ``steps`` control steps ahead on ``model`` while the expert holds (``_hold_torque``)."""
        x = np.array(state, dtype=np.float64)
        for _ in range(steps):
            if work.exhausted:
                yield
            tau = float(torque_for_acceleration(model, x, -HOLD_DAMPING * x[2]))
            tau = min(max(tau, -self.torque_limit), self.torque_limit) if math.isfinite(tau) else 0.0
            x = step(model, x, tau, self.dt, self.planner.config.substeps)
            work.charge(PREDICTION_STEP_WORK)
        return x

    def _advance(self, job: _PlanJob) -> None:
        before = job.work.total
        job.advance()
        self._step_work += job.work.total - before

    def _discard_job(self) -> None:
        if self._job is not None:
            self.diagnostics["plans_discarded"] += 1
            self._job = None

    def _refine_work(self, plan: CyclePlan) -> float:
        """The most work of a cycle start's refinement: one exact rollout and one solve per iteration."""
        cfg = self.planner.config
        problem = ShootingProblem(self.params, self.dt, cfg.substeps, cfg.n_basis, plan.period)
        return self.refine_iterations * (problem.row_cost + problem.call_cost + ITERATION_OVERHEAD_WORK)

    def _start_cycle_realtime(self, state: FloatArray, target: FloatArray, ended: bool) -> float:
        """Advance the cycle's plan by one call's budget; start the cycle in the first call that finds it ready.

        ``ended``: this call has closed a cycle (identification included), so a plan still
        to be computed starts at the next call.
        """
        job = self._job
        if job is None:
            self._guard_estimate()
            job = self._job = self._measured_job(state, target)
        fresh = job.plan is None
        if fresh and not ended:
            self._advance(job)
        plan = job.plan
        early = self.step_count < job.requested_step + job.lead
        if plan is None or early or (fresh and job.work.spent + self._refine_work(plan) > job.work.budget):
            # Not ready, not yet at the state it was made for, or no room left in this call for the refinement.
            self.diagnostics["mode"] = "plan"
            return self._hold_torque(state)
        self._job = None
        plan.solve_time = job.wall
        if not plan.success and job.ahead:
            # No plan from the predicted end state: the measured one decides, as in the synchronous expert.
            self.diagnostics["plans_discarded"] += 1
            self._guard_estimate()
            self._job = self._measured_job(state, target)
            self.diagnostics["mode"] = "plan"
            return self._hold_torque(state)
        if not plan.success:
            self._cycle_record(state, target, plan, job.model.H).update(self._job_record(job, None))
            return self._plan_failed(state, target, plan)
        if not self._ends_in_time(plan):
            self._job = None
            return self._hold_late(state, target)
        self._guard_estimate()
        model, refined = job.model, None
        if self.refine_iterations and not self._starts_here(job, plan, state):
            model = self.model()
            work = PlanningWork()
            # The measured angles are wrapped; the plan's are continuous from where it was made.
            start = np.array(state, dtype=np.float64)
            start[:2] = plan.states[0, :2] + state_deviation(state, plan.states[0])[:2]
            refine = self.planner.refine_steps(
                plan, job.jacobian, start, model, self.refine_iterations, self.refine_tolerance, work
            )
            refined = run_to_end(refine)
            self._step_work += work.total
            if refined is None or not refined.success:
                return self._catch_up(job, refined, state, target, model)
            refined.solve_time = plan.solve_time
            plan = refined
        record = self._cycle_record(state, target, plan, model.H)
        record.update(self._job_record(job, refined is not None if self.refine_iterations else None))
        # The gains of the plan as made: the refinement moves the trajectory too little to change them.
        self._begin_cycle(state, plan, model, record, job.gains)
        if self._needs_next_cycle(plan, target):
            self._job = self._new_job(plan.states[-1], target, model, ahead=True)
        return self._track(state)

    def _catch_up(
        self, job: _PlanJob, best: CyclePlan | None, state: FloatArray, target: FloatArray, model: ArmParameters
    ) -> float:
        """A refinement fell short: retry next step from the best iterate, re-anchored here; give up after a few."""
        self.diagnostics["refine_failures"] += 1
        job.catch_ups += 1
        if best is None or job.catch_ups > self.max_catch_ups:
            self.diagnostics["plans_discarded"] += 1
            took = job.work.calls
            if job.ahead or took > job.lead:
                # Made for a state the arm is no longer near (a missed end state, or a plan that took longer
                # than its lead while the arm moved): plan afresh, for the state twice that long ahead.
                lead = min(max(2 * took, self.lead_steps), self.max_lead_steps)
                self._job = self._measured_job(state, target, lead)
            else:
                # Made for the state the arm is in and still out of reach: a failed plan, as the synchronous expert has them.
                self._job = None
                last = job.plan
                assert last is not None
                failed = CyclePlan(
                    False, "plan out of reach of the measured state", last.coefficients, last.period, last.goal
                )
                self._cycle_record(state, target, failed, model.H).update(self._job_record(job, False))
                return self._plan_failed(state, target, failed)
        else:
            work = PlanningWork()
            job.jacobian = run_to_end(self.planner.sensitivity_steps(best, model, work))
            self._step_work += work.total
            job.plan, job.model = dataclasses.replace(best, success=True), model
            self._job = job
        self.diagnostics["mode"] = "plan"
        return self._hold_torque(state)

    def _starts_here(self, job: _PlanJob, plan: CyclePlan, state: FloatArray) -> bool:
        """Whether ``plan`` starts exactly at ``state`` and the next plan would use the same model."""
        return bool(np.array_equal(plan.states[0], state)) and self.model() == job.model

    def _job_record(self, job: _PlanJob, refined: bool | None) -> dict[str, Any]:
        return {
            "planned_ahead": job.ahead,
            "requested_time": job.requested_step * self.dt,
            "H_requested": job.requested_H,
            "plan_steps": job.work.calls,
            "plan_work": job.work.total,
            "refined": refined,
        }

    def _needs_next_cycle(self, plan: CyclePlan, target: FloatArray) -> bool:
        """Whether the plan's own end state is outside the hold tolerance, so another cycle will follow."""
        end = plan.states[-1]
        e = np.abs(joint_errors(end, target))
        return not (np.all(e <= self.hold_position_tolerance) and np.all(np.abs(end[2:]) <= self.hold_speed_tolerance))

    def _track(self, state: FloatArray) -> float:
        plan, k = self._plan, self._k
        assert plan is not None
        self._cycle_states.append(np.array(state, dtype=np.float64))
        self._recording = True
        self._k += 1
        return float(plan.torques[k] - self._gains[k] @ state_deviation(state, plan.states[k]))

    def _finish_cycle(self, state: FloatArray, target: FloatArray) -> None:
        plan = self._plan
        assert plan is not None
        self._cycle_states.append(np.array(state, dtype=np.float64))
        measured = np.asarray(self._cycle_states)
        end_error = float(np.max(np.abs(joint_errors(state, target))))
        record = self.diagnostics["cycles"][-1]
        record["end_error"] = end_error
        record["end_speed"] = float(np.max(np.abs(state[2:])))
        record["end_deviation"] = float(np.max(np.abs(state_deviation(state, plan.states[-1]))))
        # States predicted through a delay that changed mid-cycle mix two models of the loop: they teach nothing.
        delay_changed = self.delay_steps != self._cycle_delay_steps
        lag_changed = self.lag_compensator.time_constant != self._cycle_time_constant
        if self.identify and self._cycle_corrupted:
            self.diagnostics["last_fault"] = "cycle had non-finite observations: not used for identification"
        elif self.identify and delay_changed:
            self.diagnostics["last_fault"] = (
                "the loop delay was identified during the cycle: not used for identification"
            )
        elif self.identify and lag_changed:
            self.diagnostics["last_fault"] = (
                "the actuator lag was identified during the cycle: not used for identification"
            )
        elif self.identify:
            if measured.shape == plan.states.shape:
                self.estimator.update(measured, self.dt, plan.states, record["H_used"], record["friction_used"])
            else:
                self.estimator.update(measured, self.dt)
            if len(self._cycle_torques) == measured.shape[0] - 1:
                self.inertia_estimator.update(measured, self._cycle_torques, self.dt, self.estimator.estimate)
            if self.estimator.fell_back:
                self.diagnostics["H_fallbacks"] += 1
            for estimator in (self.estimator, self.inertia_estimator):
                if estimator.last_fault:
                    self.diagnostics["last_fault"] = estimator.last_fault
                    estimator.last_fault = ""
        self.diagnostics["H_estimate"] = self.H_estimate
        if not plan.via and not delay_changed and not lag_changed:
            self._stop_correcting = end_error >= 0.5 * self._cycle_start_error
        self._plan, self._cycle_states = None, []

    def _brake(self, state: FloatArray) -> float:
        """Bring joint 1 to rest; the passive joint coasts. Computed torque on the nominal model."""
        ddq1 = -state[2] / max(4.0 * self.dt, 0.05)
        return float(torque_for_acceleration(self.params, np.asarray(state, dtype=np.float64), ddq1))

    def _limit(self, torque: float) -> float:
        if not math.isfinite(torque):
            self.diagnostics["last_fault"] = "non-finite torque: holding still"
            return 0.0
        if abs(torque) > self.torque_limit:
            self.diagnostics["clipped_steps"] += 1
            self.diagnostics["max_requested_torque"] = max(
                abs(torque), self.diagnostics.get("max_requested_torque", 0.0)
            )
            return math.copysign(self.torque_limit, torque)
        return torque
