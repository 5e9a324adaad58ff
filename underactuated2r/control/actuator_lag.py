"""First-order actuator lag: its inverse for a controller's commands, and its identification from exact readings.

A drive whose torque follows its setpoint through a first-order lag applies, at control
step ``k``,

    applied_k = applied_{k-1} + alpha (command_k - applied_{k-1}),   alpha = 1 - exp(-dt / tau),

the exact discretisation of ``tau d(applied)/dt = command - applied`` at the control rate
(``underactuated2r.envs.perturbations.ActuatorLag`` simulates it). A rest-to-rest steering
cycle is sensitive to the torque's *shape*, not only to its timing: a pure delay shifts the
whole cycle and the arm, which has no gravity, makes the same maneuver later, but a lag
bends the torque profile, and the passive joint, which moves through the second-order
effect of that profile, ends every cycle off its target by an amount that does not shrink
with the error. Measured on 10 development tasks, the expert without compensation
converges on 50 % at ``tau`` = 10 ms and none at 30 ms.

``LagCompensator`` inverts the lag: to apply ``u_k`` it commands

    command_k = (u_k - (1 - alpha) applied_{k-1}) / alpha,

saturated to the torque limit, and keeps ``applied`` from what it actually commanded, so
after a saturated step it knows the torque the plant gets. On the nominal lag the applied
torque is the desired one exactly (up to the env's float32 action).

``LagIdentifier`` finds ``tau`` as ``DelayIdentifier`` finds a delay: every candidate time
constant filters the commanded torques from the episode's start (the drive starts at rest),
and over each window of ``window_steps`` control steps the controller's model is rolled
forward from the reading at the window start with each candidate's applied torques, shifted
by the loop delay in use; a candidate's cost is its sum of squared angle errors (rad^2).
Windows where every candidate applies the same torques carry no evidence. The estimate
moves to the cheapest candidate once ``min_windows`` informative windows were seen and it
costs less than ``switch_ratio`` times the current estimate's cost. Neighbouring candidates
explain a lag nearly equally well, so there is no runner-up test; model mismatch, which no
lag explains, makes every candidate err alike and leaves the estimate where it was. After
``settle_windows`` informative windows the estimate is final for the episode and the replay
stops (until then it costs ``len(time_constants) * window_steps`` model steps per control step).
"""

from __future__ import annotations

import collections
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from underactuated2r._validate import finite, finite_array, integer
from underactuated2r.model import STATE_DIM, ArmParameters, step_batch_into, validate_integration

__all__ = ["DEFAULT_TIME_CONSTANTS", "LagCompensator", "LagIdentifier", "lag_responsiveness"]

FloatArray = NDArray[np.float64]

#: Candidate time constants (s): none, then 2.5 ms to 150 ms, finer where a drive's current loop usually is.
DEFAULT_TIME_CONSTANTS = (0.0, 0.0025, 0.005, 0.0075, 0.01, 0.015, 0.02, 0.025, 0.03, 0.04, 0.05, 0.06, 0.07,
                          0.085, 0.1, 0.12, 0.15)  # fmt: skip
#: A torque difference below this (N m) between candidates' windows is no evidence.
INFORMATIVE_TORQUE = 1e-6


def lag_responsiveness(time_constant: float, dt: float) -> float:
    """``alpha = 1 - exp(-dt / tau)`` of a first-order lag sampled at ``dt`` (1 for ``tau = 0``: no lag)."""
    tau = finite("time_constant (s)", time_constant, low=0.0, high=1000.0)
    dt = finite("dt (s)", dt, low=0.0, high=1000.0, low_open=True)
    return 1.0 if tau == 0.0 else 1.0 - math.exp(-dt / tau)


def _wrap(angle: FloatArray) -> FloatArray:
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


