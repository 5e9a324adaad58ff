"""Online identification of ``H``, the only plant constant the passive joint sees.

The passive row of Eq. (1) divided by ``m22`` (Eq. 2b, frictionless) gives, with the
passive link's absolute angle ``phi = theta1 + theta2``,
``ddphi = -H (cos(theta2) ddtheta1 + sin(theta2) dtheta1^2)``. Since
``d/dt [cos(theta2) dtheta1] = cos(theta2) ddtheta1 - sin(theta2) dtheta1 dtheta2``, the
first term is a total derivative plus ``sin(theta2) dtheta1 dtheta2``, and integrating
from 0 to t leaves::

    dphi(t) - dphi(0) = -H ( [cos(theta2) dtheta1]_0^t + int_0^t sin(theta2) dtheta1 (dtheta1 + dtheta2) dt )

It needs no accelerations, so measured positions and speeds suffice. ``H`` is the least
squares slope over all samples of a cycle, accumulated over cycles.

Bearing friction on the passive joint, ``f2 = b2 dtheta2 + coulomb2 tanh(dtheta2 / v_c)``,
adds ``-f2 / d`` to ``ddphi`` (``d = I2 + m2 lc2^2``), and integrates to two more regressors:
``beta (theta2(t) - theta2(0))``, exact, and ``gamma int_0^t tanh(dtheta2 / v_c) dt``, with
``beta = b2 / d`` and ``gamma = coulomb2 / d``. ``HEstimator(friction=True)`` fits
``(H, beta, gamma)`` together in the same least squares, so friction never biases ``H``.
A cycle's friction fit counts only where the cycle shows friction beyond the plan model's:
the residual of the fit of ``H`` alone (the model's friction taken out) must be
``friction_significance`` times that of the same fit on the plan's own trajectory, which
is quadrature error only. A mass mismatch does not enter the passive joint's equation and
leaves the two alike; fitted anyway, the friction columns absorb the difference of the two
quadrature errors, about 1e-3 rad/s^2 of ``gamma`` under a ±10 % mismatch, which is none
of the plant's and would be carried by every later plan.
The base's angular momentum balance of ``InertiaEstimator`` is untouched by the passive
joint's friction: it is internal to the arm.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import cumulative_simpson

from underactuated2r._validate import finite, nonnegative, positive

__all__ = [
    "HEstimator",
    "InertiaEstimator",
    "friction_regressors",
    "integral_regressors",
    "momentum_regressors",
]

FloatArray = NDArray[np.float64]


def integral_regressors(states: ArrayLike, dt: float) -> tuple[FloatArray, FloatArray]:
    """``(y, g)`` with ``y_k = dphi_k - dphi_0`` and ``g_k`` the bracket above, so that ``y = -H g``.

    The integral is a cumulative Simpson rule, whose error at 100 Hz is far below the 1 %
    the identification needs.
    """
    x = np.asarray(states, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 4 or x.shape[0] < 3:
        raise ValueError(f"states must have shape (n >= 3, 4), got {x.shape}")
    dphi = x[:, 2] + x[:, 3]
    boundary = np.cos(x[:, 1]) * x[:, 2]
    f = np.sin(x[:, 1]) * x[:, 2] * (x[:, 2] + x[:, 3])
    integral = cumulative_simpson(f, dx=dt, initial=0.0)
    return dphi - dphi[0], (boundary - boundary[0]) + integral


def friction_regressors(states: ArrayLike, dt: float, coulomb_velocity: float) -> FloatArray:
    """``(n, 2)`` columns ``theta2 - theta2(0)`` (unwrapped) and ``int_0^t tanh(dtheta2 / v_c) dt``.

    With them ``y = -H g - beta col0 - gamma col1`` (see the module docstring).
    """
    x = np.asarray(states, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 4 or x.shape[0] < 3:
        raise ValueError(f"states must have shape (n >= 3, 4), got {x.shape}")
    theta2 = np.unwrap(x[:, 1])
    coulomb = cumulative_simpson(np.tanh(x[:, 3] / coulomb_velocity), dx=dt, initial=0.0)
    return np.stack([theta2 - theta2[0], coulomb], axis=1)


class HEstimator:
    """Accumulating least-squares estimate of ``H`` (and of the passive joint's friction) with plausibility checks.

    Args:
        nominal: the model's ``H``; the estimate starts there and falls back to it.
        bounds: (low, high) factors of ``nominal`` outside which a fit is rejected.
        min_excitation: smallest ``sum g^2`` (rad^2/s^2) a cycle must bring to count.
        friction: also fit ``beta = b2 / d`` and ``gamma = coulomb2 / d`` (see the module).
        nominal_friction: ``(beta, gamma)`` of the model, where the fit starts and falls back to.
        coulomb_velocity: the model's ``v_c`` (rad/s) of the Coulomb term's smoothing.
        max_friction: a cycle whose ``beta`` (1/s) or ``gamma`` (rad/s^2) fit exceeds this,
            or falls below ``-max_friction / 10``, is rejected.
        friction_prior: ridge weight (in units of ``sum g^2``) pulling the friction towards
            ``nominal_friction`` where a cycle does not tell viscous from Coulomb friction.
        friction_significance: a cycle's friction fit is used only when the residual of its
            fit of ``H`` alone is at least this many times that on the plan's trajectory
            (> 1; see the module docstring); otherwise the cycle informs ``H`` only. Cycles
            without a plan to compare with always fit the friction.
    """

    def __init__(
        self,
        nominal: float,
        bounds: tuple[float, float] = (0.5, 2.0),
        min_excitation: float = 1e-2,
        *,
        friction: bool = False,
        nominal_friction: tuple[float, float] = (0.0, 0.0),
        coulomb_velocity: float = 0.01,
        max_friction: float = 2.0,
        friction_prior: float = 1e-3,
        friction_significance: float = 3.0,
    ) -> None:
        positive("nominal H", nominal)
        if not 0 < bounds[0] < 1 < bounds[1]:
            raise ValueError(f"bounds must satisfy 0 < low < 1 < high, got {bounds!r}")
        self.nominal, self.bounds, self.min_excitation = float(nominal), bounds, float(min_excitation)
        self.friction = bool(friction)
        self.nominal_friction = (
            nonnegative("nominal_friction beta", nominal_friction[0]),
            nonnegative("nominal_friction gamma", nominal_friction[1]),
        )
        self.coulomb_velocity = positive("coulomb_velocity", coulomb_velocity)
        self.max_friction = positive("max_friction", max_friction)
        self.friction_prior = nonnegative("friction_prior", friction_prior)
        self.friction_significance = finite(
            "friction_significance", friction_significance, low=1.0, high=1e6, low_open=True
        )
        self.fell_back = False
        #: Whether the last cycle's friction fit counted (plausible and significant; see ``friction_significance``).
        self.friction_counted = False
        self.reset()

    def reset(self) -> None:
        self._gg = 0.0
        self._gy = 0.0
        self._gram = np.zeros((3, 3))
        self._rhs = np.zeros(3)
        self.estimate = self.nominal
        self.friction_estimate = self.nominal_friction
        self.cycles = 0
        self.last_fault = ""

    def update(
        self,
        states: ArrayLike,
        dt: float,
        reference_states: ArrayLike | None = None,
        reference_H: float | None = None,
        reference_friction: tuple[float, float] | None = None,
    ) -> float:
        """Add one cycle's measured states (n, 4) sampled every ``dt``; returns the current estimate of ``H``.

        With ``reference_states``, the planned trajectory of the same cycle on a model whose
        ``H`` is ``reference_H``, the quadrature bias of the fit is measured on the plan and
        removed: at 100 Hz the integrand is sharp enough that Simpson's rule alone leaves a
        bias of a few 1e-4, which is the whole error budget when the model is right.

        ``fell_back`` tells whether this update rejected the cycle and returned to nominal.
        With ``friction``, ``reference_friction`` is the plan model's ``(beta, gamma)``
        (default ``nominal_friction``), ``friction_estimate`` is updated too and
        ``friction_counted`` tells whether this cycle's friction fit counted.
        """
        self.fell_back = False
        if self.friction:
            return self._update_with_friction(states, dt, reference_states, reference_H, reference_friction)
        try:
            y, g = integral_regressors(states, dt)
            bias = 0.0
            if reference_states is not None and reference_H is not None:
                yr, gr = integral_regressors(reference_states, dt)
                bias = -float(gr @ yr) / float(gr @ gr) - reference_H
        except (ValueError, ZeroDivisionError) as exc:
            self.last_fault = f"H identification skipped: {exc}"
            return self.estimate
        gg, gy = float(g @ g), float(g @ y)
        if not (math.isfinite(gg) and math.isfinite(gy) and math.isfinite(bias)) or gg < self.min_excitation:
            self.last_fault = "cycle not exciting enough to identify H"
            return self.estimate
        cycle_fit = -gy / gg - bias
        low, high = self.bounds[0] * self.nominal, self.bounds[1] * self.nominal
        if not low <= cycle_fit <= high:
            # A fit this far off means the data are not what the model assumes: distrust it all.
            self.reset()
            self.fell_back = True
            self.last_fault = f"H fit {cycle_fit:.4g} outside [{low:.4g}, {high:.4g}]: back to nominal"
            return self.estimate
        # Cycles are weighted by their excitation, as in one least-squares fit over all of them.
        self._gg += gg
        self._gy += gg * cycle_fit
        self.cycles += 1
        self.estimate = self._gy / self._gg
        return self.estimate

    def _update_with_friction(
        self,
        states: ArrayLike,
        dt: float,
        reference_states: ArrayLike | None,
        reference_H: float | None,
        reference_friction: tuple[float, float] | None,
    ) -> float:
        self.friction_counted = False

        def regression(x: ArrayLike) -> tuple[FloatArray, FloatArray]:
            y, g = integral_regressors(x, dt)
            columns = np.column_stack([g, friction_regressors(x, dt, self.coulomb_velocity)])
            return -columns, y

        significant = True
        try:
            G, y = regression(states)
            bias = np.zeros(3)
            if reference_states is not None and reference_H is not None:
                used = np.array([reference_H, *(reference_friction or self.nominal_friction)])
                Gr, yr = regression(reference_states)
                bias = self._solve(Gr.T @ Gr, Gr.T @ yr) - used
                significant = self._friction_significant(G, y, Gr, yr, used[1:])
        except (ValueError, np.linalg.LinAlgError) as exc:
            self.last_fault = f"H identification skipped: {exc}"
            return self.estimate
        gram, rhs = G.T @ G, G.T @ y
        if not (np.all(np.isfinite(gram)) and np.all(np.isfinite(rhs)) and np.all(np.isfinite(bias))):
            self.last_fault = "cycle not exciting enough to identify H"
            return self.estimate
        if gram[0, 0] < self.min_excitation:
            self.last_fault = "cycle not exciting enough to identify H"
            return self.estimate
        cycle_fit = self._solve(gram, rhs) - bias
        low, high = self.bounds[0] * self.nominal, self.bounds[1] * self.nominal
        if not low <= cycle_fit[0] <= high:
            self.reset()
            self.fell_back = True
            self.last_fault = f"H fit {cycle_fit[0]:.4g} outside [{low:.4g}, {high:.4g}]: back to nominal"
            return self.estimate
        implausible = np.any(cycle_fit[1:] > self.max_friction) or np.any(cycle_fit[1:] < -0.1 * self.max_friction)
        self.friction_counted = not implausible and significant
        if not self.friction_counted:
            # The cycle still informs H, through a fit without friction. A friction the cycle does not
            # show is the normal case of a frictionless plant, not a fault.
            if implausible:
                self.last_fault = f"friction fit {cycle_fit[1:]} implausible: cycle used for H only"
            gram = gram.copy()
            gram[1:, :] = gram[:, 1:] = 0.0
            cycle_fit = np.array([cycle_fit[0], *self.friction_estimate])
        self._gram += gram
        self._rhs += gram @ cycle_fit
        self.cycles += 1
        fit = self._solve(self._gram, self._rhs)
        self.estimate = float(fit[0])
        self.friction_estimate = (max(float(fit[1]), 0.0), max(float(fit[2]), 0.0))
        return self.estimate

    def _friction_significant(
        self, G: FloatArray, y: FloatArray, Gr: FloatArray, yr: FloatArray, used: FloatArray
    ) -> bool:
        """Whether the measured cycle departs from the plan model's friction more than quadrature error explains.

        The fit of ``H`` alone, with the model's friction taken out, leaves on the plan's own
        trajectory only the quadrature error of the integral form; on the measured one, that
        error again plus any friction the model lacks. A mass mismatch does not enter the
        passive joint's equation, so it leaves the two residuals alike.
        """

        def residual(Gx: FloatArray, yx: FloatArray) -> float:
            rest = yx - Gx[:, 1:] @ used
            h = Gx[:, 0]
            return float(np.linalg.norm(rest - h * (float(h @ rest) / float(h @ h))))

        try:
            measured, planned = residual(G, y), residual(Gr, yr)
        except ZeroDivisionError:
            return False
        return measured >= self.friction_significance * planned  # False for NaN

    def _solve(self, gram: FloatArray, rhs: FloatArray) -> FloatArray:
        """Least squares with a ridge on the friction pulling it to ``nominal_friction``."""
        ridge = self.friction_prior * max(gram[0, 0], self.min_excitation)
        prior = np.array([0.0, *self.nominal_friction])
        A = gram + np.diag([0.0, ridge, ridge])
        return np.linalg.solve(A, rhs + np.diag([0.0, ridge, ridge]) @ prior)

    def in_bounds(self, H: float) -> bool:
        """Whether ``H`` is finite and inside ``bounds`` times the nominal value."""
        return math.isfinite(H) and self.bounds[0] * self.nominal <= H <= self.bounds[1] * self.nominal


def momentum_regressors(states: ArrayLike, torques: ArrayLike, dt: float, H: float) -> tuple[FloatArray, FloatArray]:
    """Rows of the base angular-momentum balance ``L(t) - L(0) = int_0^t tau dt`` in the unknowns ``(a, d)``.

    With no gravity and no friction ``dL/dt = tau`` exactly, where
    ``L = m11 dtheta1 + m12 dtheta2 = a dtheta1 + d dtheta2 + b cos(theta2) (2 dtheta1 + dtheta2)``
    and ``b = H d``. The torque is held over each step, so the right side is an exact sum:
    no quadrature error at all. Returns ``Phi`` (n, 2) and ``y`` (n,).
    """
    x = np.asarray(states, dtype=np.float64)
    tau = np.asarray(torques, dtype=np.float64).reshape(-1)
    if x.ndim != 2 or x.shape[1] != 4 or tau.shape[0] != x.shape[0] - 1:
        raise ValueError(f"states (n + 1, 4) and torques (n,) must match, got {x.shape} and {tau.shape}")
    coupling = np.cos(x[:, 1]) * (2.0 * x[:, 2] + x[:, 3])
    phi = np.stack([x[:, 2] - x[0, 2], (x[:, 3] - x[0, 3]) + H * (coupling - coupling[0])], axis=1)
    y = np.concatenate([[0.0], np.cumsum(tau) * dt])
    return phi, y


class InertiaEstimator:
    """Accumulating least squares for the torque-side constants ``a`` and ``d`` of the model (``b = H d``).

    The planned motion needs only ``H``, but the computed-torque feedforward needs the
    inertias too; with them wrong, TVLQR has to absorb a torque error of a few percent on
    every maneuver, which leaves a residual of a few 1e-4 rad per cycle.
    """

    def __init__(self, nominal_a: float, nominal_d: float, bounds: tuple[float, float] = (0.5, 2.0)) -> None:
        self.nominal = np.array([nominal_a, nominal_d], dtype=np.float64)
        self.bounds = bounds
        self.reset()

    def reset(self) -> None:
        self._gram = np.zeros((2, 2))
        self._rhs = np.zeros(2)
        self.estimate: FloatArray | None = None
        self.last_fault = ""

    def update(self, states: ArrayLike, torques: ArrayLike, dt: float, H: float) -> FloatArray | None:
        try:
            phi, y = momentum_regressors(states, torques, dt, H)
        except ValueError as exc:
            self.last_fault = f"inertia identification skipped: {exc}"
            return self.estimate
        gram, rhs = self._gram + phi.T @ phi, self._rhs + phi.T @ y
        if not (np.all(np.isfinite(gram)) and np.all(np.isfinite(rhs))) or np.linalg.eigvalsh(gram)[0] < 1e-3:
            self.last_fault = "cycle not exciting enough to identify the inertias"
            return self.estimate
        fit = np.linalg.solve(gram, rhs)
        ratio = fit / self.nominal
        if np.any(ratio < self.bounds[0]) or np.any(ratio > self.bounds[1]):
            self.reset()
            self.last_fault = f"inertia fit {fit} implausible: back to nominal"
            return None
        self._gram, self._rhs, self.estimate = gram, rhs, fit
        return fit
