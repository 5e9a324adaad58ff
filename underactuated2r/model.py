"""The horizontal planar 2R arm with an actuated first joint and a passive second joint.

This module is the single home of the physics. The Gymnasium env, the vector env, the
expert's planner and the analysis tools all call it. Notation follows the seed paper:
the state is ``x = [theta1, theta2, dtheta1, dtheta2]`` (rad, rad/s), joint 1 is driven by
the torque ``tau`` (N m), joint 2 swings freely, and there is no gravity.

Equations of motion (paper Eq. 1)::

    m11 ddq1 + m12 ddq2 + h1 + f1 = tau
    m21 ddq1 + m22 ddq2 + h2 + f2 = 0

with ``m11 = I1 + I2 + m1 lc1^2 + m2 (l1^2 + lc2^2) + 2 m2 l1 lc2 cos q2``,
``m12 = m21 = I2 + m2 lc2^2 + m2 l1 lc2 cos q2``, ``m22 = I2 + m2 lc2^2``,
``h1 = -m2 l1 lc2 sin q2 (2 dq1 dq2 + dq2^2)``, ``h2 = m2 l1 lc2 sin q2 dq1^2`` and the
joint friction ``f1 = b1 dq1``, ``f2 = b2 dq2 + c2 tanh(dq2 / v_c)`` (zero by default, as
in the paper). ``I1`` and ``I2`` are the links' inertias about their own centres of mass.

Dividing the passive row by ``m22`` gives the partial-feedback-linearised form
(paper Eq. 2) that depends on the arm only through ``H = m2 l1 lc2 / (I2 + m2 lc2^2)``::

    ddq2 = -(1 + H cos q2) ddq1 - H sin q2 dq1^2 - f2 / m22

Every public function accepts one state of shape ``(4,)`` or a batch ``(N, 4)``; the
batched kernels are compiled with numba, and single states run through the same kernels
as a batch of one.
"""

from __future__ import annotations

import dataclasses
import math
import os
import queue
import threading
from collections.abc import Callable
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

STATE_DIM = 4
STATE_NAMES = ("theta1", "theta2", "dtheta1", "dtheta2")

# Index map of the packed coefficient vector handed to the compiled kernels.
_A, _B, _D, _B1, _B2, _C2, _VC, _INV_D, _INV_VC = range(9)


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
        """The packed vector the compiled kernels read."""
        a = self.I1 + self.I2 + self.m1 * self.lc1**2 + self.m2 * (self.l1**2 + self.lc2**2)
        b = self.m2 * self.l1 * self.lc2
        d = self.I2 + self.m2 * self.lc2**2
        # The reciprocals turn the kernels' divisions into multiplications: a division costs
        # several multiplications and the RK4 kernel did four per right-hand side.
        return np.array(
            [a, b, d, self.b1, self.b2, self.coulomb2, self.coulomb_velocity, 1.0 / d, 1.0 / self.coulomb_velocity],
            dtype=np.float64,
        )


# --------------------------------------------------------------------------------------
# Compiled scalar kernels. Everything else in this module is a thin batched wrapper.
# --------------------------------------------------------------------------------------


@numba.njit(cache=True, inline="always")
def _passive_friction(p: FloatArray, dq2: float) -> float:
    """``f2 = b2 dq2 + c2 tanh(dq2 / v_c)``, the passive joint's friction torque."""
    friction2 = p[_B2] * dq2
    if p[_C2] != 0.0:  # tanh is the costliest operation of a step; skip it for the frictionless default
        friction2 += p[_C2] * math.tanh(dq2 * p[_INV_VC])
    return friction2


@numba.njit(cache=True, inline="always")
def _passive_acceleration_given_friction(
    p: FloatArray, s2: float, c2: float, dq1: float, ddq1: float, friction2: float
) -> float:
    """Eq. (2b) with passive-joint friction ``friction2``: the only law the passive joint obeys."""
    return -((p[_D] + p[_B] * c2) * ddq1 + p[_B] * s2 * dq1 * dq1 + friction2) * p[_INV_D]


@numba.njit(cache=True, inline="always")
def _active_acceleration_given_friction(
    p: FloatArray, s2: float, c2: float, dq1: float, dq2: float, tau: float, friction2: float
) -> float:
    """Row 1 of Eq. (1) with ddq2 eliminated through the passive law."""
    m11 = p[_A] + 2.0 * p[_B] * c2
    m12 = p[_D] + p[_B] * c2
    h1 = -p[_B] * s2 * (2.0 * dq1 * dq2 + dq2 * dq2)
    # ddq2 = -(m12/m22) ddq1 + rest, with rest the part of the passive law free of ddq1.
    rest = _passive_acceleration_given_friction(p, s2, c2, dq1, 0.0, friction2)
    return (tau - h1 - p[_B1] * dq1 - m12 * rest) / (m11 - m12 * m12 * p[_INV_D])


@numba.njit(cache=True, inline="always")
def _passive_acceleration(p: FloatArray, s2: float, c2: float, dq1: float, dq2: float, ddq1: float) -> float:
    return _passive_acceleration_given_friction(p, s2, c2, dq1, ddq1, _passive_friction(p, dq2))


@numba.njit(cache=True, inline="always")
def _active_acceleration(p: FloatArray, s2: float, c2: float, dq1: float, dq2: float, tau: float) -> float:
    return _active_acceleration_given_friction(p, s2, c2, dq1, dq2, tau, _passive_friction(p, dq2))


@numba.njit(cache=True, inline="always")
def _torque_for_acceleration(p: FloatArray, s2: float, c2: float, dq1: float, dq2: float, ddq1: float) -> float:
    m11 = p[_A] + 2.0 * p[_B] * c2
    m12 = p[_D] + p[_B] * c2
    h1 = -p[_B] * s2 * (2.0 * dq1 * dq2 + dq2 * dq2)
    ddq2 = _passive_acceleration(p, s2, c2, dq1, dq2, ddq1)
    return m11 * ddq1 + m12 * ddq2 + h1 + p[_B1] * dq1


