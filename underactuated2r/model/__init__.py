"""All the physics of the arm; nothing else.

The horizontal planar 2R arm with an actuated first joint and a passive second joint. The
Gymnasium env, the vector env, the expert's planner and the analysis tools all call this
package. Notation follows the seed paper: the state is ``x = [theta1, theta2, dtheta1,
dtheta2]`` (rad, rad/s), joint 1 is driven by the torque ``tau`` (N m), joint 2 swings
freely, and there is no gravity.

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

Modules:

- ``parameters``: ``ArmParameters`` and ``STATE_DIM``.
- ``dynamics``: forward and inverse dynamics, RK4 stepping, energy and momentum, the
  integration checks. Its docstring lists the array shapes each function takes.
- ``rollouts``: the planner's polynomial rollouts and the step Jacobians for tracking.
- ``_kernels`` (compiled numba kernels) and ``_parallel`` (the worker-thread pool) are
  private.
"""

from __future__ import annotations

from typing import Any

from underactuated2r._deprecation import moved_names
from underactuated2r.model._kernels import TRIG_ANCHOR_SUBSTEPS, TRIG_SHIFT_LIMIT
from underactuated2r.model._parallel import (
    BLOCK_EVALUATION_NS,
    PARALLEL_MIN_NS,
    SCALAR_EVALUATION_NS,
    THREADS_VARIABLE,
    worker_threads,
)
from underactuated2r.model.dynamics import (
    RK4_STIFFNESS_LIMIT,
    accelerations,
    affine_fields,
    angular_momentum,
    bias_forces,
    friction_stiffness,
    generalized_accelerations,
    kinetic_energy,
    mass_matrix,
    passive_acceleration,
    simulate,
    state_derivative,
    step,
    step_batch_into,
    step_generalized,
    step_into,
    torque_for_acceleration,
    validate_friction_stiffness,
    validate_integration,
)
from underactuated2r.model.parameters import STATE_DIM, ArmParameters
from underactuated2r.model.rollouts import (
    integrate_acceleration_polynomial,
    rollout_acceleration_polynomial_zoh,
    step_jacobians,
)

__all__ = [
    "BLOCK_EVALUATION_NS",
    "PARALLEL_MIN_NS",
    "RK4_STIFFNESS_LIMIT",
    "SCALAR_EVALUATION_NS",
    "STATE_DIM",
    "THREADS_VARIABLE",
    "TRIG_ANCHOR_SUBSTEPS",
    "TRIG_SHIFT_LIMIT",
    "ArmParameters",
    "accelerations",
    "affine_fields",
    "angular_momentum",
    "bias_forces",
    "friction_stiffness",
    "generalized_accelerations",
    "integrate_acceleration_polynomial",
    "kinetic_energy",
    "mass_matrix",
    "passive_acceleration",
    "rollout_acceleration_polynomial_zoh",
    "simulate",
    "state_derivative",
    "step",
    "step_batch_into",
    "step_generalized",
    "step_into",
    "step_jacobians",
    "torque_for_acceleration",
    "validate_friction_stiffness",
    "validate_integration",
    "worker_threads",
]


def _step_generalized_into(
    coefficients: Any, state: Any, tau1: float, tau2: float, dt: float, substeps: int, out: Any
) -> None:
    step_into(coefficients, state, tau1, dt, substeps, out, passive_torque=tau2)


__getattr__ = moved_names(
    __name__,
    {
        "step_generalized_into": (
            "underactuated2r.model:_step_generalized_into",
            "use step_into(coefficients, state, tau1, dt, substeps, out, passive_torque=tau2)",
        )
    },
)
