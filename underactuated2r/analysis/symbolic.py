"""The arm's model derived symbolically from the Lagrangian of the two links.

This is deliberately independent of ``underactuated2r.model``: it starts from the link
kinematics, builds the kinetic energy, and lets the Euler-Lagrange equations produce
``M(theta2)``, ``h`` and the affine form ``dx/dt = f(x) + g(x) u`` (paper Eq. 3). Tests
compare it with the numeric model at random points, so a slip in either shows up.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import sympy as sp

__all__ = [
    "H_SYMBOL",
    "PHYSICAL_SYMBOLS",
    "STATE_SYMBOLS",
    "LagrangianModel",
    "affine_fields_from_lagrangian",
    "lagrangian_model",
    "reduced_fields",
]

theta1, theta2, dtheta1, dtheta2 = sp.symbols("theta1 theta2 dtheta1 dtheta2", real=True)
#: The state x = [theta1, theta2, dtheta1, dtheta2] of Eq. (3).
STATE_SYMBOLS: tuple[sp.Symbol, ...] = (theta1, theta2, dtheta1, dtheta2)
H_SYMBOL = sp.Symbol("H", positive=True)
PHYSICAL_SYMBOLS: dict[str, sp.Symbol] = {
    name: sp.Symbol(name, positive=True) for name in ("m1", "m2", "l1", "l2", "lc1", "lc2", "I1", "I2")
}


@dataclass(frozen=True)
class LagrangianModel:
    """``M(q) ddq + h(q, dq) = [tau, 0]`` with every entry a sympy expression in the physical symbols."""

    kinetic_energy: sp.Expr
    mass_matrix: sp.Matrix
    bias: sp.Matrix
    H: sp.Expr


@lru_cache(maxsize=1)
def lagrangian_model() -> LagrangianModel:
    """Euler-Lagrange equations of two rigid links in a horizontal plane (no potential energy)."""
    m1, m2, l1, lc1, lc2, I1, I2 = (PHYSICAL_SYMBOLS[k] for k in ("m1", "m2", "l1", "lc1", "lc2", "I1", "I2"))
    t = sp.Symbol("t", real=True)
    q1, q2 = sp.Function("q1")(t), sp.Function("q2")(t)
    # Centres of mass in the base frame; the rotation of link 2 is absolute angle q1 + q2.
    c1 = sp.Matrix([lc1 * sp.cos(q1), lc1 * sp.sin(q1)])
    c2 = sp.Matrix([l1 * sp.cos(q1) + lc2 * sp.cos(q1 + q2), l1 * sp.sin(q1) + lc2 * sp.sin(q1 + q2)])
    v1, v2 = c1.diff(t), c2.diff(t)
    kinetic = (
        sp.Rational(1, 2) * m1 * v1.dot(v1)
        + sp.Rational(1, 2) * I1 * q1.diff(t) ** 2
        + sp.Rational(1, 2) * m2 * v2.dot(v2)
        + sp.Rational(1, 2) * I2 * (q1.diff(t) + q2.diff(t)) ** 2
    )
    qs = (q1, q2)
    dqs = (q1.diff(t), q2.diff(t))
    ddqs = (q1.diff(t, 2), q2.diff(t, 2))
    # Euler-Lagrange with L = T (no gravity): d/dt dT/d(dq) - dT/dq.
    lagrange_rows = [
        sp.expand(sp.diff(kinetic, dq).diff(t) - sp.diff(kinetic, q)) for q, dq in zip(qs, dqs, strict=True)
    ]
    to_state = {ddqs[0]: sp.Symbol("ddq1"), ddqs[1]: sp.Symbol("ddq2")}
    rows = [row.subs(to_state) for row in lagrange_rows]
    acc = (sp.Symbol("ddq1"), sp.Symbol("ddq2"))
    mass = sp.Matrix(2, 2, lambda i, j: sp.diff(rows[i], acc[j]))
    bias = sp.Matrix([sp.expand(rows[i] - mass[i, 0] * acc[0] - mass[i, 1] * acc[1]) for i in range(2)])
    state_subs = {dqs[0]: dtheta1, dqs[1]: dtheta2}
    state_subs_q = {q1: theta1, q2: theta2}

    def to_symbols(expr: sp.Expr) -> sp.Expr:
        return sp.simplify(sp.trigsimp(expr.subs(state_subs).subs(state_subs_q)))

    mass = mass.applyfunc(to_symbols)
    bias = bias.applyfunc(to_symbols)
    kinetic_state = sp.simplify(kinetic.subs(state_subs).subs(state_subs_q))
    H = m2 * l1 * lc2 / (I2 + m2 * lc2**2)
    return LagrangianModel(kinetic_state, mass, bias, H)


@lru_cache(maxsize=1)
def affine_fields_from_lagrangian() -> tuple[sp.Matrix, sp.Matrix]:
    """``f``, ``g`` of Eq. (3) from the Lagrangian, in the physical symbols (u = ddtheta1).

    The passive row ``m21 u + m22 ddq2 + h2 = 0`` is solved for ``ddq2``.
    """
    model = lagrangian_model()
    m21, m22, h2 = model.mass_matrix[1, 0], model.mass_matrix[1, 1], model.bias[1]
    drift_passive = sp.simplify(-h2 / m22)
    input_passive = sp.simplify(-m21 / m22)
    f = sp.Matrix([dtheta1, dtheta2, 0, drift_passive])
    g = sp.Matrix([0, 0, 1, input_passive])
    return f, g


@lru_cache(maxsize=1)
def reduced_fields() -> tuple[sp.Matrix, sp.Matrix]:
    """``f``, ``g`` of Eq. (3) written with the single parameter ``H`` (a positive symbol).

    Obtained from ``affine_fields_from_lagrangian`` by substituting
    ``m2 l1 lc2 = H (I2 + m2 lc2^2)``; the substitution is checked to leave no physical
    symbol behind, which is the statement that the passive joint sees the arm only through H.
    """
    f, g = affine_fields_from_lagrangian()
    p = PHYSICAL_SYMBOLS
    # Eliminate l1 through H = m2 l1 lc2 / (I2 + m2 lc2^2).
    l1_of_H = H_SYMBOL * (p["I2"] + p["m2"] * p["lc2"] ** 2) / (p["m2"] * p["lc2"])
    f_h = f.applyfunc(lambda e: sp.simplify(e.subs(p["l1"], l1_of_H)))
    g_h = g.applyfunc(lambda e: sp.simplify(e.subs(p["l1"], l1_of_H)))
    leftover = (f_h.free_symbols | g_h.free_symbols) - set(STATE_SYMBOLS) - {H_SYMBOL}
    if leftover:
        raise RuntimeError(f"the passive dynamics depend on more than H: {sorted(map(str, leftover))}")
    return f_h, g_h
