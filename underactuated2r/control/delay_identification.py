"""Loop-delay identification: which delay, in control steps, makes the controller's model explain its readings.

A torque commanded at step ``k`` may act only at step ``k + d``: a transport delay in
the drive, a late sensor, or both, which for the loop are the same thing. The controller
knows its commanded torques and its readings; ``DelayIdentifier`` replays every
candidate delay ``d = 0 .. max_delay_steps`` on the controller's model:

- over each window of ``window_steps`` control steps it rolls the model forward from the
  reading at the window start with the torques that delay ``d`` would have applied
  (zeros before the first command, as a delayed drive starts) and compares the predicted
  angles with the reading at the window end;
- windows in which every candidate would have applied the same torques carry no
  evidence and are skipped; so are windows with a lost reading;
- each candidate's cost is its sum of squared angle errors (rad^2) over the episode.

The estimate starts at ``initial_delay_steps`` and moves to the cheapest candidate once
at least ``min_windows`` informative windows were seen and that candidate costs less than
``switch_ratio`` times the current estimate's cost and less than ``decisive_ratio`` times
the runner-up's. A correct model predicts the correct delay to within integration error
and every other delay to within the effect of a torque shifted by a step, so both ratios
are decisive after a fraction of a cycle. Under model mismatch every candidate errs, and
the ratios keep the estimate from following the mismatch; a first-order actuator lag,
which no whole-step delay explains, leaves neighbouring candidates about as cheap as each
other, so the estimate stays where it was. Measured on the expert's first cycle after
``min_windows`` windows: runner-up ratios 0.4 to 0.5 for a 30 ms lag (0.7 to 0.85 by the
episode's end) and near 1 for 100 ms, against below 1e-12 for a pure delay on the exact
model and 0.04 to 0.22 for a 3-step delay with a 25 % heavier passive link. Once the cheapest candidate costs less than ``settle_ratio`` times the second
cheapest over ``3 * min_windows`` windows the estimate is settled and the replay stops
(it costs ``(max_delay_steps + 1) * window_steps`` model steps per control step until then).

The readings must be the state (angles and speeds); an encoder's quantised angles and
differenced speeds make the replay's start state too uncertain over a short window, so
``underactuated2r.control.state_estimation.SensorFrontEnd`` identifies the delay only
while it takes the readings as exact.
"""

from __future__ import annotations

import collections

import numpy as np
from numpy.typing import ArrayLike, NDArray

from underactuated2r._validate import finite, finite_array, integer
from underactuated2r.model import STATE_DIM, ArmParameters, step_into, validate_integration

__all__ = ["DEFAULT_MAX_DELAY_STEPS", "DelayIdentifier"]

FloatArray = NDArray[np.float64]

#: Candidate delays 0 .. 10 control steps (100 ms at the default ``dt``).
DEFAULT_MAX_DELAY_STEPS = 10
#: A torque difference below this (N m) between candidates' windows is no evidence.
INFORMATIVE_TORQUE = 1e-6


def _wrap(angle: FloatArray) -> FloatArray:
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


