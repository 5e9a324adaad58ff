"""The expert's sensor front end: an extended Kalman filter on its own model, with prediction through the loop delay.

``StateEstimator`` turns the measured state a controller decodes from each observation
(encoder angles, and speeds that may be differenced from those angles) into a filtered
state, and rolls that state forward through the torques already commanded but not yet
acting (Smith-predictor style), so that a controller plans from where the arm will be
when its next torque acts.

Use, once per control step::

    est = StateEstimator(params, dt, delay_steps=k)
    x = est.reset(measured_state)               # at the episode's first observation
    # every step: filter, predict, decide, tell the estimator what was commanded
    x = est.update(measured_state)               # the torque applied meanwhile comes from the queue
                                                 # (update(None) for a step whose reading was lost)
    x_at_action = est.predicted_state()          # = x when k = 0
    torque = controller(x_at_action)
    est.commanded(torque)

Model. The state is ``[theta1, theta2, dtheta1, dtheta2]``. Prediction is the model's
discrete flow ``underactuated2r.model.step`` (RK4 with ``substeps``, torque held over
``dt``), linearised by ``model.step_jacobians`` at the previous estimate. The model's
error is an unknown acceleration on each joint, white over the step, of standard
deviation ``sigma_j = sqrt(process_noise^2 + (model_error a_j)^2)`` (rad/s^2), with
``a_j`` the joint's acceleration predicted over the step: ``process_noise`` covers what
does not scale with the motion (bearing friction, a disturbance), ``model_error`` the
relative error of masses and inertias, whose effect grows with the acceleration. Per
joint ``Q = sigma_j^2 [[dt^4/3, dt^3/2], [dt^3/2, dt^2]]`` (white-noise acceleration:
speed variance ``(sigma_j dt)^2`` per step). So the filter leans on its model where the
arm moves slowly, at the end of a maneuver, and on the angles during one. The filtered
angles are wrapped to ``(-pi, pi]``, like ``decode_observation``'s, and angle innovations
are wrapped, so a reading across ``+-pi`` is no jump of ``2 pi``.

Measurements. The two angles always, with standard deviation ``angle_noise`` (rad; the
default is that of a 4096-count encoder's quantisation, ``q / sqrt(12)`` with
``q = 2 pi / 4096``). The speeds, with ``speed_noise`` (rad/s), according to
``speed_measurements``:

- ``"use"``: always measurements;
- ``"ignore"``: never (the filter infers the speeds from the angles and the model);
- ``"auto"`` (default): ignored while every measured speed equals the backward
  difference of the measured angles over ``dt`` (to float32 rounding: the tolerance is
  ``SPEED_MATCH_ANGLE / dt + SPEED_MATCH_RELATIVE |speed|``), as differenced speeds do;
  used from the first step where they differ while the arm moves, which a tachometer's
  speeds do at once (their difference from the angles' is the acceleration's
  ``a dt / 2`` and, under quantisation, up to ``q / dt``). The decision is kept until
  ``reset``. Differenced speeds that something else corrupts afterwards (noise added to
  them) no longer match and would be trusted: give ``"ignore"`` then.

Exact state. ``angle_noise`` and ``speed_noise`` tiny (``EXACT``, 1e-12) with
``speed_measurements="use"`` and ``process_noise > 0`` make the gain the identity to
within ``noise^2 / process covariance``: ``update`` returns the measured state to ~1e-12,
so a controller built for exact state behaves as before. ``exact_state_estimator(params,
dt)`` builds that configuration.

Delay. ``delay_steps = k`` is the total loop delay in control steps between a
measurement and the torque it causes (``ActionDelay(k)``, ``ObservationDelay(k)`` or any
split of ``k`` between them: they are the same loop). The estimator keeps the torques
commanded with ``commanded``; at a measurement the ``k`` newest have not acted on the
measured state yet, and the one before them is the torque applied over the interval
that ended at this measurement, which ``update`` uses for its prediction unless it is
given ``applied_torque``. ``reset`` queues ``k`` zero torques, as ``ActionDelay`` starts
with. ``predicted_state()`` rolls the filtered state through the ``k`` queued torques:
the state at which the next commanded torque will act.

``resolution`` is what the sensors can resolve at the filtered state: 3 standard
deviations of the filtered covariance per joint, the position one never below the
measurement's own resolution ``sqrt(12) angle_noise`` (one count for an encoder), since
a quantisation error is constant while the arm is still and does not average down the
way the covariance assumes.

Cost: one ``step_into``, one ``step_jacobians`` and a dozen 4x4 products per ``update``,
a few tens of microseconds; ``predicted_state`` adds one ``step_into`` per delay step.
"""

from __future__ import annotations

import collections
import math
from typing import Any, NamedTuple

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from underactuated2r._validate import choice, finite, finite_array, integer, nonnegative
from underactuated2r.control.delay_identification import DEFAULT_MAX_DELAY_STEPS, DelayIdentifier
from underactuated2r.model import STATE_DIM, ArmParameters, step_into, step_jacobians, validate_integration

