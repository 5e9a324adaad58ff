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
brakes joint 1 to rest and tries again; it never raises in the middle of an episode.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from underactuated2r._validate import finite, integer, positive
from underactuated2r.control.base import OBSERVATION_DIM, Controller
from underactuated2r.control.identification import HEstimator, InertiaEstimator
from underactuated2r.control.planner import (
    CyclePlan,
    CyclePlanner,
    PlannerConfig,
    SolutionLibrary,
    default_library,
    with_H,
    with_inertias,
)
from underactuated2r.control.tracking import TrackingWeights, state_deviation, tvlqr_gains
from underactuated2r.metrics import POS_TOL, VEL_TOL, joint_errors
from underactuated2r.model import ArmParameters, torque_for_acceleration

__all__ = [
    "SteeringExpert",
]

FloatArray = NDArray[np.float64]


class SteeringExpert(Controller):
    """Iterative-steering expert with the SB3 ``predict`` / ``reset`` interface.

    Args:
        params: the expert's model of the arm (possibly wrong); default the nominal arm.
        dt: control step (s) of the env it drives.
        torque_limit: the env's torque limit (N m).
        period: default cycle period ``T`` (s); stretched per cycle when the torque needs it.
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
            env's time limit). Inside the success tolerance, no cycle is started that
            could not end before the episode does.
        seed: seed of the planner's multi-starts (reset with every episode).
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
        self.params = params or ArmParameters()
        self.period, self.eta = period, eta
        self.identify = bool(identify)
        self.hold_position_tolerance = hold_position_tolerance
        self.hold_speed_tolerance = hold_speed_tolerance
        self.brake_steps = max(1, round(brake_time / self.dt))
        self.tracking = tracking or TrackingWeights()
        self.seed = int(seed)
        self.horizon_steps = None if horizon_steps is None else int(horizon_steps)
        cfg = planner_config or PlannerConfig(substeps=substeps)
        if library is True:
            library = default_library(round(self.params.H, 6), cfg.n_basis, cfg.coarse_steps)
        elif library is False:
            library = None
        self.planner = CyclePlanner(self.params, dt, torque_limit, period, eta, cfg, library, seed)
        self.estimator = HEstimator(self.params.H)
        coefficients = self.params.coefficients()
        self.inertia_estimator = InertiaEstimator(coefficients[0], coefficients[2])
        self.reset()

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
        fault = self.diagnostics["last_fault"]
        faults = self.diagnostics["faults"]
        if fault and (not faults or faults[-1][1] != fault) and len(faults) < 100:
            faults.append(((self.step_count - 1) * self.dt, fault))
        return action, state

    def reset(self) -> None:
        super().reset()
        self.planner.rng = np.random.default_rng(self.seed)
        if hasattr(self, "estimator"):
            self.estimator.reset()
            self.inertia_estimator.reset()
        self._cycle_torques: list[float] = []
        self._recording = False
        self._plan: CyclePlan | None = None
        self._gains = np.zeros((0, 4))
        self._k = 0
        self._cycle_states: list[FloatArray] = []
        self._brake_left = 0
        self._last_start_error = math.inf
        self._stop_correcting = False
        self._cycle_corrupted = False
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
        }

    # ----------------------------------------------------------------------------------

    def model(self) -> ArmParameters:
        """The model the next plan uses: nominal, or with the identified ``H`` (and inertias)."""
        if not self.identify:
            return self.params
        H = self.H_estimate
        inertias = self.inertia_estimator.estimate
        if inertias is not None:
            return with_inertias(self.params, H, float(inertias[0]), float(inertias[1]))
        return self.params if H == self.params.H else with_H(self.params, H)

    def compute_torque(self, state: FloatArray, target: FloatArray) -> float:
        self._recording = False
        try:
            torque = self._torque(state, target)
        except Exception as exc:  # never raise mid-episode: brake and report instead
            self.diagnostics["last_fault"] = f"{type(exc).__name__}: {exc}"
            self._plan, self._brake_left, self._recording = None, self.brake_steps, False
            torque = self._brake(state)
        torque = self._limit(torque)
        if self._recording:
            self._cycle_torques.append(torque)
        return torque

    def _torque(self, state: FloatArray, target: FloatArray) -> float:
        if self._plan is not None and self._k < self._plan.torques.size:
            return self._track(state)
        if self._plan is not None:
            self._finish_cycle(state, target)
        if self._brake_left > 0:
            self._brake_left -= 1
            self.diagnostics["mode"] = "brake"
            return self._brake(state)
        if self._should_hold(state, target):
            self.diagnostics["mode"] = "hold"
            # Damp joint 1 only: the passive joint's residual speed can only be removed by a maneuver.
            return float(torque_for_acceleration(self.model(), state, -5.0 * state[2]))
        return self._start_cycle(state, target)

    def _should_hold(self, state: FloatArray, target: FloatArray) -> bool:
        e = np.abs(joint_errors(state, target))
        speed = np.abs(state[2:])
        if np.all(e <= self.hold_position_tolerance) and np.all(speed <= self.hold_speed_tolerance):
            return True
        # Inside the success tolerance, a correction cycle that failed to improve is not repeated:
        # each cycle is a large maneuver, and a model error makes it land no closer.
        if not (np.all(e <= POS_TOL) and np.all(speed <= VEL_TOL)):
            return False
        if self.horizon_steps is not None:
            cycle_steps = round(self.planner.period / self.dt)
            if self.step_count + cycle_steps > self.horizon_steps:
                return True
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
        plan = self.planner.plan(state, target, model=model)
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
            "via": plan.via,
        }
        self.diagnostics["cycles"].append(record)
        if not plan.success:
            self.diagnostics["planner_failures"] += 1
            self.diagnostics["last_fault"] = (
                f"planner failed ({plan.reason}): braking, retry in {self.brake_steps} steps"
            )
            self._brake_left = self.brake_steps - 1
            self.diagnostics["mode"] = "brake"
            return self._brake(state)
        self._gains = tvlqr_gains(
            model, plan.states, plan.torques, self.dt, self.planner.config.substeps, self.tracking
        )
        self._plan, self._k, self._cycle_states, self._cycle_torques = plan, 0, [], []
        self._cycle_corrupted = False
        self._cycle_start_error = record["start_error"]
        self.diagnostics["mode"] = "steer"
        return self._track(state)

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
        if self.identify and self._cycle_corrupted:
            self.diagnostics["last_fault"] = "cycle had non-finite observations: not used for identification"
        elif self.identify:
            if measured.shape == plan.states.shape:
                self.estimator.update(measured, self.dt, plan.states, record["H_used"])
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
        if not plan.via:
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
