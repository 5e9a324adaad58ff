"""Section 5 re-derived with sympy: Eqs. (33)-(44), the Appendix, and why (37) contradicts (40).

Independent of ``underactuated2r.control.paper_scheme`` (which uses rational arithmetic
without sympy); the tests check that both derivations agree.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from functools import lru_cache

import numpy as np
import sympy as sp

from underactuated2r.control.paper_scheme import PRINTED_B_TERMS, PRINTED_C_TERMS

__all__ = [
    "MONOMIALS",
    "CoefficientRow",
    "Infeasibility",
    "Section5",
    "coefficient_table",
    "derived_p_coefficients",
    "infeasibility",
    "numerical_minimum",
    "printed_b",
    "printed_c",
    "section5",
]

tau, sigma = sp.symbols("tau sigma", real=True)
a1, a2, a3 = sp.symbols("a1 a2 a3", real=True)
e1, e2, eta1, eta2 = sp.symbols("e1 e2 eta1 eta2", real=True)
H, c20, s20 = sp.symbols("H c20 s20", real=True)
MONOMIALS = (a1**2, a2**2, a3**2, a1 * a2, a1 * a3, a2 * a3)


@dataclass(frozen=True)
class Section5:
    u: sp.Expr  # Eq. (33)
    z1: sp.Expr  # Eq. (34)
    xi1: sp.Expr  # Eq. (35)/(40) left-hand side
    b: tuple[sp.Rational, ...]  # Eq. (37): int_0^1 z1^2
    c: tuple[sp.Rational, ...]  # Eq. (38): D = (1 / (2 H c20)) sum c a a, i.e. c = -int_0^1 int_0^tau z1^2
    gram: sp.Matrix  # int phi_i phi_j
    moments: sp.Matrix  # int phi_i


@lru_cache(maxsize=1)
def section5() -> Section5:
    a4, a5 = sp.symbols("a4 a5", real=True)
    general = a1 * tau + a2 * tau**2 + a3 * tau**3 + a4 * tau**4 + a5 * tau**5
    # Boundary conditions (28): u(1) = 0 and z1(1) = int_0^1 u = 0 fix a4 and a5.
    sol = sp.solve([general.subs(tau, 1), sp.integrate(general, (tau, 0, 1))], [a4, a5], dict=True)[0]
    u = sp.expand(general.subs(sol))
    z1 = sp.expand(sp.integrate(u.subs(tau, sigma), (sigma, 0, tau)))
    phis = [sp.expand(sp.diff(z1, ai)) for ai in (a1, a2, a3)]
    xi1 = sp.integrate(z1, (tau, 0, 1))
    z1_sq = sp.expand(z1**2)
    int_sq = sp.Poly(sp.integrate(z1_sq, (tau, 0, 1)), a1, a2, a3)
    inner = sp.integrate(z1_sq.subs(tau, sigma), (sigma, 0, tau))
    double = sp.Poly(-sp.integrate(inner, (tau, 0, 1)), a1, a2, a3)
    b = tuple(sp.Rational(int_sq.coeff_monomial(m)) for m in MONOMIALS)
    c = tuple(sp.Rational(double.coeff_monomial(m)) for m in MONOMIALS)
    gram = sp.Matrix(3, 3, lambda i, j: sp.integrate(phis[i] * phis[j], (tau, 0, 1)))
    moments = sp.Matrix([sp.integrate(p, (tau, 0, 1)) for p in phis])
    return Section5(u, z1, xi1, b, c, gram, moments)


def printed_b() -> tuple[sp.Rational, ...]:
    return tuple(sum((sp.Rational(t) for t in terms.split()), sp.Integer(0)) for terms in PRINTED_B_TERMS)


def printed_c() -> tuple[sp.Rational, ...]:
    return tuple(sum((sp.Rational(t) for t in terms.split()), sp.Integer(0)) for terms in PRINTED_C_TERMS)


@dataclass(frozen=True)
class CoefficientRow:
    name: str
    printed: Fraction
    derived: Fraction
    agrees: bool
    note: str


def coefficient_table() -> list[CoefficientRow]:
    """The Appendix's b and c vs the exact expansion of (37) and (38)."""
    s = section5()
    rows = []
    for prefix, printed, derived in (("b", printed_b(), s.b), ("c", printed_c(), s.c)):
        for i, (p, d) in enumerate(zip(printed, derived, strict=True)):
            note = ""
            if p != d and p == -d:
                note = "opposite sign (D printed without the minus of z4 = -int z3)"
            rows.append(CoefficientRow(f"{prefix}{i + 1}", Fraction(str(p)), Fraction(str(d)), p == d, note))
    return rows