@numba.njit(cache=True)
def _accelerations_batch(p: FloatArray, x: FloatArray, tau: FloatArray, out: FloatArray) -> None:
    for i in range(x.shape[0]):
        s2, c2 = math.sin(x[i, 1]), math.cos(x[i, 1])
        ddq1 = _active_acceleration(p, s2, c2, x[i, 2], x[i, 3], tau[i])
        out[i, 0] = ddq1
        out[i, 1] = _passive_acceleration(p, s2, c2, x[i, 2], x[i, 3], ddq1)


@numba.njit(cache=True)
def _torque_batch(p: FloatArray, x: FloatArray, ddq1: FloatArray, out: FloatArray) -> None:
    for i in range(x.shape[0]):
        s2, c2 = math.sin(x[i, 1]), math.cos(x[i, 1])
        out[i] = _torque_for_acceleration(p, s2, c2, x[i, 2], x[i, 3], ddq1[i])


@numba.njit(cache=True)
def _passive_batch(p: FloatArray, x: FloatArray, ddq1: FloatArray, out: FloatArray) -> None:
    for i in range(x.shape[0]):
        out[i] = _passive_acceleration(p, math.sin(x[i, 1]), math.cos(x[i, 1]), x[i, 2], x[i, 3], ddq1[i])


# --------------------------------------------------------------------------------------
# The integrator: classical RK4 with ``substeps`` per control step, torque held. It is the
# only integrator of the torque-driven model; every stepping path (single env, vector env,
# planner rollouts, Jacobians) runs it on a block of arms laid out one quantity per row.
#
# Three things make it fast (710 -> 126 ns per arm-step) without changing the method:
# - Stage-major order (one stage for all arms of a block, then the next) gives the CPU
#   independent work, where one arm alone is a chain of dependent divisions.
# - The stage angles are close to the substep's start angle (|offset| = |h dq2| is a few
#   milliradians), so their sine and cosine come from the angle-addition formula with
#   Taylor series for the offset instead of libm calls, which were 70 % of the old kernel.
#   The series are exact to < 3e-20 for |offset| <= TRIG_SHIFT_LIMIT; larger offsets fall
#   back to libm, and libm re-anchors the carried values every TRIG_ANCHOR_SUBSTEPS.
# - The compiler vectorises each stage across arms. That needs a loop free of calls and
#   branches: hence numpy's error model (Python's puts a zero-division branch on every
#   division), the Coulomb tanh in a loop of its own, the libm fallback counted in the
#   loop and run after it, and the coefficients held in a tuple (see _rk4_block).
# --------------------------------------------------------------------------------------

TRIG_SHIFT_LIMIT = 0.5
TRIG_ANCHOR_SUBSTEPS = 8

# Scratch rows of the block integrator: inputs and outputs first, then working rows.
_W_Q1, _W_Q2, _W_DQ1, _W_DQ2, _W_TAU, _W_TAU2, _W_SIN, _W_COS, _W_SHIFT = range(9)
_W_V1, _W_V2, _W_FRICTION, _W_KA, _W_KP, _W_SUM_Q1, _W_SUM_Q2, _W_SUM_DQ1, _W_SUM_DQ2 = range(9, 18)
_SCRATCH_ROWS = 18
# Arms per block: enough independent work to hide latency, small enough for the L1 cache.
_BLOCK = 64
# Taylor coefficients of sin d / d and cos d in powers of d^2, highest first (Horner's rule):
# (-1)^k / (2k + 1)! to d^14 and (-1)^k / (2k)! to d^16. The first term left out is below
# 3e-20 at |d| = TRIG_SHIFT_LIMIT, far under one rounding error.
_SIN_SERIES = (
    -1.0 / 1307674368000.0, 1.0 / 6227020800.0, -1.0 / 39916800.0, 1.0 / 362880.0,
    -1.0 / 5040.0, 1.0 / 120.0, -1.0 / 6.0, 1.0,
)  # fmt: skip
_COS_SERIES = (
    1.0 / 20922789888000.0, -1.0 / 87178291200.0, 1.0 / 479001600.0, -1.0 / 3628800.0,
    1.0 / 40320.0, -1.0 / 720.0, 1.0 / 24.0, -0.5, 1.0,
)  # fmt: skip


@numba.njit(cache=True, inline="always")
def _shifted_by_series(s: float, c: float, d: float) -> tuple[float, float]:
    """``sin(q + d), cos(q + d)`` from ``s = sin q`` and ``c = cos q``, for ``|d| <= TRIG_SHIFT_LIMIT``."""
    d2 = d * d
    sd = _SIN_SERIES[0]
    for coefficient in _SIN_SERIES[1:]:
        sd = sd * d2 + coefficient
    sd *= d
    cd = _COS_SERIES[0]
    for coefficient in _COS_SERIES[1:]:
        cd = cd * d2 + coefficient
    return s * cd + c * sd, c * cd - s * sd


