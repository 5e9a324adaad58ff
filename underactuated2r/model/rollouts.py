"""Batched rollouts for the planner and tracking: polynomial joint-1 accelerations and step Jacobians.

- ``integrate_acceleration_polynomial`` integrates the PFL model (Eq. 2) under a
  polynomial joint-1 acceleration: the planner's fast, continuous search model.
- ``rollout_acceleration_polynomial_zoh`` executes the same plan as the env would (computed
  torque held over each control step, RK4 substeps), so a plan is exactly executable.
- ``step_jacobians`` linearises ``underactuated2r.model.dynamics.step`` for tracking.
- ``basis_matrix`` is the steering input class of one cycle, ``s (1 - s) P_k(2 s - 1)``
  in monomials: the expert's planner and the cycle-level env both build their
  polynomials from it. It lives here, below both, because the env layer may not import
  the control layer, and because the planner's warm-start cache key hashes the model
  package, so a change of the basis invalidates cached libraries.

States are ``(4,)`` or ``(N, 4)`` and polynomial coefficient sets ``(K,)`` or ``(N, K)``
(ascending powers); a single state with a single coefficient set gives single results.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.polynomial import legendre, polynomial
from numpy.typing import ArrayLike

from underactuated2r import _validate
from underactuated2r.model._kernels import _rk4_acceleration_batch, _step_jacobian_batch, _zoh_polynomial_batch
from underactuated2r.model._parallel import BLOCK_EVALUATION_NS, SCALAR_EVALUATION_NS, _over_rows
from underactuated2r.model.dynamics import _as_inputs, _as_states, validate_integration
from underactuated2r.model.parameters import STATE_DIM, ArmParameters, FloatArray

__all__ = ["basis_matrix", "integrate_acceleration_polynomial", "rollout_acceleration_polynomial_zoh", "step_jacobians"]


@lru_cache(maxsize=8)
def basis_matrix(n_basis: int) -> FloatArray:
    """Row ``k``: ascending monomial coefficients in ``s`` of ``s (1 - s) P_k(2 s - 1)``, shape ``(K, K + 2)``."""
    _validate.integer("n_basis", n_basis, low=1)
    rows = np.zeros((n_basis, n_basis + 2))
    for k in range(n_basis):
        in_x = legendre.leg2poly(np.eye(n_basis)[k, : k + 1])
        in_s = np.zeros(1)
        for j, c in enumerate(in_x):
            in_s = polynomial.polyadd(in_s, c * polynomial.polypow([-1.0, 2.0], j))
        in_s = polynomial.polymul(in_s, [0.0, 1.0, -1.0])
        rows[k, : in_s.size] = in_s
    rows.setflags(write=False)
    return rows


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


def integrate_acceleration_polynomial(
    params: ArmParameters,
    state: ArrayLike,
    coefficients: ArrayLike,
    period: float,
    n_steps: int,
    record_every: int | None = None,
) -> FloatArray:
    """Integrate the PFL model (Eq. 2) under the joint-1 acceleration ``u(s) = sum_j c_j s^j``, ``s = t / period``.

    RK4 with ``n_steps`` steps over ``period``. Returns the final state ``(4,)`` or
    ``(N, 4)`` or, with ``record_every``, the samples ``([N,] n_steps // record_every + 1, 4)``;
    sample ``k`` is the state at ``t = k * record_every * period / n_steps``.
    """
    period = _validate.positive("period", period)
    n_steps = _validate.integer("n_steps", n_steps, low=1)
    every = n_steps if record_every is None else _validate.integer("record_every", record_every, low=1)
    if n_steps % every:
        raise ValueError(f"record_every must divide n_steps={n_steps}, got {record_every}")
    x, coeffs, single = _states_and_coefficients(state, coefficients)
    n = x.shape[0]
    out = np.empty((n, n_steps // every + 1, STATE_DIM))
    _over_rows(
        _rk4_acceleration_batch, n, 4 * n_steps * SCALAR_EVALUATION_NS,
        params.coefficients(), x, coeffs, period, n_steps, every, out,
    )  # fmt: skip
    result = out[:, -1] if record_every is None else out
    return result[0] if single else result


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
    model is integrated by RK4 with ``substeps``, exactly like ``step``. Returns the states
    ``([N,] n + 1, 4)`` and torques ``([N,] n)``. The period must be a whole number of
    control steps.
    """
    dt, substeps = validate_integration(dt, substeps)
    period = _validate.positive("period", period)
    n_control = round(period / dt)
    if n_control < 1 or abs(n_control * dt - period) > 1e-9 * max(1.0, period):
        raise ValueError(f"period must be a positive whole number of control steps dt={dt}, got {period}")
    x, coeffs, single = _states_and_coefficients(state, coefficients)
    n = x.shape[0]
    states = np.empty((n, n_control + 1, STATE_DIM))
    torques = np.empty((n, n_control))
    _over_rows(
        _zoh_polynomial_batch, n, n_control * (4 * substeps * BLOCK_EVALUATION_NS + SCALAR_EVALUATION_NS),
        params.coefficients(), x, coeffs, period, dt, n_control, substeps, states, torques,
    )  # fmt: skip
    return (states[0], torques[0]) if single else (states, torques)


def step_jacobians(
    params: ArmParameters, states: ArrayLike, torques: ArrayLike, dt: float, substeps: int = 4, eps: float = 1e-6
) -> tuple[FloatArray, FloatArray]:
    """Jacobians ``A = d step / d x`` ``(N, 4, 4)`` and ``B = d step / d tau`` ``(N, 4)`` of ``step``.

    By central differences with step ``eps``, on states ``(4,)`` or ``(N, 4)`` and torques
    that are a scalar or ``(N,)``; the result always has the batch axis.
    """
    dt, substeps = validate_integration(dt, substeps)
    eps = _validate.positive("eps", eps)
    x, _ = _as_states(states)
    tau = _as_inputs(torques, x.shape[0], "torques")
    A = np.empty((x.shape[0], STATE_DIM, STATE_DIM))
    B = np.empty((x.shape[0], STATE_DIM))
    _over_rows(
        _step_jacobian_batch, x.shape[0], 40 * substeps * BLOCK_EVALUATION_NS,
        params.coefficients(), x, tau, dt, substeps, eps, A, B,
    )  # fmt: skip
    return A, B