@lru_cache(maxsize=1)
def derived_p_coefficients() -> tuple[tuple[sp.Expr, ...], tuple[sp.Expr, ...]]:
    """p11..p16 and p21..p26 from substituting (42) into (37) and into 2 H c20 x (41), exactly."""
    s = section5()
    a2_sol = sp.solve(sp.Eq(s.xi1, (1 - eta1) * e1), a2)[0]  # Eq. (42)
    psi1 = (1 + H * c20) / (2 * H**2 * s20 * c20)
    psi2 = 1 / (2 * H**2 * s20 * c20)
    psi3 = 1 / (2 * H * c20)
    quad_b = sum(bi * m for bi, m in zip(s.b, MONOMIALS, strict=True))
    quad_c = sum(ci * m for ci, m in zip(s.c, MONOMIALS, strict=True))
    eq43 = sp.Poly(sp.expand(quad_b.subs(a2, a2_sol)), a1, a3)
    # (41): D = psi2 (1 - eta2) e2 + psi1 xi1 with D = psi3 quad_c and xi1 = (1 - eta1) e1; divide by psi3.
    eq44 = sp.Poly(
        sp.expand(quad_c.subs(a2, a2_sol) - (psi2 / psi3) * (1 - eta2) * e2 - (psi1 / psi3) * (1 - eta1) * e1), a1, a3
    )
    order = (a1**2, a3**2, a1 * a3, a1, a3, sp.Integer(1))
    return (
        tuple(sp.simplify(eq43.coeff_monomial(m)) for m in order),
        tuple(sp.simplify(eq44.coeff_monomial(m)) for m in order),
    )


@dataclass(frozen=True)
class Infeasibility:
    """(37) and (40) together: ``int z1^2 = 0`` and ``int z1 = (1 - eta1) e1``."""

    gram_eigenvalues: tuple[float, ...]
    gram_positive_definite: bool
    minimum_factor: sp.Rational  # min int z1^2 subject to int z1 = r is minimum_factor * r^2
    cauchy_schwarz_factor: int  # the bound int z1^2 >= (int z1)^2 on [0, 1]


@lru_cache(maxsize=1)
def infeasibility() -> Infeasibility:
    """Exact minimum of the Gram form under the linear constraint: ``r^2 / (m^T G^{-1} m)``."""
    s = section5()
    eig = sorted(float(v) for v in np.linalg.eigvalsh(np.array(s.gram, dtype=np.float64)))
    factor = sp.nsimplify(1 / (s.moments.T * s.gram.inv() * s.moments)[0, 0])
    return Infeasibility(tuple(eig), all(v > 0 for v in eig) and s.gram.det() > 0, sp.Rational(factor), 1)


def numerical_minimum(rhs: float, n_quadrature: int = 2001) -> tuple[float, np.ndarray]:
    """``min int_0^1 z1^2`` subject to (40) ``int z1 = rhs``, by quadrature and a KKT solve (no sympy)."""
    t = np.linspace(0.0, 1.0, n_quadrature)
    phis = np.stack(
        [0.5 * t**2 - 2 * t**5 + 1.5 * t**6, t**3 / 3 - t**5 + 2 / 3 * t**6, 0.25 * t**4 - 0.5 * t**5 + 0.25 * t**6]
    )
    w = np.full(t.size, 1.0 / (t.size - 1))
    w[0] = w[-1] = 0.5 / (t.size - 1)
    gram = (phis * w) @ phis.T
    moments = phis @ w
    kkt = np.block([[2 * gram, moments[:, None]], [moments[None, :], np.zeros((1, 1))]])
    solution = np.linalg.solve(kkt, np.concatenate([np.zeros(3), [rhs]]))
    a = solution[:3]
    return float(a @ gram @ a), a
