"""Reference dynamics for the tests: Eq. (1) and textbook RK4, written independently of ``underactuated2r.model``.

Only the parameter fields of ``ArmParameters`` are read; the mass matrix, the Coriolis terms,
the friction and the integrator are written out here from the paper's equations, so a test
that compares the model (or the env) with these functions compares two independent codes.
"""

from __future__ import annotations

import math

import numpy as np

from underactuated2r.model import ArmParameters


def paper_matrices(p: ArmParameters, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """M and h exactly as printed under Eq. (1) for one state ``(4,)``."""
    q2, dq1, dq2 = x[1], x[2], x[3]
    m11 = p.I1 + p.I2 + p.m1 * p.lc1**2 + p.m2 * (p.l1**2 + p.lc2**2) + 2 * p.m2 * p.l1 * p.lc2 * math.cos(q2)
    m12 = p.I2 + p.m2 * p.lc2**2 + p.m2 * p.l1 * p.lc2 * math.cos(q2)
    m22 = p.I2 + p.m2 * p.lc2**2
    h1 = -p.m2 * p.l1 * p.lc2 * math.sin(q2) * (2 * dq1 * dq2 + dq2**2)
    h2 = p.m2 * p.l1 * p.lc2 * math.sin(q2) * dq1**2
    return np.array([[m11, m12], [m12, m22]]), np.array([h1, h2])


def paper_accelerations(p: ArmParameters, x: np.ndarray, tau1: float, tau2: float = 0.0) -> np.ndarray:
    """``[ddq1, ddq2]`` from ``M ddq = [tau1, tau2] - h - f``, with the viscous and tanh-smoothed Coulomb friction ``f``."""
    M, h = paper_matrices(p, x)
    friction = np.array([p.b1 * x[2], p.b2 * x[3] + p.coulomb2 * math.tanh(x[3] / p.coulomb_velocity)])
    return np.linalg.solve(M, np.array([tau1, tau2]) - h - friction)


def paper_derivative(p: ArmParameters, x: np.ndarray, tau1: float, tau2: float = 0.0) -> np.ndarray:
    """``dx/dt`` of one state ``(4,)``."""
    return np.concatenate([x[2:], paper_accelerations(p, x, tau1, tau2)])


def rk4_step(p: ArmParameters, x: np.ndarray, tau1: float, tau2: float, dt: float, substeps: int) -> np.ndarray:
    """Textbook RK4 with ``substeps`` steps over ``dt``, torques held: the scheme the env documents."""
    h = dt / substeps
    for _ in range(substeps):
        k1 = paper_derivative(p, x, tau1, tau2)
        k2 = paper_derivative(p, x + 0.5 * h * k1, tau1, tau2)
        k3 = paper_derivative(p, x + 0.5 * h * k2, tau1, tau2)
        k4 = paper_derivative(p, x + h * k3, tau1, tau2)
        x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x