@numba.njit(cache=True, inline="always", error_model="numpy")
def _stage_accelerations(p: tuple[float, ...], w: FloatArray, n: int, v1: FloatArray, v2: FloatArray) -> None:
    """Rows ``_W_KA, _W_KP``: joint accelerations at angle ``q2 + shift``, speeds ``v1, v2``, torques ``tau, tau2``."""
    q2, s0, c0, d, tau, tau2 = w[_W_Q2], w[_W_SIN], w[_W_COS], w[_W_SHIFT], w[_W_TAU], w[_W_TAU2]
    friction, ka, kp = w[_W_FRICTION], w[_W_KA], w[_W_KP]
    # A torque on the passive joint enters its law exactly as friction of the opposite sign.
    if p[_C2] != 0.0:  # tanh (Coulomb friction) is a call, so it gets a loop of its own
        for i in range(n):
            friction[i] = _passive_friction(p, v2[i]) - tau2[i]
    else:
        for i in range(n):
            friction[i] = p[_B2] * v2[i] - tau2[i]
    beyond = 0
    for i in range(n):  # branch- and call-free, so the compiler vectorises it across arms
        s, c = _shifted_by_series(s0[i], c0[i], d[i])
        a = _active_acceleration_given_friction(p, s, c, v1[i], v2[i], tau[i], friction[i])
        ka[i] = a
        kp[i] = _passive_acceleration_given_friction(p, s, c, v1[i], a, friction[i])
        beyond += abs(d[i]) > TRIG_SHIFT_LIMIT
    for i in range(n if beyond else 0):  # the rare arm whose shift is beyond the series' range: libm
        if abs(d[i]) > TRIG_SHIFT_LIMIT:
            s, c = math.sin(q2[i] + d[i]), math.cos(q2[i] + d[i])
            a = _active_acceleration_given_friction(p, s, c, v1[i], v2[i], tau[i], friction[i])
            ka[i] = a
            kp[i] = _passive_acceleration_given_friction(p, s, c, v1[i], a, friction[i])


@numba.njit(cache=True, inline="always", error_model="numpy")
def _accumulate_and_advance(w: FloatArray, n: int, step: float) -> None:
    """Add a middle stage (weight 2) to the RK4 sums and set the next stage's point ``step`` along its slope."""
    dq1, dq2, d, v1, v2, ka, kp = w[_W_DQ1], w[_W_DQ2], w[_W_SHIFT], w[_W_V1], w[_W_V2], w[_W_KA], w[_W_KP]
    sum_q1, sum_q2, sum_dq1, sum_dq2 = w[_W_SUM_Q1], w[_W_SUM_Q2], w[_W_SUM_DQ1], w[_W_SUM_DQ2]
    for i in range(n):
        sum_q1[i] += 2.0 * v1[i]
        sum_q2[i] += 2.0 * v2[i]
        sum_dq1[i] += 2.0 * ka[i]
        sum_dq2[i] += 2.0 * kp[i]
        d[i], v1[i], v2[i] = step * v2[i], dq1[i] + step * ka[i], dq2[i] + step * kp[i]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _rk4_block(p: FloatArray, w: FloatArray, n: int, h: float, substeps: int) -> None:
    """``substeps`` RK4 steps of length ``h`` for the ``n`` arms in scratch ``w`` (rows ``_W_Q1 .. _W_TAU2``), in place."""
    # A tuple is held in registers: read from the array inside the loops, the coefficients
    # could alias the scratch rows as far as the compiler knows, which blocks vectorising.
    pc = (p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8])
    q1, q2, dq1, dq2 = w[_W_Q1], w[_W_Q2], w[_W_DQ1], w[_W_DQ2]
    s0, c0, d, v1, v2, ka, kp = w[_W_SIN], w[_W_COS], w[_W_SHIFT], w[_W_V1], w[_W_V2], w[_W_KA], w[_W_KP]
    sum_q1, sum_q2, sum_dq1, sum_dq2 = w[_W_SUM_Q1], w[_W_SUM_Q2], w[_W_SUM_DQ1], w[_W_SUM_DQ2]
    half = 0.5 * h
    for substep in range(substeps):
        if substep % TRIG_ANCHOR_SUBSTEPS == 0:
            for i in range(n):
                s0[i], c0[i] = math.sin(q2[i]), math.cos(q2[i])
        for i in range(n):
            d[i] = 0.0
        _stage_accelerations(pc, w, n, dq1, dq2)  # stage 1, at the substep's start
        for i in range(n):
            sum_q1[i], sum_q2[i], sum_dq1[i], sum_dq2[i] = dq1[i], dq2[i], ka[i], kp[i]
            d[i], v1[i], v2[i] = half * dq2[i], dq1[i] + half * ka[i], dq2[i] + half * kp[i]
        _stage_accelerations(pc, w, n, v1, v2)  # stage 2, at the midpoint along stage 1's slope
        _accumulate_and_advance(w, n, half)
        _stage_accelerations(pc, w, n, v1, v2)  # stage 3, at the midpoint along stage 2's slope
        _accumulate_and_advance(w, n, h)
        _stage_accelerations(pc, w, n, v1, v2)  # stage 4, at the end along stage 3's slope
        for i in range(n):
            q1[i] += h / 6.0 * (sum_q1[i] + v1[i])
            d[i] = h / 6.0 * (sum_q2[i] + v2[i])
            dq1[i] += h / 6.0 * (sum_dq1[i] + ka[i])
            dq2[i] += h / 6.0 * (sum_dq2[i] + kp[i])
        beyond = 0
        for i in range(n):  # carry sin and cos of q2 to the next substep
            s0[i], c0[i] = _shifted_by_series(s0[i], c0[i], d[i])
            beyond += abs(d[i]) > TRIG_SHIFT_LIMIT
        for i in range(n if beyond else 0):
            if abs(d[i]) > TRIG_SHIFT_LIMIT:
                s0[i], c0[i] = math.sin(q2[i] + d[i]), math.cos(q2[i] + d[i])
        for i in range(n):
            q2[i] += d[i]


@numba.njit(cache=True, inline="always")
def _load_block(w: FloatArray, x: FloatArray, start: int, n: int) -> None:
    """States ``x[start : start + n]`` into the block, both torques zero (callers set them)."""
    for i in range(n):
        w[_W_Q1, i], w[_W_Q2, i] = x[start + i, 0], x[start + i, 1]
        w[_W_DQ1, i], w[_W_DQ2, i] = x[start + i, 2], x[start + i, 3]
        w[_W_TAU, i], w[_W_TAU2, i] = 0.0, 0.0


@numba.njit(cache=True, inline="always")
def _store_block(w: FloatArray, out: FloatArray, start: int, n: int) -> None:
    for i in range(n):
        out[start + i, 0], out[start + i, 1] = w[_W_Q1, i], w[_W_Q2, i]
        out[start + i, 2], out[start + i, 3] = w[_W_DQ1, i], w[_W_DQ2, i]


