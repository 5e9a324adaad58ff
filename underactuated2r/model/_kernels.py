"""The compiled numba kernels: every arithmetic operation of the arm's dynamics and its integrators.

Nothing here checks its arguments; the public functions of ``dynamics`` and ``rollouts``
validate once and then call these. The batch kernels that end in ``start, stop`` work on
rows ``start .. stop`` of their arrays, so ``_parallel`` can split a batch over threads.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

# Layout of the packed coefficient vector, ArmParameters.coefficients(). It lives with the
# kernels that read it because numba's on-disk cache (cache=True) is keyed on this file
# alone: an index imported from another file would be frozen into the cached machine code,
# and changing it there would not recompile the kernels.
_A, _B, _D, _B1, _B2, _C2, _VC, _INV_D, _INV_VC = range(9)
COEFFICIENT_COUNT = 9


# --------------------------------------------------------------------------------------
# Scalar kernels: the equations of motion for one arm, and their batch loops.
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


@numba.njit(cache=True)
def _generalized_accelerations(
    p: FloatArray, s2: float, c2: float, dq1: float, dq2: float, tau1: float, tau2: float
) -> tuple[float, float]:
    """Eq. (1) with ``[tau1, tau2]`` on the right: the passive row gains ``tau2 / m22``, like negative friction."""
    friction2 = _passive_friction(p, dq2) - tau2
    ddq1 = _active_acceleration_given_friction(p, s2, c2, dq1, dq2, tau1, friction2)
    return ddq1, _passive_acceleration_given_friction(p, s2, c2, dq1, ddq1, friction2)


# --------------------------------------------------------------------------------------
# The integrator: classical RK4 with ``substeps`` per control step, torque held. It is the
# only integrator of the torque-driven model; every stepping path (single env, vector env,
# planner rollouts, Jacobians, a torque on the passive joint) runs it on a block of arms
# laid out one quantity per row. One arm's control step at the env's 8 substeps costs about
# 126 ns on the benchmark machine (benchmarks/vector_throughput.py measures it).
#
# Three things make it fast without changing the method:
# - Stage-major order (one stage for all arms of a block, then the next) gives the CPU
#   independent work, where one arm alone is a chain of dependent divisions.
# - The stage angles are close to the substep's start angle (|offset| = |h dq2| is a few
#   milliradians), so their sine and cosine come from the angle-addition formula with
#   Taylor series for the offset instead of libm calls, which would otherwise dominate.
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
# Rollouts for the planner and tracking: the env's own discrete flow (zero-order-hold
# torque, RK4 substeps), so a plan is exactly executable, and its Jacobians.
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
        _rk4_block(p, w, w.shape[1], dt / substeps, substeps)  # w.shape[1], not 10: see _rk4_torque_single
        for j in range(5):
            for r in range(4):
                value = (w[_W_Q1 + r, 2 * j] - w[_W_Q1 + r, 2 * j + 1]) / (2.0 * eps)
                if j < 4:
                    A[i, r, j] = value
                else:
                    B[i, r] = value