class LagCompensator:
    """The commands that make a first-order lag of time constant ``time_constant`` apply the torques wanted.

    Args:
        time_constant: the lag's time constant (s), >= 0 (0: commands pass unchanged).
        dt: control step (s).
        torque_limit: the drive's setpoint limit (N m); commands saturate to it.

    Per control step: ``command(wanted)`` returns the torque to command (N m); then
    ``applied`` is the torque the lag delivers for it.
    """

    def __init__(self, time_constant: float = 0.0, dt: float = 0.01, torque_limit: float = 5.0) -> None:
        self.dt = finite("dt (s)", dt, low=0.0, high=1000.0, low_open=True)
        self.torque_limit = finite("torque_limit (N m)", torque_limit, low=0.0, low_open=True)
        self.set_time_constant(time_constant)
        self.applied = 0.0

    def set_time_constant(self, time_constant: float, applied: float | None = None) -> None:
        """Use another time constant from now on; ``applied``: the lag's state, if known better than ours."""
        self.alpha = lag_responsiveness(time_constant, self.dt)
        self.time_constant = float(time_constant)
        if applied is not None:
            self.applied = finite("applied (N m)", applied)

    def reset(self) -> None:
        """The drive starts at rest (zero torque) every episode."""
        self.applied = 0.0

    def command(self, wanted: float) -> float:
        """The saturated command (N m) whose lagged torque is ``wanted`` (N m), as near as the limit allows."""
        wanted = finite("wanted torque (N m)", wanted)
        if self.alpha == 1.0:
            return min(max(wanted, -self.torque_limit), self.torque_limit)
        raw = (wanted - (1.0 - self.alpha) * self.applied) / self.alpha
        return min(max(raw, -self.torque_limit), self.torque_limit)

    def commanded(self, command: float) -> float:
        """Record the command actually sent (after the caller's own rounding); returns the torque it applies."""
        command = finite("command (N m)", command)
        self.applied = command if self.alpha == 1.0 else self.applied + self.alpha * (command - self.applied)
        return self.applied


