"""Online identification of ``H``, the only plant constant the passive joint sees.

From the passive row of Eq. (1), with ``phi = theta1 + theta2`` (notes §4)::

    dphi(t) - dphi(0) = -H ( [cos(theta2) dtheta1]_0^t + int_0^t sin(theta2) dtheta1 (dtheta1 + dtheta2) dt )

It needs no accelerations, so measured positions and speeds suffice. ``H`` is the least
squares slope over all samples of a cycle, accumulated over cycles.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import cumulative_simpson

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
        if not (math.isfinite(nominal) and nominal > 0):
            raise ValueError(f"nominal H must be finite and > 0, got {nominal!r}")
        if not 0 < bounds[0] < 1 < bounds[1]:
            raise ValueError(f"bounds must satisfy 0 < low < 1 < high, got {bounds!r}")
        self.nominal, self.bounds, self.min_excitation = float(nominal), bounds, float(min_excitation)
        self.reset()

    def reset(self) -> None:
        self._gg = 0.0
        self._gy = 0.0
        self.estimate = self.nominal
        self.cycles = 0
        self.last_fault = ""

    def update(self, states: ArrayLike, dt: float) -> float:
        """Add one cycle's measured states (n, 4) sampled every ``dt``; returns the current estimate."""
        try:
            y, g = integral_regressors(states, dt)
        except ValueError as exc:
            self.last_fault = str(exc)
            return self.estimate
        gg, gy = float(g @ g), float(g @ y)
        if not (math.isfinite(gg) and math.isfinite(gy)) or gg < self.min_excitation:
            self.last_fault = "cycle not exciting enough to identify H"
            return self.estimate
        cycle_fit = -gy / gg
        low, high = self.bounds[0] * self.nominal, self.bounds[1] * self.nominal
        if not low <= cycle_fit <= high:
            # A fit this far off means the data are not what the model assumes: distrust it all.
            self.last_fault = f"H fit {cycle_fit:.4g} outside [{low:.4g}, {high:.4g}]: back to nominal"
            self.reset()
            return self.estimate
        self._gg += gg
        self._gy += gy
        self.cycles += 1
        self.estimate = -self._gy / self._gg
        return self.estimate