__all__ = [
    "COUNT_TOLERANCE",
    "DEFAULT_ANGLE_NOISE",
    "DEFAULT_MODEL_ERROR",
    "DEFAULT_PROCESS_NOISE",
    "DEFAULT_SPEED_NOISE",
    "DESIGNED_DENOMINATORS",
    "ENCODER_COUNTS",
    "EXACT",
    "GRID_TOLERANCE",
    "MIN_QUANTUM",
    "RESOLUTION_SIGMAS",
    "SENSOR_MODES",
    "SPEED_MATCH_ANGLE",
    "SPEED_MATCH_RELATIVE",
    "SPEED_MEASUREMENTS",
    "Resolution",
    "SensorFrontEnd",
    "StateEstimator",
    "exact_state_estimator",
    "grid_counts",
]

FloatArray = NDArray[np.float64]

#: Standard deviation (rad) of a 4096-count encoder's quantisation error, uniform over one count.
DEFAULT_ANGLE_NOISE = 2.0 * math.pi / 4096 / math.sqrt(12.0)
#: Standard deviation (rad/s) of measured speeds when they are used (a good tachometer).
DEFAULT_SPEED_NOISE = 1e-3
#: Standard deviation (rad/s^2) of the model's acceleration error that does not scale with the motion:
#: bearing friction of 1e-3 N m on the passive joint is ~0.07 rad/s^2 on the nominal arm.
DEFAULT_PROCESS_NOISE = 0.3
#: Relative error of the model's accelerations: mass and inertia errors of a few per cent.
DEFAULT_MODEL_ERROR = 0.05
#: Measurement noise (rad, rad/s) that makes the filter return its measurements.
EXACT = 1e-12
#: Standard deviations in ``resolution``.
RESOLUTION_SIGMAS = 3.0
#: Angle error (rad) allowed in the differenced-speed test: a float32 cos/sin pair decodes to ~1e-7 rad.
SPEED_MATCH_ANGLE = 1e-6
#: Relative speed error allowed in the differenced-speed test: float32 speeds carry ~6e-8.
SPEED_MATCH_RELATIVE = 1e-6
SPEED_MEASUREMENTS = ("auto", "use", "ignore")

_TWO_PI = 2.0 * math.pi


def _wrap(angle: FloatArray) -> FloatArray:
    """Angles to ``[-pi, pi)``."""
    return (angle + math.pi) % _TWO_PI - math.pi


def _wrap_state(x: FloatArray) -> None:
    """Angles of ``x`` to ``(-pi, pi]``, in place: the convention of ``decode_observation``."""
    x[:2] = -_wrap(-x[:2])


class Resolution(NamedTuple):
    """What the sensors resolve, per joint: ``position`` (rad) and ``speed`` (rad/s), each ``(2,)``."""

    position: FloatArray
    speed: FloatArray


