"""The public torque-driven dynamics of the arm: Eq. (1), its PFL form, RK4 stepping and invariants.

Shapes, per function:

- ``accelerations``, ``torque_for_acceleration``, ``passive_acceleration``,
  ``state_derivative``, ``affine_fields``, ``step`` and ``simulate`` take one state
  ``(4,)`` or a batch ``(N, 4)``, with a torque (or ``ddq1``) that is a scalar or ``(N,)``;
  a single state gives a single result. They run the compiled batch kernels, a single
  state as a batch of one.
- ``mass_matrix`` takes angles ``theta2`` of any shape; ``bias_forces``,
  ``kinetic_energy`` and ``angular_momentum`` take states of any shape ``(..., 4)``.
  They are plain numpy.
- ``generalized_accelerations`` and ``step_generalized`` take exactly one state ``(4,)``
  and a torque on each joint.
- ``step_into`` (one contiguous state ``(4,)``) and ``step_batch_into`` (a contiguous
  batch ``(N, 4)``) are the envs' unchecked hot paths: the env validates once, then calls
  them every step.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from underactuated2r import _validate
from underactuated2r.model._kernels import (
    _A,
    _B,
    _B1,
    _B2,
    _C2,
    _D,
    _VC,
    _accelerations_batch,
    _generalized_accelerations,
    _passive_batch,
    _rk4_torque_batch,
    _rk4_torque_single,
    _torque_batch,
)
from underactuated2r.model._parallel import BLOCK_EVALUATION_NS, _over_rows
from underactuated2r.model.parameters import STATE_DIM, ArmParameters, FloatArray

__all__ = [
    "RK4_STIFFNESS_LIMIT",
    "accelerations",
    "affine_fields",
    "angular_momentum",
    "bias_forces",
    "friction_stiffness",
    "generalized_accelerations",
    "kinetic_energy",
    "mass_matrix",
    "passive_acceleration",
    "simulate",
    "state_derivative",
    "step",
    "step_batch_into",
    "step_generalized",
    "step_into",
    "torque_for_acceleration",
    "validate_friction_stiffness",
    "validate_integration",
]

# Largest |h lambda| accepted for a friction decay (on the negative real axis) per substep;
# RK4's stability boundary there is 2.785.
RK4_STIFFNESS_LIMIT = 2.5


def _as_states(x: ArrayLike, name: str = "state") -> tuple[FloatArray, bool]:
    """``(N, 4)`` contiguous states and whether the input was one state ``(4,)``."""
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] != STATE_DIM or arr.ndim > 2:
        raise ValueError(f"{name} must have shape (4,) or (N, 4), got {arr.shape}")
    single = arr.ndim == 1
    return np.ascontiguousarray(arr.reshape(-1, STATE_DIM)), single


def _as_single_state(x: ArrayLike) -> FloatArray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.shape != (STATE_DIM,):
        raise ValueError(f"state must have shape (4,), got {arr.shape}")
    return np.ascontiguousarray(arr)


def _as_inputs(u: ArrayLike, n: int, name: str) -> FloatArray:
    """A scalar or ``(n,)`` input as a contiguous ``(n,)`` array."""
    arr = np.asarray(u, dtype=np.float64)
    if arr.ndim > 1 or (arr.ndim == 1 and arr.shape[0] not in (1, n)):
        raise ValueError(f"{name} must be a scalar or have shape ({n},), got {arr.shape}")
    return np.ascontiguousarray(np.broadcast_to(arr.reshape(-1), (n,)))


def validate_integration(dt: float, substeps: int) -> tuple[float, int]:
    """``(dt, substeps)`` as ``(float, int)``, checked: ``dt`` in (0, 1] s, ``substeps`` in [1, 1000]."""
    return (
        _validate.finite("dt", dt, low=0.0, high=1.0, low_open=True),
        _validate.integer("substeps", substeps, low=1, high=1000),
    )


def mass_matrix(params: ArmParameters, theta2: ArrayLike) -> FloatArray:
    """M(theta2) of Eq. (1) for angles of any shape ``(...)``; returns ``(..., 2, 2)``."""
    c2 = np.cos(np.asarray(theta2, dtype=np.float64))
    a, b, d = params.coefficients()[[_A, _B, _D]]
    m11 = a + 2.0 * b * c2
    m12 = d + b * c2
    return np.stack([np.stack([m11, m12], -1), np.stack([m12, np.full_like(c2, d)], -1)], -2)


def bias_forces(params: ArmParameters, state: ArrayLike) -> FloatArray:
    """Coriolis/centrifugal vector h of Eq. (1) plus joint friction, for states ``(..., 4)``; returns ``(..., 2)``."""
    x = np.asarray(state, dtype=np.float64)
    p = params.coefficients()
    s2, dq1, dq2 = np.sin(x[..., 1]), x[..., 2], x[..., 3]
    h1 = -p[_B] * s2 * (2.0 * dq1 * dq2 + dq2**2) + p[_B1] * dq1
    h2 = p[_B] * s2 * dq1**2 + p[_B2] * dq2 + p[_C2] * np.tanh(dq2 / p[_VC])
    return np.stack([h1, h2], -1)


def accelerations(params: ArmParameters, state: ArrayLike, torque: ArrayLike) -> FloatArray:
    """Forward dynamics: ``[ddq1, ddq2]`` ``(2,)`` or ``(N, 2)`` under torque ``tau`` on joint 1."""
    x, single = _as_states(state)
    tau = _as_inputs(torque, x.shape[0], "torque")
    out = np.empty((x.shape[0], 2))
    _accelerations_batch(params.coefficients(), x, tau, out)
    return out[0] if single else out


def torque_for_acceleration(params: ArmParameters, state: ArrayLike, ddq1: ArrayLike) -> FloatArray | float:
    """Inverse of the PFL (Eq. 2): the torque (a float, or ``(N,)``) that gives joint 1 the acceleration ``ddq1``."""
    x, single = _as_states(state)
    u = _as_inputs(ddq1, x.shape[0], "ddq1")
    out = np.empty(x.shape[0])
    _torque_batch(params.coefficients(), x, u, out)
    return float(out[0]) if single else out


def passive_acceleration(params: ArmParameters, state: ArrayLike, ddq1: ArrayLike) -> FloatArray | float:
    """Eq. (2b): the passive joint's acceleration (a float, or ``(N,)``) when joint 1 accelerates at ``ddq1``."""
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
    """The drift ``f`` and input field ``g`` of Eq. (3), each shaped like ``state``: ``dx/dt = f(x) + g(x) u``, ``u = ddq1``."""
    x, single = _as_states(state)
    drift = np.concatenate([x[:, 2:], np.zeros((x.shape[0], 2))], axis=1)
    drift[:, 3] = np.asarray(passive_acceleration(params, x, np.zeros(x.shape[0])))
    H = params.H
    gfield = np.zeros_like(x)
    gfield[:, 2] = 1.0
    gfield[:, 3] = -(1.0 + H * np.cos(x[:, 1]))
    return (drift[0], gfield[0]) if single else (drift, gfield)