class LagIdentifier:
    """The first-order actuator lag (s) that best explains exact readings on the controller's model.

    Args:
        params: the controller's model (default: the nominal arm).
        dt: control step (s).
        substeps: RK4 substeps per control step of the replay.
        time_constants: the candidates (s), distinct, each in [0, 10]; 0 must be among them.
        initial_time_constant: the estimate before any evidence (a told lag), one of the candidates.
        max_delay_steps: the largest loop delay the replay will be asked to shift by, in [0, 1000].
        window_steps: control steps per replay window, in [1, 1000].
        min_windows: informative windows before the estimate may move, >= 1.
        switch_ratio: a candidate replaces the estimate when its cost is below this times
            the estimate's, in (0, 1).
        settle_windows: informative windows after which the estimate is final, >= ``min_windows``.

    Per control step: ``observe(reading, delay_steps)`` with the step's reading (``None`` if
    lost) and the loop delay in use, then ``commanded(torque)`` with the torque commanded for
    the step (before the lag). ``time_constant`` is the current estimate, ``costs`` the
    candidates' costs, ``applied_torque(c)`` candidate ``c``'s lag state.
    """

    def __init__(
        self,
        params: ArmParameters | None = None,
        dt: float = 0.01,
        substeps: int = 4,
        *,
        time_constants: tuple[float, ...] = DEFAULT_TIME_CONSTANTS,
        initial_time_constant: float = 0.0,
        max_delay_steps: int = 10,
        window_steps: int = 10,
        min_windows: int = 30,
        switch_ratio: float = 0.25,
        settle_windows: int = 300,
    ) -> None:
        if params is not None and not isinstance(params, ArmParameters):
            raise ValueError(f"params must be an ArmParameters, got {type(params).__name__}")
        self.params = params or ArmParameters()
        self.dt, self.substeps = validate_integration(dt, substeps)
        taus = np.array([finite("time_constants (s)", t, low=0.0, high=10.0) for t in time_constants], dtype=float)
        if taus.size < 2 or len(set(taus.tolist())) != taus.size or 0.0 not in taus:
            raise ValueError(
                f"time_constants must be at least two distinct values including 0, got {tuple(time_constants)}"
            )
        self.time_constants = taus
        self.alphas = np.array([lag_responsiveness(t, self.dt) for t in taus])
        self.max_delay_steps = integer("max_delay_steps (control steps)", max_delay_steps, low=0, high=1000)
        self.window_steps = integer("window_steps (control steps)", window_steps, low=1, high=1000)
        self.min_windows = integer("min_windows", min_windows, low=1)
        self.switch_ratio = finite("switch_ratio", switch_ratio, low=0.0, high=1.0, low_open=True, high_open=True)
        self.settle_windows = integer("settle_windows", settle_windows, low=self.min_windows)
        self.initial_time_constant = self._candidate("initial_time_constant", initial_time_constant)
        self._coefficients = self.params.coefficients()
        self.reset()

    def _candidate(self, name: str, time_constant: float) -> float:
        tau = finite(f"{name} (s)", time_constant, low=0.0)
        if tau not in self.time_constants:
            raise ValueError(f"{name} must be one of the candidates {tuple(self.time_constants.tolist())}, got {tau!r}")
        return tau

    def reset(self, initial_time_constant: float | None = None) -> None:
        """Forget the episode; the estimate returns to ``initial_time_constant`` (or the one given)."""
        if initial_time_constant is not None:
            self.initial_time_constant = self._candidate("initial_time_constant", initial_time_constant)
        self.index = int(np.flatnonzero(self.time_constants == self.initial_time_constant)[0])
        self.costs = np.zeros(self.time_constants.size)
        self.windows = 0
        self.settled = False
        self._delay_steps = 0
        self._readings: collections.deque[FloatArray | None] = collections.deque(maxlen=self.window_steps + 1)
        self._lagged = np.zeros(self.time_constants.size)
        history = self.window_steps + self.max_delay_steps
        self._history: collections.deque[FloatArray] = collections.deque(
            [np.zeros(self.time_constants.size)] * history, maxlen=history
        )

    @property
    def time_constant(self) -> float:
        """The current estimate (s)."""
        return float(self.time_constants[self.index])

    def applied_torque(self, index: int | None = None) -> float:
        """The torque (N m) candidate ``index`` (default: the estimate) applies for the last command."""
        return float(self._lagged[self.index if index is None else index])

    def observe(self, reading: ArrayLike | None, delay_steps: int = 0, rival_cost: float | None = None) -> float:
        """Take this step's reading (``(4,)`` state, or ``None``) under loop delay ``delay_steps``; returns the estimate.

        ``rival_cost``: the least cost per informative window with which a whole-step delay and
        no lag explains the same readings (``DelayIdentifier``), if one is being identified. The
        lag then moves only when it explains the readings ``switch_ratio`` times better still, so
        that an unknown delay is not taken for a lag while it is being found. A change of
        ``delay_steps`` restarts the costs: they were replayed with the old delay.
        """
        z = None if reading is None else finite_array("reading", reading, shape=(STATE_DIM,))
        d = integer("delay_steps (control steps)", delay_steps, low=0, high=self.max_delay_steps)
        if rival_cost is not None:
            rival_cost = finite("rival_cost (rad^2)", rival_cost, low=0.0)
        if d != self._delay_steps:
            self._delay_steps = d
            self.costs[:] = 0.0
            self.windows = 0
            self.settled = False
        self._readings.append(z)
        if self.settled or len(self._readings) <= self.window_steps:
            return self.time_constant
        start, end = self._readings[0], self._readings[-1]
        if start is None or end is None:
            return self.time_constant
        m = self.window_steps
        history = list(self._history)  # oldest first; the last is the lag state after the previous command
        applied = np.array(history[len(history) - m - d : len(history) - d]).T  # (candidates, m)
        if np.max(np.abs(applied - applied[0])) <= INFORMATIVE_TORQUE:
            return self.time_constant
        states = np.ascontiguousarray(np.broadcast_to(start, (self.time_constants.size, STATE_DIM)))
        out = np.empty_like(states)
        for k in range(m):
            step_batch_into(
                self._coefficients, states, np.ascontiguousarray(applied[:, k]), self.dt, self.substeps, out
            )
            states, out = out, states
        self.costs += np.sum(_wrap(end[:2] - states[:, :2]) ** 2, axis=1)
        self.windows += 1
        self._decide(rival_cost)
        return self.time_constant

    def commanded(self, torque: float) -> None:
        """The torque (N m) commanded at this step, after ``observe``: every candidate's lag follows it."""
        self._lagged = self._lagged + self.alphas * (finite("torque (N m)", torque) - self._lagged)
        self._history.append(self._lagged.copy())

    def _decide(self, rival_cost: float | None) -> None:
        if self.windows < self.min_windows:
            return
        best = int(np.argmin(self.costs))
        beats_rival = rival_cost is None or self.costs[best] / self.windows < self.switch_ratio * rival_cost
        if best != self.index and self.costs[best] < self.switch_ratio * self.costs[self.index] and beats_rival:
            self.index = best
        if self.windows >= self.settle_windows:
            self.settled = True