class StateEstimator:
    """Extended Kalman filter on the controller's model, with Smith-style prediction through the loop delay.

    Args:
        params: the controller's model of the arm (default: the nominal arm).
        dt: control step (s).
        substeps: RK4 substeps per control step of the prediction model.
        angle_noise: measurement standard deviation of each angle (rad), in (0, pi].
        speed_noise: measurement standard deviation of each speed (rad/s), > 0; used only
            when the speeds are.
        process_noise: standard deviation of the model's acceleration error that does not
            scale with the motion (rad/s^2), >= 0.
        model_error: relative error of the model's predicted accelerations, in [0, 1].
        speed_measurements: ``"auto"``, ``"use"`` or ``"ignore"`` (module docstring).
        delay_steps: total loop delay ``k`` (control steps) between a measurement and the
            torque it causes, in [0, 1000].

    See the module docstring for the model, the speed test, the delay bookkeeping and the
    exact-state configuration.
    """

    def __init__(
        self,
        params: ArmParameters | None = None,
        dt: float = 0.01,
        substeps: int = 4,
        *,
        angle_noise: float = DEFAULT_ANGLE_NOISE,
        speed_noise: float = DEFAULT_SPEED_NOISE,
        process_noise: float = DEFAULT_PROCESS_NOISE,
        model_error: float = DEFAULT_MODEL_ERROR,
        speed_measurements: str = "auto",
        delay_steps: int = 0,
    ) -> None:
        if params is not None and not isinstance(params, ArmParameters):
            raise ValueError(f"params must be an ArmParameters, got {type(params).__name__}")
        self.params = params or ArmParameters()
        self.dt, self.substeps = validate_integration(dt, substeps)
        self.angle_noise = finite("angle_noise (rad)", angle_noise, low=0.0, high=math.pi, low_open=True)
        self.speed_noise = finite("speed_noise (rad/s)", speed_noise, low=0.0, low_open=True)
        self.process_noise = nonnegative("process_noise (rad/s^2)", process_noise)
        self.model_error = finite("model_error (relative)", model_error, low=0.0, high=1.0)
        self.speed_measurements = choice("speed_measurements", speed_measurements, SPEED_MEASUREMENTS)
        self.delay_steps = integer("delay_steps (control steps)", delay_steps, low=0, high=1000)
        self._coefficients = self.params.coefficients()
        dt_ = self.dt
        self._Q_shape = np.array([[dt_**4 / 3.0, dt_**3 / 2.0], [dt_**3 / 2.0, dt_**2]])
        self._noise = np.array([self.process_noise, self.model_error])
        self._R_diag = np.array([self.angle_noise**2] * 2 + [self.speed_noise**2] * 2)
        self._gain = np.zeros((STATE_DIM, STATE_DIM))
        self._x = np.zeros(STATE_DIM)
        self._x_prior = np.empty(STATE_DIM)
        self._P = np.zeros((STATE_DIM, STATE_DIM))
        self._pending: collections.deque[float] = collections.deque()
        self._previous_angles = np.zeros(2)
        self._previous_valid = True
        self._speeds_independent = False
        self._speeds_used = False
        self.reset(np.zeros(STATE_DIM))

    # ------------------------------------------------------------------ API
    def reset(
        self, state: ArrayLike, covariance: ArrayLike | None = None, pending: ArrayLike | None = None
    ) -> FloatArray:
        """Start an episode at the measured ``state`` ``(4,)``; returns it (angles wrapped).

        ``covariance`` ``(4, 4)`` is the initial uncertainty; default: the angles'
        ``angle_noise^2`` and, for the speeds, the variance of one differenced reading,
        ``2 (angle_noise / dt)^2``, or ``speed_noise^2`` when the speeds are used. Queues
        ``pending``, the ``delay_steps`` torques (N m) commanded and still in flight, oldest
        first (default: zeros, as ``ActionDelay`` starts), and forgets the ``"auto"`` speed
        decision.
        """
        x = finite_array("state", state, shape=(STATE_DIM,))
        if covariance is None:
            trusted = self.speed_measurements == "use"
            speed_var = self.speed_noise**2 if trusted else 2.0 * (self.angle_noise / self.dt) ** 2
            P = np.diag([self.angle_noise**2] * 2 + [speed_var] * 2)
        else:
            P = finite_array("covariance", covariance, shape=(STATE_DIM, STATE_DIM))
            if not np.allclose(P, P.T, rtol=1e-9, atol=0.0) or np.any(np.linalg.eigvalsh(0.5 * (P + P.T)) < 0):
                raise ValueError("covariance must be symmetric positive semi-definite")
        self._x[:] = x
        _wrap_state(self._x)
        self._P[:] = 0.5 * (P + P.T)
        self._previous_angles[:] = x[:2]
        self._previous_valid = True
        self._speeds_independent = False
        self._speeds_used = self.speed_measurements == "use"
        if pending is None:
            self._pending = collections.deque([0.0] * self.delay_steps)
        else:
            queue = finite_array("pending", pending, shape=(self.delay_steps,))
            self._pending = collections.deque(float(u) for u in queue)
        return self._x.copy()

    def update(self, measured_state: ArrayLike | None, applied_torque: float | None = None) -> FloatArray:
        """Filter one new measurement ``[theta1, theta2, dtheta1, dtheta2]``; returns the filtered state.

        ``applied_torque`` (N m) is the torque that acted over the interval that ended at
        this measurement. Default: the one ``commanded`` ``delay_steps + 1`` calls ago,
        which the queue holds; without such a command it must be given.

        ``measured_state=None`` is a step without a measurement (a lost or non-finite
        reading): the model predicts, the uncertainty grows, and the step's torque is
        consumed as usual, so the queue stays in step with the plant.
        """
        z = None if measured_state is None else finite_array("measured_state", measured_state, shape=(STATE_DIM,))
        queued = len(self._pending) > self.delay_steps
        if applied_torque is None:
            if not queued:
                raise ValueError(
                    "applied_torque must be given: no torque was commanded (commanded()) "
                    f"delay_steps + 1 = {self.delay_steps + 1} updates ago"
                )
            u = self._pending.popleft()
        else:
            u = finite("applied_torque (N m)", applied_torque)
            if queued:
                self._pending.popleft()
        self._predict(u)
        if z is None:
            _wrap_state(self._x)
            self._previous_valid = False
            return self._x.copy()
        use_speeds = self._decide_speeds(z)
        self._correct(z, use_speeds)
        self._previous_angles[:] = z[:2]
        self._previous_valid = True
        return self._x.copy()

    def commanded(self, torque: float) -> None:
        """Record the torque (N m) just commanded; it acts on the plant ``delay_steps`` steps from now."""
        self._pending.append(finite("torque (N m)", torque))

    def set_angle_noise(self, angle_noise: float) -> None:
        """Take ``angle_noise`` (rad, in (0, pi]) for the angles from the next ``update`` on; the covariance stays.

        For a sensor whose resolution is learnt from its readings: an encoder count found finer.
        """
        self.angle_noise = finite("angle_noise (rad)", angle_noise, low=0.0, high=math.pi, low_open=True)
        self._R_diag[:2] = self.angle_noise**2

    def shift_angles(self, delta: float) -> None:
        """Move both angle estimates and the last angles read by ``delta`` (rad): the readings' reference moved.

        The speed test of ``"auto"`` compares each reading with the last one, so a reference
        moved between them would read as a speed that no difference explains.
        """
        delta = finite("delta (rad)", delta)
        self._x[:2] += delta
        _wrap_state(self._x)
        self._previous_angles += delta

    def predicted_state(self) -> FloatArray:
        """The filtered state rolled forward through the ``delay_steps`` torques not yet acting (angles wrapped).

        That is where the arm will be when the next commanded torque starts acting; with
        ``delay_steps = 0`` it is the filtered state.
        """
        x = self._x.copy()
        out = np.empty(STATE_DIM)
        for k, u in enumerate(self._pending):
            if k >= self.delay_steps:
                break  # a command beyond the delay (commanded() called again before update) acts later still
            step_into(self._coefficients, x, u, self.dt, self.substeps, out)
            x, out = out, x
        _wrap_state(x)
        return x

    # ----------------------------------------------------------- accessors
    @property
    def state(self) -> FloatArray:
        """The filtered state (a copy)."""
        return self._x.copy()

    @property
    def covariance(self) -> FloatArray:
        """The filtered covariance ``(4, 4)`` (a copy)."""
        return self._P.copy()

    @property
    def pending_torques(self) -> tuple[float, ...]:
        """The commanded torques not yet applied at the last measurement, oldest first."""
        return tuple(self._pending)

    @property
    def speeds_used(self) -> bool:
        """Whether the measured speeds are treated as measurements (``"auto"``: its current decision)."""
        return self._speeds_used

    @property
    def resolution(self) -> Resolution:
        """``RESOLUTION_SIGMAS`` standard deviations of the filtered state per joint; positions floored at one count."""
        sigma = np.sqrt(np.maximum(np.diag(self._P), 0.0))
        position = np.maximum(RESOLUTION_SIGMAS * sigma[:2], math.sqrt(12.0) * self.angle_noise)
        return Resolution(position=position, speed=RESOLUTION_SIGMAS * sigma[2:])

    def settings(self) -> dict[str, Any]:
        """The constructor's keyword arguments, so that a copy can be built."""
        return {
            "params": self.params,
            "dt": self.dt,
            "substeps": self.substeps,
            "angle_noise": self.angle_noise,
            "speed_noise": self.speed_noise,
            "process_noise": self.process_noise,
            "model_error": self.model_error,
            "speed_measurements": self.speed_measurements,
            "delay_steps": self.delay_steps,
        }

    # -------------------------------------------------------------- helpers
    def _predict(self, u: float) -> None:
        A = step_jacobians(self.params, self._x, u, self.dt, self.substeps)[0][0]
        step_into(self._coefficients, self._x, u, self.dt, self.substeps, self._x_prior)
        _propagate_covariance(self._P, A, self._x, self._x_prior, self._Q_shape, self.dt, self._noise)
        self._x, self._x_prior = self._x_prior, self._x

    def _decide_speeds(self, z: FloatArray) -> bool:
        if self.speed_measurements != "auto":
            return self._speeds_used
        if not self._speeds_independent and self._previous_valid:
            difference = _wrap(z[:2] - self._previous_angles) / self.dt
            tolerance = SPEED_MATCH_ANGLE / self.dt + SPEED_MATCH_RELATIVE * np.abs(z[2:])
            # At rest both are zero and say nothing; one clear mismatch says the speeds are measured.
            self._speeds_independent = bool(np.any(np.abs(z[2:] - difference) > tolerance))
        self._speeds_used = self._speeds_independent
        return self._speeds_used

    def _correct(self, z: FloatArray, use_speeds: bool) -> None:
        _correct_in_place(self._x, self._P, z, self._R_diag, 4 if use_speeds else 2, self._gain)
        _wrap_state(self._x)