@numba.njit(cache=True, nogil=True)
def _rk4_torque_batch(
    p: FloatArray, x: FloatArray, tau: FloatArray, dt: float, substeps: int, out: FloatArray, start: int, stop: int
) -> None:
    w = np.empty((_SCRATCH_ROWS, max(1, min(_BLOCK, stop - start))))
    for first in range(start, stop, _BLOCK):
        n = min(_BLOCK, stop - first)
        _load_block(w, x, first, n)
        w[_W_TAU, :n] = tau[first : first + n]
        _rk4_block(p, w, n, dt / substeps, substeps)
        _store_block(w, out, first, n)


@numba.njit(cache=True)
def _rk4_torque_single(
    p: FloatArray, x: FloatArray, tau: float, tau2: float, dt: float, substeps: int, out: FloatArray
) -> None:
    w = np.empty((_SCRATCH_ROWS, 1))
    w[_W_Q1, 0], w[_W_Q2, 0], w[_W_DQ1, 0], w[_W_DQ2, 0] = x[0], x[1], x[2], x[3]
    w[_W_TAU, 0], w[_W_TAU2, 0] = tau, tau2
    # Not the literal 1: numba would compile a separate, 2.7x slower specialisation for it.
    _rk4_block(p, w, w.shape[1], dt / substeps, substeps)
    out[0], out[1], out[2], out[3] = w[_W_Q1, 0], w[_W_Q2, 0], w[_W_DQ1, 0], w[_W_DQ2, 0]


@numba.njit(cache=True, inline="always")
def _polyval(coeffs: FloatArray, row: int, tau: float) -> float:
    acc = 0.0
    for j in range(coeffs.shape[1] - 1, -1, -1):
        acc = acc * tau + coeffs[row, j]
    return acc


@numba.njit(cache=True, nogil=True)
def _rk4_acceleration_batch(
    p: FloatArray,
    x: FloatArray,
    coeffs: FloatArray,
    period: float,
    n_steps: int,
    record_every: int,
    out: FloatArray,
    start: int,
    stop: int,
) -> None:
    """Integrate the PFL model under ``ddq1 = sum_j coeffs[i, j] (t / period)^j``.

    ``out`` has shape ``(N, n_steps // record_every + 1, 4)``; sample ``k`` is the state
    at ``t = k * record_every * period / n_steps``.
    """
    h = period / n_steps
    for i in range(start, stop):
        q1, q2, dq1, dq2 = x[i, 0], x[i, 1], x[i, 2], x[i, 3]
        out[i, 0, 0], out[i, 0, 1], out[i, 0, 2], out[i, 0, 3] = q1, q2, dq1, dq2
        for k in range(n_steps):
            t0 = k / n_steps
            ua = _polyval(coeffs, i, t0)
            ub = _polyval(coeffs, i, t0 + 0.5 / n_steps)
            uc = _polyval(coeffs, i, t0 + 1.0 / n_steps)
            s, c = math.sin(q2), math.cos(q2)
            k1p = _passive_acceleration(p, s, c, dq1, dq2, ua)
            q2b, dq1b, dq2b = q2 + 0.5 * h * dq2, dq1 + 0.5 * h * ua, dq2 + 0.5 * h * k1p
            s, c = math.sin(q2b), math.cos(q2b)
            k2p = _passive_acceleration(p, s, c, dq1b, dq2b, ub)
            q2c, dq1c, dq2c = q2 + 0.5 * h * dq2b, dq1 + 0.5 * h * ub, dq2 + 0.5 * h * k2p
            s, c = math.sin(q2c), math.cos(q2c)
            k3p = _passive_acceleration(p, s, c, dq1c, dq2c, ub)
            q2d, dq1d, dq2d = q2 + h * dq2c, dq1 + h * ub, dq2 + h * k3p
            s, c = math.sin(q2d), math.cos(q2d)
            k4p = _passive_acceleration(p, s, c, dq1d, dq2d, uc)
            q1 += h / 6.0 * (dq1 + 2.0 * dq1b + 2.0 * dq1c + dq1d)
            q2 += h / 6.0 * (dq2 + 2.0 * dq2b + 2.0 * dq2c + dq2d)
            dq1 += h / 6.0 * (ua + 4.0 * ub + uc)
            dq2 += h / 6.0 * (k1p + 2.0 * k2p + 2.0 * k3p + k4p)
            if (k + 1) % record_every == 0:
                r = (k + 1) // record_every
                out[i, r, 0], out[i, r, 1], out[i, r, 2], out[i, r, 3] = q1, q2, dq1, dq2


# --------------------------------------------------------------------------------------
# Batch dispatch. The kernels release the GIL and take a row range, so a large batch is
# split between the calling thread and a small pool of worker threads: results are
# bit-identical for any split (rows are independent). Plain Python threads rather than
# numba's parallel=True, because numba's OpenMP layer kills a forked child that launches a
# parallel region (multiprocessing's default on Linux) and its workqueue layer aborts on
# concurrent calls from threads; this pool is safe under both.
# --------------------------------------------------------------------------------------

# A split costs 10-30 us of thread hand-off (more when the worker has gone to sleep between
# env steps), so it pays only for a batch with more work than PARALLEL_MIN_NS. The work is
# estimated from the right-hand-side evaluations and their measured cost: about 4 ns in the
# block integrator's vectorised stages, about 20 ns in a scalar RK4 stage with libm sin and
# cos. On the vector env this puts 256 arms (33 us) on one thread and 1024 arms on two,
# which is what measurement says is faster.
BLOCK_EVALUATION_NS = 4
SCALAR_EVALUATION_NS = 20
PARALLEL_MIN_NS = 40_000


