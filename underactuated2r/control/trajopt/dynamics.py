"""Eq. (1) in CasADi: the symbolic arm dynamics and the env's RK4 step that the NLPs are built on.

This is the only second copy of the physics. It is written from the same packed constants
as the numba kernels of ``underactuated2r.model``, but derived differently (Cramer's
rule on the mass matrix, not the model's PFL elimination), and the tests check the two
agree to 1e-12.

casadi is in the ``trajopt`` extra; ``import_casadi`` imports it on first use, so
importing this module does not need it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from underactuated2r.model import ArmParameters

__all__ = [
    "casadi_accelerations",
    "casadi_dynamics",
    "casadi_step",
    "coefficient_key",
    "import_casadi",
]


def import_casadi() -> Any:
    """casadi, or an ImportError that names the extra to install."""
    try:
        import casadi
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "underactuated2r.control.trajopt needs casadi: pip install 'underactuated2r[trajopt]'"
        ) from exc
    return casadi


def coefficient_key(params: ArmParameters | ArrayLike) -> tuple[float, ...]:
    """The physical constants (a, b, d, b1, b2, c2, v_c) as a hashable tuple.

    Takes an ``ArmParameters``, its packed ``coefficients()`` (which append two
    reciprocals for the kernels) or such a tuple.
    """
    packed = params.coefficients() if isinstance(params, ArmParameters) else np.asarray(params, dtype=np.float64)
    if packed.shape not in ((7,), (ArmParameters().coefficients().size,)):
        raise ValueError(
            "params must be an ArmParameters, its packed coefficients() or the 7 constants "
            f"(a, b, d, b1, b2, c2, v_c), got shape {packed.shape}"
        )
    return tuple(float(v) for v in packed[:7])


def casadi_accelerations(params: ArmParameters | ArrayLike, x: Any, tau: Any) -> tuple[Any, Any]:
    """``(ddq1, ddq2)`` of Eq. (1) as CasADi expressions of a state ``x`` (4) and torque ``tau``.

    ``params`` is an ``ArmParameters`` or its packed ``coefficients()``.

    Written as Cramer's rule on the 2x2 mass matrix, not as the model's PFL elimination,
    so the agreement test compares two different derivations of the same equations.
    """
    ca = import_casadi()
    a, b, d, b1, b2, c2, vc = coefficient_key(params)
    s, c = ca.sin(x[1]), ca.cos(x[1])
    dq1, dq2 = x[2], x[3]
    m11 = a + 2.0 * b * c
    m12 = d + b * c
    h1 = -b * s * (2.0 * dq1 * dq2 + dq2 * dq2)
    h2 = b * s * dq1 * dq1
    friction2 = b2 * dq2
    if c2 != 0.0:
        friction2 = friction2 + c2 * ca.tanh(dq2 / vc)
    r1 = tau - h1 - b1 * dq1
    r2 = -h2 - friction2
    det = m11 * d - m12 * m12
    return (d * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


def casadi_dynamics(params: ArmParameters | ArrayLike) -> Any:
    """``f(x, tau) -> dx/dt`` as a ``casadi.Function``."""
    ca = import_casadi()
    x, tau = ca.SX.sym("x", 4), ca.SX.sym("tau")
    ddq1, ddq2 = casadi_accelerations(params, x, tau)
    return ca.Function("f", [x, tau], [ca.vertcat(x[2], x[3], ddq1, ddq2)], ["x", "tau"], ["xdot"])


def casadi_step(params: ArmParameters | ArrayLike, substeps: int) -> Any:
    """``F(x, tau, h) -> x(h)``: RK4 with ``substeps`` substeps and the torque held, like ``model.step``."""
    ca = import_casadi()
    f = casadi_dynamics(params)
    x, tau, h = ca.SX.sym("x", 4), ca.SX.sym("tau"), ca.SX.sym("h")
    dt = h / substeps
    y = x
    for _ in range(substeps):
        k1 = f(y, tau)
        k2 = f(y + 0.5 * dt * k1, tau)
        k3 = f(y + 0.5 * dt * k2, tau)
        k4 = f(y + dt * k3, tau)
        y = y + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return ca.Function("F", [x, tau, h], [y], ["x", "tau", "h"], ["x_next"])