@numba.njit(cache=True, nogil=True)
def _propagate_covariance(
    P: FloatArray, A: FloatArray, x: FloatArray, x_next: FloatArray, shape: FloatArray, dt: float, noise: FloatArray
) -> None:
    """``P <- A P A^T + Q`` in place, ``Q`` per joint ``sigma_j^2 shape`` with ``sigma_j`` from the predicted acceleration.

    ``noise`` is ``[process_noise, model_error]``; ``shape`` the 2x2 white-noise block.
    """
    AP = A @ P
    P[:, :] = AP @ A.T
    for j in range(2):
        accel = (x_next[2 + j] - x[2 + j]) / dt
        var = noise[0] ** 2 + (noise[1] * accel) ** 2
        P[j, j] += var * shape[0, 0]
        P[j, j + 2] += var * shape[0, 1]
        P[j + 2, j] += var * shape[1, 0]
        P[j + 2, j + 2] += var * shape[1, 1]


@numba.njit(cache=True, nogil=True)
def _correct_in_place(x: FloatArray, P: FloatArray, z: FloatArray, r: FloatArray, m: int, K: FloatArray) -> None:
    """Kalman correction with the first ``m`` state components measured (noise variances ``r``), in place.

    Angle innovations are wrapped to ``[-pi, pi)``. The covariance uses the Joseph form,
    which stays symmetric positive semi-definite when the gain is close to the identity
    (measurements far more precise than the prediction, the exact-state configuration).
    ``K`` ``(4, 4)`` is scratch for the gain.
    """
    n = x.shape[0]
    # Cholesky factor L of S = P[:m, :m] + diag(r[:m]).
    L = np.zeros((m, m))
    for i in range(m):
        for j in range(i + 1):
            acc = P[i, j] + (r[i] if i == j else 0.0)
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = math.sqrt(acc) if i == j else acc / L[j, j]
    # K = P[:, :m] S^-1: solve S K^T = P[:m, :] by forward and back substitution, column by column.
    for c in range(n):
        col = np.empty(m)
        for i in range(m):
            acc = P[i, c]
            for k in range(i):
                acc -= L[i, k] * col[k]
            col[i] = acc / L[i, i]
        for i in range(m - 1, -1, -1):
            acc = col[i]
            for k in range(i + 1, m):
                acc -= L[k, i] * col[k]
            col[i] = acc / L[i, i]
        for i in range(m):
            K[c, i] = col[i]
    y = np.empty(m)
    for i in range(m):
        y[i] = z[i] - x[i]
        if i < 2:
            y[i] = (y[i] + math.pi) % (2.0 * math.pi) - math.pi
    for c in range(n):
        for i in range(m):
            x[c] += K[c, i] * y[i]
    # Joseph form: P <- (I - K H) P (I - K H)^T + K R K^T, H the first m rows of I.
    IKH = np.eye(n)
    for c in range(n):
        for i in range(m):
            IKH[c, i] -= K[c, i]
    new = IKH @ P @ IKH.T
    for a in range(n):
        for b in range(n):
            acc = 0.0
            for i in range(m):
                acc += K[a, i] * r[i] * K[b, i]
            new[a, b] += acc
    for a in range(n):
        for b in range(n):
            P[a, b] = 0.5 * (new[a, b] + new[b, a])


