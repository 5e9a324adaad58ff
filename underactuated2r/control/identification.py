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
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import cumulative_simpson

from underactuated2r._validate import positive

__all__ = [
    "HEstimator",
    "InertiaEstimator",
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


class HEstimator:
    """Accumulating least-squares estimate of ``H`` with a plausibility clamp.

    Args:
        nominal: the model's ``H``; the estimate starts there and falls back to it.
        bounds: (low, high) factors of ``nominal`` outside which a fit is rejected.
        min_excitation: smallest ``sum g^2`` (rad^2/s^2) a cycle must bring to count.
    """

    def __init__(self, nominal: float, bounds: tuple[float, float] = (0.5, 2.0), min_excitation: float = 1e-2) -> None:
        positive("nominal H", nominal)
        if not 0 < bounds[0] < 1 < bounds[1]:
            raise ValueError(f"bounds must satisfy 0 < low < 1 < high, got {bounds!r}")
        self.nominal, self.bounds, self.min_excitation = float(nominal), bounds, float(min_excitation)
        self.fell_back = False
        self.reset()

    def reset(self) -> None:
        self._gg = 0.0
        self._gy = 0.0
        self.estimate = self.nominal
        self.cycles = 0
        self.last_fault = ""

    def update(
        self,
        states: ArrayLike,
        dt: float,
        reference_states: ArrayLike | None = None,
        reference_H: float | None = None,
    ) -> float:
        """Add one cycle's measured states (n, 4) sampled every ``dt``; returns the current estimate.

        With ``reference_states``, the planned trajectory of the same cycle on a model whose
        ``H`` is ``reference_H``, the quadrature bias of the fit is measured on the plan and
        removed: at 100 Hz the integrand is sharp enough that Simpson's rule alone leaves a
        bias of a few 1e-4, which is the whole error budget when the model is right.

        ``fell_back`` tells whether this update rejected the cycle and returned to nominal.
        """
        self.fell_back = False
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