def step(params: ArmParameters, state: ArrayLike, torque: ArrayLike, dt: float, substeps: int = 8) -> FloatArray:
    """Advance one control step ``dt`` with the torque held (zero-order hold), RK4 with ``substeps``.

    ``state`` is ``(4,)`` or ``(N, 4)``, ``torque`` a scalar or ``(N,)``; returns the next
    state(s), shaped like ``state``.
    """
    dt, substeps = validate_integration(dt, substeps)
    x, single = _as_states(state)
    tau = _as_inputs(torque, x.shape[0], "torque")
    out = np.empty_like(x)
    step_batch_into(params.coefficients(), x, tau, dt, substeps, out)
    return out[0] if single else out


def step_into(
    coefficients: FloatArray,
    state: FloatArray,
    torque: float,
    dt: float,
    substeps: int,
    out: FloatArray,
    passive_torque: float = 0.0,
) -> None:
    """Unchecked hot path of ``step`` for one state: writes the next state into ``out``.

    ``coefficients`` is ``ArmParameters.coefficients()``; ``state`` and ``out`` are
    contiguous float64 arrays of shape ``(4,)``. ``torque`` acts on joint 1 and
    ``passive_torque`` on joint 2 (an external push: the joint has no actuator); it enters
    the passive law as friction of the opposite sign, which is how the block integrator
    carries it. The env calls this after validating once.
    """
    _rk4_torque_single(coefficients, state, torque, passive_torque, dt, substeps, out)