def exact_state_estimator(params: ArmParameters | None = None, dt: float = 0.01, **overrides: Any) -> StateEstimator:
    """A ``StateEstimator`` that returns its measurements (to ~1e-12): for sensors that give the exact state.

    ``angle_noise = speed_noise = EXACT`` and ``speed_measurements="use"``; the delay
    prediction still works (``delay_steps=`` among ``overrides``).
    """
    kwargs: dict[str, Any] = {"angle_noise": EXACT, "speed_noise": EXACT, "speed_measurements": "use"}
    kwargs.update(overrides)
    return StateEstimator(params, dt, **kwargs)


#: How ``SensorFrontEnd`` treats the measurements (see its docstring).
SENSOR_MODES = ("auto", "exact", "encoder")
#: Smallest count (rad) ``"auto"`` takes for an encoder's: 62 832 counts per turn. Finer steps mean exact angles.
MIN_QUANTUM = 1e-4
#: Steps with a moving angle before ``"auto"`` decides the angles are quantised.
MIN_MOVING_STEPS = 20
#: Angle change (rad) below which a reading counts as unchanged: a float32 cos/sin pair decodes to ~1e-7.
ANGLE_CHANGE = 1e-6
#: How far (in counts) an encoder's angle steps may lie from whole counts: float32 decoding errs by ~1e-4
#: count, and a step of many counts divided by a smallest step that errs too needs the margin.
COUNT_TOLERANCE = 0.02
#: How far (rad) a decoded angle may lie from a whole count and still read as one: the float32 decoding
#: bound. ``cos`` and ``sin`` each round by a relative ``2^-24`` at most, which moves ``atan2`` by
#: ``|cos sin| (|e_c| + |e_s|) <= 2^-24`` rad (measured worst: 0.70 of it): 4e-5 count at 4096 counts,
#: 6e-4 at 65 536.
GRID_TOLERANCE = 2.0**-24
#: Counts per turn that ``"auto"`` tests the first reading against: binary counts of 8 to 16 bits, and
#: quadrature (x4) counts of the usual decimal line counts, 100 to 5000 lines. All of the latter divide
#: 20 000, and all of the former 65 536, so the test is as selective as those two grids alone.
ENCODER_COUNTS = (
    *(2**bits for bits in range(8, 17)),
    *(4 * lines for lines in (100, 200, 250, 500, 1000, 1250, 2500, 5000)),
)
#: Denominators ``M`` of the designed angles, whole multiples of ``2 pi / M`` (0, pi / 2, pi / 3, pi / 4,
#: pi / 6, ...), that a test or a task sets by hand: on the grid of many counts, so no evidence of one.
DESIGNED_DENOMINATORS = tuple(range(1, 13))


def _on_grid(angles: FloatArray, counts: NDArray[np.int64]) -> NDArray[np.bool_]:
    """``(len(counts), len(angles))``: whether each angle lies within ``GRID_TOLERANCE`` of a multiple of ``2 pi / N``."""
    turns = angles[None, :] * counts[:, None] / _TWO_PI
    return np.abs(turns - np.round(turns)) * (_TWO_PI / counts[:, None]) <= GRID_TOLERANCE