class _Worker:
    """One daemon thread running ``kernel(*args)`` jobs; a C ``SimpleQueue`` each way keeps the hand-off near 10 us."""

    def __init__(self) -> None:
        self.jobs: queue.SimpleQueue[tuple[Callable[..., None], tuple[object, ...]]] = queue.SimpleQueue()
        self.done: queue.SimpleQueue[BaseException | None] = queue.SimpleQueue()
        threading.Thread(target=self._run, name="underactuated2r-batch", daemon=True).start()

    def _run(self) -> None:
        while True:
            kernel, args = self.jobs.get()
            try:
                kernel(*args)
            except BaseException as exc:  # handed back to the caller, which re-raises it
                self.done.put(exc)
            else:
                self.done.put(None)


_WORKERS: list[_Worker] = []
_WORKERS_PID = 0
_WORKERS_LOCK = threading.Lock()


THREADS_VARIABLE = "UNDERACTUATED2R_NUM_THREADS"


def worker_threads() -> int:
    """Threads a large batch is split over: ``UNDERACTUATED2R_NUM_THREADS``, else the usable cores."""
    raw = os.environ.get(THREADS_VARIABLE)
    if raw is not None:
        try:
            value = int(raw)
        except ValueError:
            value = 0
        if value < 1:
            raise ValueError(f"{THREADS_VARIABLE} must be an integer >= 1, got {raw!r}")
        return value
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def _over_rows(kernel: Callable[..., None], n: int, ns_per_row: int, *args: object) -> None:
    """Run ``kernel(*args, start, stop)`` over rows ``0 .. n``, split across threads when it pays.

    ``ns_per_row`` is the estimated work of one row, in ns (see ``PARALLEL_MIN_NS``).
    """
    global _WORKERS_PID
    worth = n * ns_per_row // PARALLEL_MIN_NS
    threads = min(worker_threads(), n, worth) if worth > 1 else 1  # small batches skip the look-up
    if threads <= 1 or not _WORKERS_LOCK.acquire(blocking=False):
        # One batch at a time uses the workers; a concurrent caller runs on its own thread.
        kernel(*args, 0, n)
        return
    try:
        if _WORKERS_PID != os.getpid():  # a forked child has the list but not the threads
            _WORKERS.clear()
            _WORKERS_PID = os.getpid()
        while len(_WORKERS) < threads - 1:
            _WORKERS.append(_Worker())
        bounds = [n * j // threads for j in range(threads + 1)]
        for j in range(1, threads):
            _WORKERS[j - 1].jobs.put((kernel, (*args, bounds[j], bounds[j + 1])))
        errors: list[BaseException | None] = [None]
        try:
            kernel(*args, bounds[0], bounds[1])
        except BaseException as exc:  # still collect the workers, so no stale result is left queued
            errors[0] = exc
        errors += [_WORKERS[j - 1].done.get() for j in range(1, threads)]
    finally:
        _WORKERS_LOCK.release()
    for error in errors:
        if error is not None:
            raise error


# --------------------------------------------------------------------------------------
# Public batched API
# --------------------------------------------------------------------------------------


def _as_states(x: ArrayLike, name: str = "state") -> tuple[FloatArray, bool]:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] != STATE_DIM or arr.ndim > 2:
        raise ValueError(f"{name} must have shape (4,) or (N, 4), got {arr.shape}")
    single = arr.ndim == 1
    return np.ascontiguousarray(arr.reshape(-1, STATE_DIM)), single


def _as_inputs(u: ArrayLike, n: int, name: str) -> FloatArray:
    arr = np.asarray(u, dtype=np.float64)
    if arr.ndim > 1 or (arr.ndim == 1 and arr.shape[0] not in (1, n)):
        raise ValueError(f"{name} must be a scalar or have shape ({n},), got {arr.shape}")
    return np.ascontiguousarray(np.broadcast_to(arr.reshape(-1), (n,)))


def _states_and_coefficients(state: ArrayLike, coefficients: ArrayLike) -> tuple[FloatArray, FloatArray, bool]:
    """Broadcast states ``(N, 4)`` against polynomial coefficient sets ``(N, K)``; ``single`` if both were 1-D."""
    x, single_state = _as_states(state)
    coeffs = np.asarray(coefficients, dtype=np.float64)
    single = single_state and coeffs.ndim == 1
    coeffs = np.ascontiguousarray(np.atleast_2d(coeffs))
    n = max(x.shape[0], coeffs.shape[0])
    x = np.ascontiguousarray(np.broadcast_to(x, (n, STATE_DIM)))
    coeffs = np.ascontiguousarray(np.broadcast_to(coeffs, (n, coeffs.shape[1])))
    return x, coeffs, single


def mass_matrix(params: ArmParameters, theta2: ArrayLike) -> FloatArray:
    """M(theta2) of Eq. (1), shape ``(..., 2, 2)``."""
    c2 = np.cos(np.asarray(theta2, dtype=np.float64))
    a, b, d = params.coefficients()[[_A, _B, _D]]
    m11 = a + 2.0 * b * c2
    m12 = d + b * c2
    return np.stack([np.stack([m11, m12], -1), np.stack([m12, np.full_like(c2, d)], -1)], -2)


def bias_forces(params: ArmParameters, state: ArrayLike) -> FloatArray:
    """Coriolis/centrifugal vector h of Eq. (1) plus joint friction, shape ``(..., 2)``."""
    x = np.asarray(state, dtype=np.float64)
    p = params.coefficients()
    s2, dq1, dq2 = np.sin(x[..., 1]), x[..., 2], x[..., 3]
    h1 = -p[_B] * s2 * (2.0 * dq1 * dq2 + dq2**2) + p[_B1] * dq1
    h2 = p[_B] * s2 * dq1**2 + p[_B2] * dq2 + p[_C2] * np.tanh(dq2 / p[_VC])
    return np.stack([h1, h2], -1)


def accelerations(params: ArmParameters, state: ArrayLike, torque: ArrayLike) -> FloatArray:
    """Forward dynamics: joint accelerations ``[ddq1, ddq2]`` under torque ``tau`` on joint 1."""
    x, single = _as_states(state)
    tau = _as_inputs(torque, x.shape[0], "torque")
    out = np.empty((x.shape[0], 2))
    _accelerations_batch(params.coefficients(), x, tau, out)
    return out[0] if single else out


