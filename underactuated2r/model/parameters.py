"""The arm's physical parameters and the packed coefficient vector the compiled kernels read."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from underactuated2r.model._kernels import _A, _B, _B1, _B2, _C2, _D, _INV_D, _INV_VC, _VC, COEFFICIENT_COUNT

__all__ = ["STATE_DIM", "ArmParameters", "FloatArray"]

FloatArray = NDArray[np.float64]

# The state is [theta1, theta2, dtheta1, dtheta2] (rad, rad/s).
STATE_DIM = 4


@dataclass(frozen=True)
class ArmParameters:
    """Physical parameters of the arm, in SI units.

    The defaults are a lab-scale arm of two uniform aluminium-like rods, 0.3 m long and
    0.5 kg each, giving ``H = 1.5`` (the value used in the paper review's checks).

    Attributes:
        m1, m2: link masses (kg), > 0.
        l1, l2: link lengths (m), > 0.
        lc1, lc2: distance from each link's proximal joint to its centre of mass (m),
            ``0 <= lc <= l``.
        I1, I2: link inertias about their centres of mass (kg m^2). They must be > 0 and
            at most ``m * max(lc, l - lc)^2``, the largest inertia a link whose mass lies
            between its joints can have.
        b1, b2: viscous joint damping (N m s/rad), >= 0.
        coulomb2: Coulomb friction torque of the passive joint (N m), >= 0.
        coulomb_velocity: speed (rad/s) over which the Coulomb term is smoothed by
            ``tanh(dq2 / coulomb_velocity)``, > 0. The smoothing keeps the ODE Lipschitz,
            so RK4 stays accurate.
    """

    m1: float = 0.5
    m2: float = 0.5
    l1: float = 0.3
    l2: float = 0.3
    lc1: float = 0.15
    lc2: float = 0.15
    I1: float = 0.5 * 0.3**2 / 12.0
    I2: float = 0.5 * 0.3**2 / 12.0
    b1: float = 0.0
    b2: float = 0.0
    coulomb2: float = 0.0
    coulomb_velocity: float = 0.01

    def __post_init__(self) -> None:
        # The bounds couple fields (lc <= l, I <= m max(lc, l - lc)^2), so the messages name
        # the coupled fields too; every message starts with "ArmParameters.<field> must".
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise ValueError(f"ArmParameters.{field.name} must be a real number, got {value!r}")
            if not math.isfinite(float(value)):
                raise ValueError(f"ArmParameters.{field.name} must be finite, got {value!r}")
            object.__setattr__(self, field.name, float(value))
        for name in ("m1", "m2", "l1", "l2", "coulomb_velocity"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"ArmParameters.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("b1", "b2", "coulomb2"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"ArmParameters.{name} must be >= 0, got {getattr(self, name)!r}")
        for i in (1, 2):
            lc, length = getattr(self, f"lc{i}"), getattr(self, f"l{i}")
            if not 0.0 <= lc <= length:
                raise ValueError(f"ArmParameters.lc{i} must lie in [0, l{i}] = [0, {length}], got {lc}")
        if self.lc2 == 0.0:
            raise ValueError("ArmParameters.lc2 must be > 0: with lc2 = 0 the passive link is decoupled (H = 0)")
        for i in (1, 2):
            inertia, mass = getattr(self, f"I{i}"), getattr(self, f"m{i}")
            lc, length = getattr(self, f"lc{i}"), getattr(self, f"l{i}")
            upper = mass * max(lc, length - lc) ** 2
            if not 0.0 < inertia <= upper:
                raise ValueError(
                    f"ArmParameters.I{i} must lie in (0, m{i} * max(lc{i}, l{i} - lc{i})^2] = (0, {upper:.6g}], "
                    f"got {inertia}"
                )

    @classmethod
    def uniform_rods(
        cls, m1: float = 0.5, m2: float = 0.5, l1: float = 0.3, l2: float = 0.3, **extra: float
    ) -> ArmParameters:
        """Two uniform rods: ``lc = l / 2`` and ``I = m l^2 / 12``."""
        return cls(m1=m1, m2=m2, l1=l1, l2=l2, lc1=l1 / 2, lc2=l2 / 2, I1=m1 * l1**2 / 12, I2=m2 * l2**2 / 12, **extra)

    @property
    def H(self) -> float:
        """``m2 l1 lc2 / (I2 + m2 lc2^2)``: the only parameter the passive joint sees."""
        return self.m2 * self.l1 * self.lc2 / (self.I2 + self.m2 * self.lc2**2)

    def replace(self, **changes: float) -> ArmParameters:
        """A validated copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    def scaled(self, **factors: float) -> ArmParameters:
        """A copy with fields multiplied by factors, e.g. ``scaled(m2=1.1, l1=0.95)``."""
        unknown = set(factors) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ValueError(f"ArmParameters.scaled: unknown field(s) {sorted(unknown)}")
        return self.replace(**{name: getattr(self, name) * float(k) for name, k in factors.items()})

    def as_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)

    def coefficients(self) -> FloatArray:
        """The packed vector ``(9,)`` the compiled kernels read, laid out as ``_kernels`` indexes it.

        ``a = I1 + I2 + m1 lc1^2 + m2 (l1^2 + lc2^2)``, ``b = m2 l1 lc2`` and ``d = I2 + m2 lc2^2``
        give the mass matrix ``[[a + 2 b cos q2, d + b cos q2], [d + b cos q2, d]]``.
        """
        packed = np.empty(COEFFICIENT_COUNT, dtype=np.float64)
        packed[_A] = self.I1 + self.I2 + self.m1 * self.lc1**2 + self.m2 * (self.l1**2 + self.lc2**2)
        packed[_B] = self.m2 * self.l1 * self.lc2
        packed[_D] = self.I2 + self.m2 * self.lc2**2
        packed[_B1], packed[_B2], packed[_C2], packed[_VC] = self.b1, self.b2, self.coulomb2, self.coulomb_velocity
        # The reciprocals turn the kernels' divisions into multiplications: a division costs
        # several multiplications, and each right-hand side would otherwise need four.
        packed[_INV_D] = 1.0 / packed[_D]
        packed[_INV_VC] = 1.0 / self.coulomb_velocity
        return packed