def _fits(angles: FloatArray, counts: NDArray[np.int64]) -> NDArray[np.bool_]:
    """Per count ``N`` of ``counts``, whether every angle lies on its grid."""
    return np.all(_on_grid(angles, counts), axis=1)


def grid_counts(angles: ArrayLike, candidates: tuple[int, ...] = ENCODER_COUNTS) -> tuple[int, ...]:
    """The ``candidates`` (counts per turn) on whose grid both ``angles`` (rad) lie, ascending: an encoder's reading.

    Empty when both angles are designed ones (whole multiples of ``2 pi / M`` for ``M`` in
    ``DESIGNED_DENOMINATORS``: 0, pi / 2, pi / 6, ...), which lie on many grids without an
    encoder. An exact angle lands within ``GRID_TOLERANCE`` of a count of ``N`` with
    probability ``2 GRID_TOLERANCE N / (2 pi)``; for ``ENCODER_COUNTS`` that is 1.6e-3 per
    angle (the 65 536- and 20 000-count grids hold all the others), so 2.6e-6 for two
    exact angles, and 1.6e-3 when one of them is designed (``SensorFrontEnd`` undoes such a
    chance at the arm's first move).
    """
    theta = finite_array("angles", angles, shape=(2,))
    if np.all(np.any(_on_grid(theta, np.asarray(DESIGNED_DENOMINATORS, dtype=np.int64)), axis=0)):
        return ()
    counts = np.asarray(sorted(candidates), dtype=np.int64)
    if counts.size == 0:
        return ()
    return tuple(int(n) for n in counts[_fits(theta, counts)])