class DelayIdentifier:
    """The loop delay (control steps) that best explains the readings on the controller's model.

    Args:
        params: the controller's model (default: the nominal arm).
        dt: control step (s).
        substeps: RK4 substeps per control step of the replay.
        max_delay_steps: largest candidate delay, in [0, 1000].
        initial_delay_steps: the estimate before any evidence (a told delay), in [0, max_delay_steps].
        window_steps: control steps per replay window, in [1, 1000].
        min_windows: informative windows before the estimate may move, >= 1.
        switch_ratio: a candidate replaces the estimate when its cost is below this times
            the estimate's, in (0, 1), ...
        decisive_ratio: ... and below this times the runner-up's, in (0, 1).
        settle_ratio: the replay stops when the cheapest candidate's cost is below this
            times the second cheapest's, in (0, switch_ratio].

    Per control step: ``observe(reading)`` with the step's reading (``None`` if lost),
    then ``commanded(torque)`` with the torque commanded for it. ``delay_steps`` is the
    current estimate, ``costs`` the candidates' costs.
    """

    def __init__(
        self,
        params: ArmParameters | None = None,
        dt: float = 0.01,
        substeps: int = 4,
        *,
        max_delay_steps: int = DEFAULT_MAX_DELAY_STEPS,
        initial_delay_steps: int = 0,
        window_steps: int = 10,
        min_windows: int = 30,
        switch_ratio: float = 0.25,
        decisive_ratio: float = 0.3,
        settle_ratio: float = 0.01,
    ) -> None:
        if params is not None and not isinstance(params, ArmParameters):
            raise ValueError(f"params must be an ArmParameters, got {type(params).__name__}")
        self.params = params or ArmParameters()
        self.dt, self.substeps = validate_integration(dt, substeps)
        self.max_delay_steps = integer("max_delay_steps (control steps)", max_delay_steps, low=0, high=1000)
        self.initial_delay_steps = integer(
            "delay_steps (control steps)", initial_delay_steps, low=0, high=self.max_delay_steps
        )
        self.window_steps = integer("window_steps (control steps)", window_steps, low=1, high=1000)
        self.min_windows = integer("min_windows", min_windows, low=1)
        self.switch_ratio = finite("switch_ratio", switch_ratio, low=0.0, high=1.0, low_open=True, high_open=True)
        self.decisive_ratio = finite("decisive_ratio", decisive_ratio, low=0.0, high=1.0, low_open=True, high_open=True)
        self.settle_ratio = finite("settle_ratio", settle_ratio, low=0.0, high=self.switch_ratio, low_open=True)
        self._coefficients = self.params.coefficients()
        self.reset()

    def reset(self, initial_delay_steps: int | None = None) -> None:
        """Forget the episode; the estimate returns to ``initial_delay_steps`` (or the one given)."""
        if initial_delay_steps is not None:
            self.initial_delay_steps = integer(
                "delay_steps (control steps)", initial_delay_steps, low=0, high=self.max_delay_steps
            )
        self.delay_steps = self.initial_delay_steps
        self.costs = np.zeros(self.max_delay_steps + 1)
        self.windows = 0
        self.settled = self.max_delay_steps == 0
        self._readings: collections.deque[FloatArray | None] = collections.deque(maxlen=self.window_steps + 1)
        history = self.window_steps + self.max_delay_steps
        self._torques: collections.deque[float] = collections.deque([0.0] * history, maxlen=history)

    @property
    def candidates(self) -> range:
        return range(self.max_delay_steps + 1)

    def observe(self, reading: ArrayLike | None) -> int:
        """Take this step's reading (``(4,)`` state, or ``None``); returns the delay estimate."""
        z = None if reading is None else finite_array("reading", reading, shape=(STATE_DIM,))
        self._readings.append(z)
        if self.settled or len(self._readings) <= self.window_steps:
            return self.delay_steps
        start, end = self._readings[0], self._readings[-1]
        if start is None or end is None:
            return self.delay_steps
        torques = np.asarray(self._torques)  # oldest first; the last is the torque commanded at the previous step
        m = self.window_steps
        applied = np.array([torques[len(torques) - m - d : len(torques) - d] for d in self.candidates])
        if np.max(np.abs(applied - applied[0])) <= INFORMATIVE_TORQUE:
            return self.delay_steps
        state, out = np.empty(STATE_DIM), np.empty(STATE_DIM)
        for d in self.candidates:
            state[:] = start
            for u in applied[d]:
                step_into(self._coefficients, state, float(u), self.dt, self.substeps, out)
                state, out = out, state
            self.costs[d] += float(np.sum(_wrap(end[:2] - state[:2]) ** 2))
        self.windows += 1
        self._decide()
        return self.delay_steps

    def commanded(self, torque: float) -> None:
        """The torque (N m) commanded at this step, after ``observe``."""
        self._torques.append(finite("torque (N m)", torque))

    def _decide(self) -> None:
        if self.windows < self.min_windows:
            return
        order = np.argsort(self.costs, kind="stable")
        best, runner_up = int(order[0]), int(order[1])
        if (
            best != self.delay_steps
            and self.costs[best] < self.switch_ratio * self.costs[self.delay_steps]
            and self.costs[best] < self.decisive_ratio * self.costs[runner_up]
        ):
            self.delay_steps = best
        if (
            self.windows >= 3 * self.min_windows
            and best == self.delay_steps
            and self.costs[best] < self.settle_ratio * self.costs[runner_up]
        ):
            self.settled = True