def step_batch_into(
    coefficients: FloatArray, states: FloatArray, torques: FloatArray, dt: float, substeps: int, out: FloatArray
) -> None:
    """Unchecked hot path of ``step`` for contiguous states ``(N, 4)`` and torques ``(N,)``; the vector env calls it."""
    work = 4 * substeps * BLOCK_EVALUATION_NS
    _over_rows(_rk4_torque_batch, states.shape[0], work, coefficients, states, torques, dt, substeps, out)


def simulate(params: ArmParameters, state: ArrayLike, torques: ArrayLike, dt: float, substeps: int = 8) -> FloatArray:
    """Roll out a torque sequence with ``step``.

    ``state`` is ``(4,)`` or ``(N, 4)``; ``torques`` is ``(T,)`` (every arm gets the same
    torque) or ``(T, N)``. Returns the states ``(T + 1, 4)`` for one state, else ``(T + 1, N, 4)``.
    """
    dt, substeps = validate_integration(dt, substeps)
    x, single = _as_states(state)
    taus = np.asarray(torques, dtype=np.float64).reshape(len(torques), -1)
    traj = np.empty((taus.shape[0] + 1, x.shape[0], STATE_DIM))
    traj[0] = x
    p = params.coefficients()
    for k in range(taus.shape[0]):
        tau = np.ascontiguousarray(np.broadcast_to(taus[k], (x.shape[0],)))
        step_batch_into(p, traj[k], tau, dt, substeps, traj[k + 1])
    return traj[:, 0] if single else traj


def generalized_accelerations(params: ArmParameters, state: ArrayLike, tau1: float, tau2: float) -> FloatArray:
    """Joint accelerations ``(2,)`` of one state ``(4,)`` under torque ``tau1`` on joint 1 and ``tau2`` on joint 2."""
    x = _as_single_state(state)
    tau1, tau2 = _validate.finite("tau1", tau1), _validate.finite("tau2", tau2)
    p = params.coefficients()
    return np.array(_generalized_accelerations(p, math.sin(x[1]), math.cos(x[1]), x[2], x[3], tau1, tau2))


def step_generalized(
    params: ArmParameters, state: ArrayLike, tau1: float, tau2: float, dt: float, substeps: int = 8
) -> FloatArray:
    """``step`` for exactly one state ``(4,)`` with torque ``tau1`` on joint 1 and ``tau2`` on joint 2.

    Returns the next state ``(4,)``. With ``tau2 = 0`` it equals ``step`` bit for bit.
    """
    dt, substeps = validate_integration(dt, substeps)
    x = _as_single_state(state)
    tau1, tau2 = _validate.finite("tau1", tau1), _validate.finite("tau2", tau2)
    out = np.empty(STATE_DIM)
    step_into(params.coefficients(), x, tau1, dt, substeps, out, passive_torque=tau2)
    return out


def kinetic_energy(params: ArmParameters, state: ArrayLike) -> FloatArray:
    """``0.5 dq^T M(q2) dq`` (J) for states ``(..., 4)``; returns ``(...)``."""
    x = np.asarray(state, dtype=np.float64)
    dq = x[..., 2:]
    m = mass_matrix(params, x[..., 1])
    return 0.5 * np.einsum("...i,...ij,...j->...", dq, m, dq)


def angular_momentum(params: ArmParameters, state: ArrayLike) -> FloatArray:
    """Total angular momentum about the base joint (kg m^2/s), ``m11 dq1 + m12 dq2``, for states ``(..., 4)``."""
    x = np.asarray(state, dtype=np.float64)
    m = mass_matrix(params, x[..., 1])
    return m[..., 0, 0] * x[..., 2] + m[..., 0, 1] * x[..., 3]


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
    """``ValueError`` when the friction is too stiff for RK4 at this ``dt`` and ``substeps``.

    RK4 is explicit, so friction that decays faster than the substep can follow makes it
    blow up; this rejects such a combination up front instead of producing NaN mid-episode.
    """
    value = friction_stiffness(params, dt, substeps)
    if value > RK4_STIFFNESS_LIMIT:
        needed = math.ceil(substeps * value / RK4_STIFFNESS_LIMIT)
        raise ValueError(
            f"joint friction (b1, b2, coulomb2/coulomb_velocity) is too stiff for RK4 at dt/substeps = "
            f"{dt / substeps:.3g} s: h*lambda = {value:.3g} must be <= {RK4_STIFFNESS_LIMIT}; "
            f"use substeps >= {needed} or less friction"
        )