class SensorFrontEnd:
    """What a controller does with each measured state: take it as it is, or filter it, then predict through the delay.

    Modes:

    - ``"exact"``: the measured state is the state. With ``delay_steps = k`` it is rolled
      forward on the model through the ``k`` torques commanded but not yet acting.
    - ``"encoder"``: a ``StateEstimator`` filters the readings, with the angle noise of
      ``counts`` counts per turn (default 4096) and its ``"auto"`` speed test, and predicts
      through the delay. A reading is taken as the last count edge passed, as incremental
      encoders (and ``EncoderQuantization``) give it, so the filter reads it as the middle
      of its count.
    - ``"auto"`` (default): ``"exact"`` until the readings show an encoder, then
      ``"encoder"`` for the rest of the episode. The first reading, at rest, is evidence
      when both its angles lie on the grid of one count ``N`` (``grid_counts``): whole
      multiples of ``2 pi / N`` to within ``GRID_TOLERANCE``, the float32 decoding bound,
      for an ``N`` of ``ENCODER_COUNTS`` (``counts`` alone when given, up to 65 536), and
      not both designed angles such as 0 or pi / 2. Exact angles fit by chance with
      probability 2.6e-6 (measured: 1 of 10^6 seeded uniform random states, decoded from
      float32 observations as the env gives them; it fitted the 65 536-count grid), or
      1.6e-3 when one angle is a designed one; every later reading must fit one of the
      counts that fitted so far, and when none is left (the first reading in motion of
      such exact angles) the front end is ``"exact"`` again. Otherwise the evidence comes
      from motion: either speeds equal to the backward difference of the angles, or
      ``MIN_MOVING_STEPS`` steps in which every angle step is a whole number of one count
      of at least ``MIN_QUANTUM`` (within ``COUNT_TOLERANCE``): exact angles move by
      amounts that are no multiples of anything, an encoder's by whole counts. When
      ``counts`` is not given, the count in use is the coarsest of the candidates whose
      grid every reading so far lies on (the first reading fits half the count too when
      both its counts are even, which each reading in motion makes four times less likely),
      else the smallest step seen, rounded to a whole number per turn; the filter's angle
      noise follows it.

    ``resolution`` is the dead band a controller should respect: zero for exact state,
    the filter's ``resolution`` (at least one count) with an encoder.

    With ``identify_delay=True`` a ``DelayIdentifier`` (candidates 0 to
    ``max_delay_steps``, starting from ``delay_steps``) watches the exact readings and the
    commanded torques; when it moves its estimate, ``delay_steps`` follows and the torques
    in flight become the last ones commanded. With an encoder the delay stays where it is
    (the identifier needs exact readings). ``reset`` returns to the delay given.

    Per control step: ``state = front.observe(measured)`` gives the state at which the
    next torque will act, then ``front.commanded(torque)`` with the torque the plant will
    receive. ``observe(None)`` is a step whose reading was lost.
    """

    def __init__(
        self,
        params: ArmParameters | None = None,
        dt: float = 0.01,
        substeps: int = 4,
        *,
        mode: str = "auto",
        delay_steps: int = 0,
        counts: int | None = None,
        identify_delay: bool = False,
        max_delay_steps: int = DEFAULT_MAX_DELAY_STEPS,
        **estimator_options: Any,
    ) -> None:
        if params is not None and not isinstance(params, ArmParameters):
            raise ValueError(f"params must be an ArmParameters, got {type(params).__name__}")
        self.params = params or ArmParameters()
        self.dt, self.substeps = validate_integration(dt, substeps)
        self.mode = choice("sensors", mode, SENSOR_MODES)
        self.told_delay_steps = integer("delay_steps (control steps)", delay_steps, low=0, high=1000)
        self.delay_steps = self.told_delay_steps
        self.counts = None if counts is None else integer("encoder_counts", counts, low=4, high=10**9)
        if not isinstance(identify_delay, bool):
            raise ValueError(f"identify_delay must be True or False, got {identify_delay!r}")
        self.delay_identifier: DelayIdentifier | None = None
        if identify_delay:
            max_delay_steps = integer("max_delay_steps (control steps)", max_delay_steps, low=0, high=1000)
            if self.told_delay_steps > max_delay_steps:
                raise ValueError(
                    f"delay_steps must lie in [0, max_delay_steps = {max_delay_steps}] when the delay is identified,"
                    f" got {self.told_delay_steps}"
                )
            self.delay_identifier = DelayIdentifier(
                self.params,
                self.dt,
                self.substeps,
                max_delay_steps=max_delay_steps,
                initial_delay_steps=self.told_delay_steps,
            )
        unknown = set(estimator_options) - {"speed_noise", "process_noise", "model_error", "speed_measurements"}
        if unknown:
            raise ValueError(f"unknown estimator option(s) {sorted(unknown)}")
        self.estimator_options = dict(estimator_options)
        self._coefficients = self.params.coefficients()
        self.reset()

    def reset(self) -> None:
        """Forget the episode: the next ``observe`` is its first reading."""
        self.in_use = "encoder" if self.mode == "encoder" else "exact"
        self.estimator: StateEstimator | None = None
        self.delay_steps = self.told_delay_steps
        if self.delay_identifier is not None:
            self.delay_identifier.reset()
        self._pending: collections.deque[float] = collections.deque([0.0] * self.delay_steps)
        history = self.delay_identifier.max_delay_steps if self.delay_identifier is not None else 0
        self._history: collections.deque[float] = collections.deque([0.0] * history, maxlen=history)
        self._previous: FloatArray | None = None
        self._smallest_step = math.inf
        self._steps: collections.deque[float] = collections.deque(maxlen=4 * MIN_MOVING_STEPS)
        self._moving_steps = 0
        self._differenced_steps = 0
        # Cleared once the readings have shown both continuous angles and measured speeds: nothing left to test.
        self._looking = True
        self._grid_tested = False
        # The candidate counts on whose grid every reading of the episode has lain, once the first one did.
        self._grid: tuple[int, ...] = ()
        self._filter_quantum = math.nan  # the count the filter's readings are centred on

    @property
    def quantum(self) -> float:
        """The encoder count (rad) in use: from ``counts``, the readings' grid, the smallest step seen, or 4096 counts."""
        if self.counts is not None:
            return 2.0 * math.pi / self.counts
        if self._grid:
            return 2.0 * math.pi / self._grid[0]
        if math.isfinite(self._smallest_step) and self._smallest_step >= MIN_QUANTUM:
            # An encoder has a whole number of counts per turn: this removes the float32 decoding error.
            return 2.0 * math.pi / round(2.0 * math.pi / self._smallest_step)
        return 2.0 * math.pi / 4096

    @property
    def resolution(self) -> Resolution:
        if self.estimator is None:
            return Resolution(position=np.zeros(2), speed=np.zeros(2))
        return self.estimator.resolution

    def observe(self, measured_state: ArrayLike | None) -> FloatArray:
        """The state at which the next commanded torque will act, from this step's reading."""
        z = None if measured_state is None else finite_array("measured_state", measured_state, shape=(STATE_DIM,))
        if z is not None and self._grid:
            self._check_grid(z)
        if z is not None and self.mode == "auto" and self.in_use == "exact" and self._looking:
            if not self._grid_tested:
                self._grid_tested = True
                self._grid = grid_counts(z[:2], self._grid_candidates())
                if self._grid:
                    self.in_use = "encoder"
            if self.in_use == "exact":
                self._look_for_an_encoder(z)
        if self.in_use == "encoder":
            if z is not None and self.mode == "auto":
                self._follow_steps(z)
            if self.delay_identifier is not None:
                # A lost reading for the identifier: its readings stay in step with its torques, in case the
                # readings turn out exact after all (``_check_grid``).
                self.delay_identifier.observe(None)
            return self._filtered(z)
        if self.delay_identifier is not None:
            identified = self.delay_identifier.observe(z)
            if identified != self.delay_steps:
                self._use_delay(identified)
        if z is None:  # exact state with a lost reading: predict from the last one
            z = self._previous if self._previous is not None else np.zeros(STATE_DIM)
        self._previous = z.copy()
        return self._rolled(z)

    def commanded(self, torque: float) -> None:
        """The torque (N m) the plant will receive for this step, ``delay_steps`` steps from now."""
        torque = finite("torque (N m)", torque)
        if self.estimator is not None:
            self.estimator.commanded(torque)
        if self.delay_identifier is not None:
            self.delay_identifier.commanded(torque)
            self._history.append(torque)
        self._pending.append(torque)
        if len(self._pending) > self.delay_steps:
            self._pending.popleft()

    def _use_delay(self, delay_steps: int) -> None:
        # The torques in flight under the new delay are the last ``delay_steps`` commanded ones.
        self.delay_steps = delay_steps
        recent = list(self._history)[len(self._history) - delay_steps :] if delay_steps else []
        self._pending = collections.deque(recent)

    def _rolled(self, x: FloatArray) -> FloatArray:
        if not self.delay_steps:
            return x.copy()
        state, out = x.copy(), np.empty(STATE_DIM)
        for u in self._pending:
            step_into(self._coefficients, state, u, self.dt, self.substeps, out)
            state, out = out, state
        _wrap_state(state)
        return state

    def _filtered(self, z: FloatArray | None) -> FloatArray:
        if z is not None:
            # An incremental encoder reads the last count edge passed: the angle lies in [r, r + q), so the
            # reading's best estimate is the middle of its count, which makes its error zero-mean.
            z = z.copy()
            z[:2] = -_wrap(-(z[:2] + 0.5 * self.quantum))
        if self.estimator is None:
            self._filter_quantum = self.quantum
            options = {"angle_noise": self.quantum / math.sqrt(12.0), **self.estimator_options}
            self.estimator = StateEstimator(
                self.params, self.dt, self.substeps, delay_steps=self.delay_steps, **options
            )
            start = z if z is not None else (self._previous if self._previous is not None else np.zeros(STATE_DIM))
            self.estimator.reset(start, pending=np.array(self._pending, dtype=np.float64))
            return self.estimator.predicted_state()
        if self.quantum != self._filter_quantum:
            # A finer count found: the middle of a reading's count moves, and the filter with it.
            self.estimator.shift_angles(0.5 * (self.quantum - self._filter_quantum))
            self.estimator.set_angle_noise(self.quantum / math.sqrt(12.0))
            self._filter_quantum = self.quantum
        self.estimator.update(z)
        return self.estimator.predicted_state()

    def _grid_candidates(self) -> tuple[int, ...]:
        if self.counts is None:
            return ENCODER_COUNTS
        # A count finer than the finest candidate's takes in exact angles too often to be evidence at rest.
        return (self.counts,) if self.counts <= max(ENCODER_COUNTS) else ()

    def _check_grid(self, z: FloatArray) -> None:
        """Keep the candidate counts on whose grid this reading lies too; none left: the angles were exact."""
        # The first reading lies on the grid of half the count as well when both its counts are even (one
        # reading in four), and on a quarter's one time in sixteen: every new reading divides that by four.
        fits = _fits(z[:2], np.asarray(self._grid, dtype=np.int64))
        self._grid = tuple(n for n, ok in zip(self._grid, fits, strict=True) if ok)
        if not self._grid:
            # Exact angles that fitted a grid by chance at rest, whose first reading in motion fits none.
            self.in_use, self.estimator = "exact", None

    def _follow_steps(self, z: FloatArray) -> None:
        """Track the smallest angle step of an encoder in use, so that its count can follow it."""
        if self._previous is not None and self.counts is None:
            step = np.abs(_wrap(z[:2] - self._previous[:2]))
            moving = step[step > ANGLE_CHANGE]
            # A step below MIN_QUANTUM is no count of an encoder: it would make the count meaningless.
            if moving.size and float(np.min(moving)) >= MIN_QUANTUM:
                self._smallest_step = min(self._smallest_step, float(np.min(moving)))
        self._previous = z.copy()

    def _look_for_an_encoder(self, z: FloatArray) -> None:
        previous, self._previous = self._previous, z.copy()
        if previous is None:
            return
        step = np.abs(_wrap(z[:2] - previous[:2]))
        moving = step > ANGLE_CHANGE
        if not np.any(moving):
            return
        self._moving_steps += 1
        self._steps.extend(float(x) for x in step[moving])
        self._smallest_step = min(self._smallest_step, float(np.min(step[moving])))
        difference = _wrap(z[:2] - previous[:2]) / self.dt
        tolerance = SPEED_MATCH_ANGLE / self.dt + SPEED_MATCH_RELATIVE * np.abs(z[2:])
        speeds_measured = not np.all(np.abs(z[2:] - difference) <= tolerance)
        if not speeds_measured:
            self._differenced_steps += 1
        if self._differenced_steps >= 3 or self._quantised():
            self.in_use = "encoder"
        elif speeds_measured and self._smallest_step < MIN_QUANTUM:
            self._looking = False

    def _quantised(self) -> bool:
        """Whether every angle step so far is a whole number of one count of at least ``MIN_QUANTUM``."""
        if self._moving_steps < MIN_MOVING_STEPS or self._smallest_step < MIN_QUANTUM:
            return False
        counts = np.asarray(self._steps) / self._smallest_step
        if np.max(np.abs(counts - np.round(counts))) > COUNT_TOLERANCE:
            self._smallest_step = 0.0  # continuous steps: exact angles, and the test is over for the episode
            return False
        return True