def torque_for_acceleration(params: ArmParameters, state: ArrayLike, ddq1: ArrayLike) -> FloatArray | float:
    """Inverse of the PFL (Eq. 2): the torque that gives joint 1 the acceleration ``ddq1``."""
    x, single = _as_states(state)
    u = _as_inputs(ddq1, x.shape[0], "ddq1")
    out = np.empty(x.shape[0])
    _torque_batch(params.coefficients(), x, u, out)
    return float(out[0]) if single else out


def passive_acceleration(params: ArmParameters, state: ArrayLike, ddq1: ArrayLike) -> FloatArray | float:
    """Eq. (2b): the passive joint's acceleration when joint 1 accelerates at ``ddq1``."""
    x, single = _as_states(state)
    u = _as_inputs(ddq1, x.shape[0], "ddq1")
    out = np.empty(x.shape[0])
    _passive_batch(params.coefficients(), x, u, out)
    return float(out[0]) if single else out


def state_derivative(params: ArmParameters, state: ArrayLike, torque: ArrayLike) -> FloatArray:
    """``dx/dt`` under torque, shape like ``state``; the right-hand side for any ODE solver."""
    x, single = _as_states(state)
    acc = accelerations(params, x, torque)
    out = np.concatenate([x[:, 2:], acc.reshape(-1, 2)], axis=1)
    return out[0] if single else out


def affine_fields(params: ArmParameters, state: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """The drift ``f`` and input field ``g`` of Eq. (3): ``dx/dt = f(x) + g(x) u`` with ``u = ddq1``."""
    x, single = _as_states(state)
    drift = np.concatenate([x[:, 2:], np.zeros((x.shape[0], 2))], axis=1)
    drift[:, 3] = np.asarray(passive_acceleration(params, x, np.zeros(x.shape[0])))
    H = params.H
    gfield = np.zeros_like(x)
    gfield[:, 2] = 1.0
    gfield[:, 3] = -(1.0 + H * np.cos(x[:, 1]))
    return (drift[0], gfield[0]) if single else (drift, gfield)


def step(params: ArmParameters, state: ArrayLike, torque: ArrayLike, dt: float, substeps: int = 8) -> FloatArray:
    """Advance by one control step ``dt`` with the torque held (zero-order hold), RK4 with ``substeps``."""
    validate_integration(dt, substeps)
    x, single = _as_states(state)
    tau = _as_inputs(torque, x.shape[0], "torque")
    out = np.empty_like(x)
    step_batch_into(params.coefficients(), x, tau, float(dt), int(substeps), out)
    return out[0] if single else out


def step_into(
    coefficients: FloatArray, state: FloatArray, torque: float, dt: float, substeps: int, out: FloatArray
) -> None:
    """Unchecked hot path of :func:`step` for one state: writes the next state into ``out``.

    ``coefficients`` is ``ArmParameters.coefficients()``; ``state`` and ``out`` are
    contiguous float64 arrays of shape (4,). The env calls this after validating once.
    """
    _rk4_torque_single(coefficients, state, torque, 0.0, dt, substeps, out)


def step_batch_into(
    coefficients: FloatArray, states: FloatArray, torques: FloatArray, dt: float, substeps: int, out: FloatArray
) -> None:
    """Unchecked hot path of :func:`step` for a contiguous batch ``(N, 4)``; the vector env calls it."""
    work = 4 * substeps * BLOCK_EVALUATION_NS
    _over_rows(_rk4_torque_batch, states.shape[0], work, coefficients, states, torques, dt, substeps, out)


def simulate(params: ArmParameters, state: ArrayLike, torques: ArrayLike, dt: float, substeps: int = 8) -> FloatArray:
    """Roll out a torque sequence of shape ``(T,)`` or ``(T, N)``; returns states ``(T + 1, [N,] 4)``."""
    validate_integration(dt, substeps)
    x, single = _as_states(state)
    taus = np.asarray(torques, dtype=np.float64).reshape(len(torques), -1)
    traj = np.empty((taus.shape[0] + 1, x.shape[0], STATE_DIM))
    traj[0] = x
    p = params.coefficients()
    for k in range(taus.shape[0]):
        tau = np.ascontiguousarray(np.broadcast_to(taus[k], (x.shape[0],)))
        step_batch_into(p, traj[k], tau, float(dt), int(substeps), traj[k + 1])
    return traj[:, 0] if single else traj


def integrate_acceleration_polynomial(
    params: ArmParameters,
    state: ArrayLike,
    coefficients: ArrayLike,
    period: float,
    n_steps: int,
    record_every: int | None = None,
) -> FloatArray:
    """Integrate the PFL model (Eq. 2) under the joint-1 acceleration ``u(s) = sum_j c_j s^j``, ``s = t / period``.

    ``coefficients`` has shape ``(K,)`` or ``(N, K)`` (ascending powers). Returns the
    final state ``(…, 4)`` or, with ``record_every``, the samples ``(…, n_steps // record_every + 1, 4)``.
    The planner of the reference expert uses this with batched coefficient sets.
    """
    if not (math.isfinite(period) and period > 0):
        raise ValueError(f"period must be finite and > 0, got {period}")
    if n_steps < 1:
        raise ValueError(f"n_steps must be >= 1, got {n_steps}")
    every = n_steps if record_every is None else int(record_every)
    if every < 1 or n_steps % every:
        raise ValueError(f"record_every must divide n_steps={n_steps}, got {record_every}")
    x, coeffs, single = _states_and_coefficients(state, coefficients)
    n = x.shape[0]
    out = np.empty((n, n_steps // every + 1, STATE_DIM))
    _over_rows(
        _rk4_acceleration_batch,
        n,
        4 * int(n_steps) * SCALAR_EVALUATION_NS,
        params.coefficients(),
        x,
        coeffs,
        float(period),
        int(n_steps),
        every,
        out,
    )
    result = out[:, -1] if record_every is None else out
    return result[0] if single else result


def kinetic_energy(params: ArmParameters, state: ArrayLike) -> FloatArray:
    """``0.5 dq^T M(q2) dq`` (J)."""
    x = np.asarray(state, dtype=np.float64)
    dq = x[..., 2:]
    m = mass_matrix(params, x[..., 1])
    return 0.5 * np.einsum("...i,...ij,...j->...", dq, m, dq)


def angular_momentum(params: ArmParameters, state: ArrayLike) -> FloatArray:
    """Total angular momentum about the base joint (kg m^2/s): ``m11 dq1 + m12 dq2``."""
    x = np.asarray(state, dtype=np.float64)
    m = mass_matrix(params, x[..., 1])
    return m[..., 0, 0] * x[..., 2] + m[..., 0, 1] * x[..., 3]


def passive_momentum(params: ArmParameters, state: ArrayLike) -> FloatArray:
    """``p = dphi + H cos(q2) dq1`` with ``phi = q1 + q2`` (notes §4): the passive link's normalised momentum."""
    x = np.asarray(state, dtype=np.float64)
    return x[..., 2] + x[..., 3] + params.H * np.cos(x[..., 1]) * x[..., 2]


def validate_integration(dt: float, substeps: int) -> None:
    if not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt) and 0 < dt <= 1.0):
        raise ValueError(f"dt must be a finite number in (0, 1] s, got {dt!r}")
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or not 1 <= substeps <= 1000:
        raise ValueError(f"substeps must be an integer in [1, 1000], got {substeps!r}")


DEFAULT_PARAMETERS = ArmParameters()


# --------------------------------------------------------------------------------------
# Appended for the reference expert's planner (issue 3): shooting through the env's own
# discrete flow (zero-order-hold torque, RK4 substeps), so a plan is exactly executable.
# --------------------------------------------------------------------------------------


@numba.njit(cache=True, nogil=True)
def _zoh_polynomial_batch(
    p: FloatArray,
    x: FloatArray,
    coeffs: FloatArray,
    period: float,
    dt: float,
    n_control: int,
    substeps: int,
    states: FloatArray,
    torques: FloatArray,
    start: int,
    stop: int,
) -> None:
    """Computed-torque ZOH rollout: step ``k`` holds ``tau_k = torque_for_acceleration(x_k, u((k + 1/2) dt / period))``.

    ``states`` has shape ``(N, n_control + 1, 4)`` and ``torques`` ``(N, n_control)``.
    """
    w = np.empty((_SCRATCH_ROWS, max(1, min(_BLOCK, stop - start))))
    for first in range(start, stop, _BLOCK):
        n = min(_BLOCK, stop - first)
        _load_block(w, x, first, n)
        _store_block(w, states[:, 0], first, n)
        for k in range(n_control):
            for j in range(n):
                i = first + j
                u = _polyval(coeffs, i, (k + 0.5) * dt / period)
                q2 = w[_W_Q2, j]
                tau = _torque_for_acceleration(p, math.sin(q2), math.cos(q2), w[_W_DQ1, j], w[_W_DQ2, j], u)
                w[_W_TAU, j] = tau
                torques[i, k] = tau
            _rk4_block(p, w, n, dt / substeps, substeps)
            _store_block(w, states[:, k + 1], first, n)


def rollout_acceleration_polynomial_zoh(
    params: ArmParameters,
    state: ArrayLike,
    coefficients: ArrayLike,
    period: float,
    dt: float,
    substeps: int = 4,
) -> tuple[FloatArray, FloatArray]:
    """Execute the joint-1 acceleration plan ``u(s) = sum_j c_j s^j``, ``s = t / period``, as the env would.

    At each control step ``k`` (``n = round(period / dt)`` of them) the computed torque
    ``torque_for_acceleration(x_k, u((k + 1/2) / n))`` is held for ``dt`` and the full
    model is integrated by RK4 with ``substeps``, exactly like :func:`step`. Batched over
    states ``(N, 4)`` and/or coefficient sets ``(N, K)`` (ascending powers); returns the
    states ``(..., n + 1, 4)`` and torques ``(..., n)``. The period must be a whole number
    of control steps.
    """
    validate_integration(dt, substeps)
    if not (math.isfinite(period) and period > 0):
        raise ValueError(f"period must be finite and > 0, got {period}")
    n_control = round(period / dt)
    if n_control < 1 or abs(n_control * dt - period) > 1e-9 * max(1.0, period):
        raise ValueError(f"period must be a positive whole number of control steps dt={dt}, got {period}")
    x, coeffs, single = _states_and_coefficients(state, coefficients)
    n = x.shape[0]
    states = np.empty((n, n_control + 1, STATE_DIM))
    torques = np.empty((n, n_control))
    _over_rows(
        _zoh_polynomial_batch, n, n_control * (4 * int(substeps) * BLOCK_EVALUATION_NS + SCALAR_EVALUATION_NS),
        params.coefficients(), x, coeffs, float(period), float(dt), n_control, int(substeps), states, torques,
    )  # fmt: skip
    return (states[0], torques[0]) if single else (states, torques)


@numba.njit(cache=True, nogil=True)
def _step_jacobian_batch(
    p: FloatArray,
    x: FloatArray,
    tau: FloatArray,
    dt: float,
    substeps: int,
    eps: float,
    A: FloatArray,
    B: FloatArray,
    start: int,
    stop: int,
) -> None:
    w = np.empty((_SCRATCH_ROWS, 10))
    for i in range(start, stop):
        # Lanes 2j and 2j + 1 perturb input j (the four states, then the torque) by +eps and -eps.
        for lane in range(10):
            w[_W_Q1, lane], w[_W_Q2, lane], w[_W_DQ1, lane], w[_W_DQ2, lane] = x[i, 0], x[i, 1], x[i, 2], x[i, 3]
            w[_W_TAU, lane], w[_W_TAU2, lane] = tau[i], 0.0
            w[_W_Q1 + lane // 2, lane] += eps if lane % 2 == 0 else -eps
        _rk4_block(p, w, w.shape[1], dt / substeps, substeps)  # not a literal, as above
        for j in range(5):
            for r in range(4):
                value = (w[_W_Q1 + r, 2 * j] - w[_W_Q1 + r, 2 * j + 1]) / (2.0 * eps)
                if j < 4:
                    A[i, r, j] = value
                else:
                    B[i, r] = value


def step_jacobians(
    params: ArmParameters, states: ArrayLike, torques: ArrayLike, dt: float, substeps: int = 4, eps: float = 1e-6
) -> tuple[FloatArray, FloatArray]:
    """Jacobians ``A = d step / d x`` (N, 4, 4) and ``B = d step / d tau`` (N, 4) of :func:`step`, by central differences."""
    validate_integration(dt, substeps)
    x, _ = _as_states(states)
    tau = _as_inputs(torques, x.shape[0], "torques")
    A = np.empty((x.shape[0], STATE_DIM, STATE_DIM))
    B = np.empty((x.shape[0], STATE_DIM))
    _over_rows(
        _step_jacobian_batch, x.shape[0], 40 * int(substeps) * BLOCK_EVALUATION_NS,
        params.coefficients(), x, tau, float(dt), int(substeps), float(eps), A, B,
    )  # fmt: skip
    return A, B


# --------------------------------------------------------------------------------------
# Appended for the perturbation wrappers (issue 8): a generalised torque on both joints.
# The passive joint has no actuator, but a real arm is pushed on both joints by the world
# (contacts, cable drag, a hand). The block integrator above carries the passive joint's
# torque as a row, so a disturbed step runs the same integrator as an undisturbed one.
# --------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _generalized_accelerations(
    p: FloatArray, s2: float, c2: float, dq1: float, dq2: float, tau1: float, tau2: float
) -> tuple[float, float]:
    """Eq. (1) with ``[tau1, tau2]`` on the right: the passive row gains ``tau2 / m22``, like negative friction."""
    friction2 = _passive_friction(p, dq2) - tau2
    ddq1 = _active_acceleration_given_friction(p, s2, c2, dq1, dq2, tau1, friction2)
    return ddq1, _passive_acceleration_given_friction(p, s2, c2, dq1, ddq1, friction2)


def generalized_accelerations(params: ArmParameters, state: ArrayLike, tau1: float, tau2: float) -> FloatArray:
    """Joint accelerations of one state ``(4,)`` under torque ``tau1`` on joint 1 and ``tau2`` on joint 2."""
    x, single = _as_states(state)
    if not single:
        raise ValueError(f"state must have shape (4,), got {x.shape}")
    p = params.coefficients()
    return np.array(_generalized_accelerations(p, math.sin(x[0, 1]), math.cos(x[0, 1]), x[0, 2], x[0, 3], tau1, tau2))


def step_generalized(
    params: ArmParameters, state: ArrayLike, tau1: float, tau2: float, dt: float, substeps: int = 8
) -> FloatArray:
    """:func:`step` for one state with a generalised torque ``[tau1, tau2]`` held over ``dt``."""
    validate_integration(dt, substeps)
    x, single = _as_states(state)
    if not single:
        raise ValueError(f"state must have shape (4,), got {x.shape}")
    out = np.empty(STATE_DIM)
    _rk4_torque_single(params.coefficients(), x[0], float(tau1), float(tau2), float(dt), int(substeps), out)
    return out


def step_generalized_into(
    coefficients: FloatArray, state: FloatArray, tau1: float, tau2: float, dt: float, substeps: int, out: FloatArray
) -> None:
    """Unchecked :func:`step_generalized` for the env, like :func:`step_into`."""
    _rk4_torque_single(coefficients, state, tau1, tau2, dt, substeps, out)


# Appended for issue 8: RK4 is explicit, so friction that is too stiff for the substep makes it
# blow up. Reject such a combination up front instead of producing NaN mid-episode.
RK4_STIFFNESS_LIMIT = 2.5  # |h lambda| on the negative real axis; RK4's stability boundary is 2.785


def friction_stiffness(params: ArmParameters, dt: float, substeps: int) -> float:
    """``h * lambda_max`` of the joint friction (``h = dt / substeps``): the fastest decay per RK4 substep.

    The friction's decay rates are the eigenvalues of ``M(theta2)^-1 diag(b1, b2 + coulomb2 /
    coulomb_velocity)`` (the tanh's slope at rest); they are bounded by its trace
    ``(b1 m22 + beta2 m11) / det M``, maximised here over ``theta2``. It is not the passive
    link's own ``1 / m22``: with joint 1 free to recoil, the relative motion is lighter.
    """
    a, b, d = params.coefficients()[[_A, _B, _D]]
    c = np.linspace(-1.0, 1.0, 201)
    m11, m12 = a + 2.0 * b * c, d + b * c
    det = m11 * d - m12 * m12
    beta2 = params.b2 + params.coulomb2 / params.coulomb_velocity
    return float(dt / substeps * np.max((params.b1 * d + beta2 * m11) / det))


def validate_friction_stiffness(params: ArmParameters, dt: float, substeps: int) -> None:
    """``ValueError`` when the friction is too stiff for RK4 at this ``dt`` and ``substeps``."""
    value = friction_stiffness(params, dt, substeps)
    if value > RK4_STIFFNESS_LIMIT:
        needed = math.ceil(substeps * value / RK4_STIFFNESS_LIMIT)
        raise ValueError(
            f"joint friction (b1, b2, coulomb2/coulomb_velocity) is too stiff for RK4 at dt/substeps = "
            f"{dt / substeps:.3g} s: h*lambda = {value:.3g} must be <= {RK4_STIFFNESS_LIMIT}; "
            f"use substeps >= {needed} or less friction"
        )
