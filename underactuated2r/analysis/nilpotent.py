"""Nilpotent approximation of a control system at a point, following the seed paper's construction.

A generic implementation of the paper's steps 1-7 for driftless systems
``dx/dt = sum_i X_i(x) u_i``; the drift system (3) enters as system (14) with
``X_0 = f`` (``u_0 = 1``) and ``X_1 = g``:

1. growth vector ``(n_1, ..., n_r)`` and weights ``w_j`` at ``x0``;
2. an adapted basis ``gamma_1..gamma_n`` of brackets and the accessible matrix ``A``;
3. local coordinates ``y = A^{-1} (x - x0)``;
4. privileged coordinates by the recursion (17)-(18);
5. the fields expressed in privileged coordinates;
6. the homogeneous parts of weighted order -1 of each field (assigning ``z_j`` weight
   ``w_j`` and ``d/dz_j`` weight ``-w_j``);
7. the approximate system made of those principal parts.

Everything after the rank decisions is symbolic, so the approximation can be built at an
equilibrium with symbolic ``theta20`` and ``H``; ranks are decided at ``numeric_values``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

from underactuated2r import model
from underactuated2r._validate import finite, positive
from underactuated2r.analysis.lie import (
    BracketCache,
    BracketWord,
    enumerate_words,
    format_word,
    lie_derivative,
    word_length,
)
from underactuated2r.analysis.properties import numerical_rank
from underactuated2r.analysis.symbolic import H_SYMBOL, STATE_SYMBOLS, reduced_fields
from underactuated2r.control.planner import paper_family_coefficients

__all__ = [
    "PAPER_BASIS",
    "PAPER_BRACKET_WORDS",
    "NilpotencyOfApproximation",
    "NilpotentApproximation",
    "brackets_of",
    "epsilon_check",
    "nilpotency_of",
    "nilpotent_approximation",
    "nonholonomic_order",
    "paper_A",
    "paper_eq27",
    "paper_eq27_brackets",
    "system14_approximation",
    "validate_regular_point",
]

THETA20 = sp.Symbol("theta20", real=True)
Z_SYMBOLS = sp.symbols("z1:5", real=True)
EPSILON = sp.Symbol("epsilon", positive=True)


@dataclass(frozen=True)
class NilpotentApproximation:
    growth_vector: tuple[int, ...]
    weights: tuple[int, ...]
    basis_words: tuple[BracketWord, ...]
    A: sp.Matrix
    y_of_x: sp.Matrix  # local coordinates as functions of x
    z_of_x: sp.Matrix  # privileged coordinates as functions of x
    corrections: tuple[sp.Expr, ...]  # z_j - y_j, as polynomials in y
    fields_in_z: tuple[sp.Matrix, ...]  # the original fields written in z (exact)
    principal_parts: tuple[sp.Matrix, ...]  # order -1 parts: the nilpotent approximation
    z_symbols: tuple[sp.Symbol, ...]


def _evaluate(expr: sp.Expr, values: Mapping[sp.Symbol, float]) -> float:
    return float(sp.N(expr.subs(values)))


def _select_basis(
    cache: BracketCache, n: int, n_fields: int, at_point: Callable[[sp.Matrix], np.ndarray], max_length: int
) -> tuple[tuple[int, ...], list[BracketWord]]:
    """Greedy adapted basis: for s = 1, 2, ..., add brackets of length s that raise the rank at x0."""
    growth: list[int] = []
    chosen: list[BracketWord] = []
    values: list[np.ndarray] = []
    all_values: list[np.ndarray] = []
    for length in range(1, max_length + 1):
        for word in (w for w in enumerate_words(n_fields, max_length) if word_length(w) == length):
            v = at_point(cache(word))
            all_values.append(v)
            if numerical_rank([*values, v]) > len(values):
                values.append(v)
                chosen.append(word)
        growth.append(numerical_rank(all_values))
        if growth[-1] == n:
            return tuple(growth), chosen
    raise ValueError(f"the system is not accessible at x0 with brackets of length <= {max_length}: growth {growth}")


def nilpotent_approximation(
    fields: Sequence[sp.Matrix],
    coordinates: Sequence[sp.Symbol],
    point: Sequence[sp.Expr],
    numeric_values: Mapping[sp.Symbol, float] | None = None,
    basis_words: Sequence[BracketWord] | None = None,
    max_length: int = 6,
    z_symbols: Sequence[sp.Symbol] | None = None,
) -> NilpotentApproximation:
    """Steps 1-7 for the fields ``X_i`` at ``x0 = point`` (sympy expressions, possibly symbolic).

    Args:
        numeric_values: values of the symbols left in ``point`` and the fields, used only
            to decide ranks (growth vector, basis choice, invertibility of A).
        basis_words: the adapted basis to use (words over the field indices); the greedy
            choice is used when omitted. The words must be adapted: lengths non-decreasing
            and spanning ``L^s`` for every s.
    """
    n = len(coordinates)
    coords = list(coordinates)
    zs = tuple(z_symbols) if z_symbols is not None else sp.symbols(f"z1:{n + 1}", real=True)
    numeric = dict(numeric_values or {})
    x0_subs = dict(zip(coords, point, strict=True))
    cache = BracketCache(list(fields), coords)

    def at_point(field: sp.Matrix) -> np.ndarray:
        return np.array([_evaluate(e.subs(x0_subs), numeric) for e in field], dtype=np.float64)

    # Step 1 and 2: growth vector, weights, adapted basis.
    words_all = enumerate_words(len(fields), max_length)
    growth_list: list[int] = []
    values: list[np.ndarray] = []
    for length in range(1, max_length + 1):
        values.extend(at_point(cache(w)) for w in words_all if word_length(w) == length)
        growth_list.append(numerical_rank(values))
        if growth_list[-1] == n:
            break
    growth = tuple(growth_list)
    if growth[-1] != n:
        raise ValueError(f"x0 is a point where the rank drops: growth {growth} never reaches n = {n}")
    if basis_words is None:
        _, chosen = _select_basis(cache, n, len(fields), at_point, max_length)
    else:
        chosen = list(basis_words)
        if len(chosen) != n or numerical_rank([at_point(cache(w)) for w in chosen]) != n:
            raise ValueError("basis_words must be n brackets whose values at x0 are independent")
    weights = tuple(word_length(w) for w in chosen)
    expected = tuple(sum(1 for w in weights if w <= s) for s in range(1, len(growth) + 1))
    if expected != growth:
        raise ValueError(f"basis_words are not adapted: weights {weights} give {expected}, growth is {growth}")
    gammas = [cache(w) for w in chosen]
    A = sp.Matrix.hstack(*[g.subs(x0_subs) for g in gammas]).applyfunc(sp.simplify)

    # Step 3: y = A^{-1} (x - x0).
    A_inv = A.inv().applyfunc(sp.simplify)
    y_of_x = (A_inv * (sp.Matrix(coords) - sp.Matrix(point))).applyfunc(sp.expand)

    # Step 4: privileged coordinates, z_j = y_j - sum_k h_k(y_1..y_{j-1}) (Bellaïche; Jean 2014, Alg. 2.1).
    ys = sp.symbols(f"y1:{n + 1}", real=True)
    corrections: list[sp.Expr] = []
    z_in_y: list[sp.Expr] = []
    for j in range(n):
        hs: list[sp.Expr] = []
        for k in range(2, weights[j]):
            target = y_of_x[j] - sum(h.subs(dict(zip(ys, y_of_x, strict=True))) for h in hs)
            h_k = sp.Integer(0)
            for alpha in itertools.product(range(k + 1), repeat=j):
                if sum(alpha) != k or sum(a * weights[i] for i, a in enumerate(alpha)) >= weights[j]:
                    continue
                value = target
                # gamma_1^{a1} ... gamma_{j-1}^{a_{j-1}}: the rightmost operator acts first.
                for i in reversed(range(j)):
                    for _ in range(alpha[i]):
                        value = lie_derivative(value, gammas[i], coords)
                coefficient = sp.simplify(value.subs(x0_subs))
                if coefficient != 0:
                    monomial = sp.Mul(*[ys[i] ** a / sp.factorial(a) for i, a in enumerate(alpha)])
                    h_k += coefficient * monomial
            hs.append(sp.expand(h_k))
        corrections.append(sp.expand(-sum(hs, sp.Integer(0))))
        z_in_y.append(ys[j] + corrections[-1])
    z_of_x = sp.Matrix([e.subs(dict(zip(ys, y_of_x, strict=True))) for e in z_in_y]).applyfunc(sp.expand)

    # Step 5: invert z(y) (triangular) and write each field in z: dz/dt = (dz/dx) X(x(z)).
    y_of_z: list[sp.Expr] = []
    for j in range(n):
        y_of_z.append(sp.expand(zs[j] - corrections[j].subs(dict(zip(ys[:j], y_of_z, strict=True)))))
    x_of_z = sp.Matrix(point) + A * sp.Matrix(y_of_z)
    jac = z_of_x.jacobian(sp.Matrix(coords))
    to_z = dict(zip(coords, x_of_z, strict=True))
    fields_in_z = tuple((jac * X).subs(to_z, simultaneous=True).applyfunc(sp.simplify) for X in fields)

    # Step 6: weighted-homogeneous parts of order -1 via z_j -> eps^{w_j} z_j.
    scale = {z: EPSILON ** weights[i] * z for i, z in enumerate(zs)}
    principal = []
    for Z in fields_in_z:
        comps = []
        for j in range(n):
            scaled = Z[j].subs(scale, simultaneous=True)
            order = weights[j] - 1  # z^alpha d/dz_j has order w(alpha) - w_j = -1
            series = sp.series(scaled, EPSILON, 0, order + 1).removeO()
            comps.append(sp.simplify(sp.expand(series).coeff(EPSILON, order)))
        principal.append(sp.Matrix(comps))
    return NilpotentApproximation(
        growth, weights, tuple(chosen), A, y_of_x, z_of_x, tuple(corrections), fields_in_z, tuple(principal), zs
    )


def nonholonomic_order(
    function: sp.Expr,
    fields: Sequence[sp.Matrix],
    coordinates: Sequence[sp.Symbol],
    point: Sequence[sp.Expr],
    max_order: int,
    numeric_values: Mapping[sp.Symbol, float] | None = None,
) -> int | None:
    """Smallest s with some ``X_{i1} ... X_{is} phi (x0) != 0`` (the seed paper's Definition 1)."""
    x0 = dict(zip(coordinates, point, strict=True))
    numeric = dict(numeric_values or {})
    layer = [function]
    if abs(_evaluate(function.subs(x0), numeric)) > 1e-12:
        return 0
    for s in range(1, max_order + 1):
        layer = [lie_derivative(phi, X, coordinates) for phi in layer for X in fields]
        if any(abs(_evaluate(phi.subs(x0), numeric)) > 1e-12 for phi in layer):
            return s
    return None


# --------------------------------------------------------------------------------------
# The 2R arm: system (14) at the equilibrium (theta10, theta20, 0, 0)
# --------------------------------------------------------------------------------------

#: The paper's basis g1, g2, g4, g5 (Section 4, step 2), as words over (f, g).
PAPER_BASIS: tuple[BracketWord, ...] = (1, (0, 1), (1, (0, 1)), (0, (1, (0, 1))))


def validate_regular_point(theta20: float, H: float) -> None:
    positive("H", H)
    finite("theta20 (rad)", theta20)
    r = math.fmod(abs(theta20), math.pi / 2)
    if min(r, math.pi / 2 - r) < 1e-6:
        raise ValueError(
            f"theta20 must stay off the singular set theta2 = k pi/2 (|theta2 - k pi/2| >= 1e-6), got {theta20!r}"
        )


@lru_cache(maxsize=8)
def system14_approximation(
    theta20: float | None = None, H: float | None = None, use_paper_basis: bool = True
) -> NilpotentApproximation:
    """System (14) (X0 = f, X1 = g) at ``x0 = (0, theta20, 0, 0)``.

    With ``theta20 = H = None`` the result is symbolic in ``theta20`` and ``H`` (ranks are
    decided at the generic point theta20 = 0.5, H = 1.5).
    """
    f, g = reduced_fields()
    if theta20 is None or H is None:
        point = (sp.Integer(0), THETA20, sp.Integer(0), sp.Integer(0))
        fields = [f, g]
        numeric = {THETA20: 0.5, H_SYMBOL: 1.5}
    else:
        validate_regular_point(theta20, H)
        point = (sp.Integer(0), sp.Float(theta20), sp.Integer(0), sp.Integer(0))
        fields = [f.subs(H_SYMBOL, H), g.subs(H_SYMBOL, H)]
        numeric = {}
    return nilpotent_approximation(
        fields,
        STATE_SYMBOLS,
        point,
        numeric,
        PAPER_BASIS if use_paper_basis else None,
        max_length=4,
        z_symbols=Z_SYMBOLS,
    )


def paper_A(theta20: sp.Expr = THETA20, H: sp.Expr = H_SYMBOL) -> sp.Matrix:
    """The accessible matrix A printed in Section 4 (at rest, dtheta10 = dtheta20 = 0)."""
    s, c = sp.sin(theta20), sp.cos(theta20)
    return sp.Matrix(
        [
            [0, -1, 0, 0],
            [0, 1 + H * c, 0, 2 * H**2 * s * c],
            [1, 0, 0, 0],
            [-(1 + H * c), 0, -2 * H**2 * s * c, 0],
        ]
    )


def paper_eq27(theta20: sp.Expr = THETA20, H: sp.Expr = H_SYMBOL) -> tuple[sp.Matrix, sp.Matrix]:
    """The paper's nilpotent approximation (27): ``(g0_hat, g1_hat)`` in ``z1..z4``."""
    z1, _, z3, _ = Z_SYMBOLS
    k = 2 * H * sp.cos(theta20)
    return sp.Matrix([0, -z1, z1**2 / k, -z3]), sp.Matrix([1, 0, 0, 0])


def paper_eq27_brackets(theta20: sp.Expr = THETA20, H: sp.Expr = H_SYMBOL) -> dict[str, sp.Matrix]:
    """The Lie products of (27) as printed after Eq. (27)."""
    z1 = Z_SYMBOLS[0]
    hc = H * sp.cos(theta20)
    return {
        "g1": sp.Matrix([1, 0, 0, 0]),
        "[g0, g1]": sp.Matrix([0, 1, z1 / hc, 0]),
        "[g0, [g0, g1]]": sp.Matrix([0, 0, 0, z1 / hc]),
        "[g1, [g0, g1]]": sp.Matrix([0, 0, -1 / hc, 0]),
        "[g0, [g1, [g0, g1]]]": sp.Matrix([0, 0, 0, 1 / hc]),
    }


PAPER_BRACKET_WORDS: dict[str, BracketWord] = {
    "g1": 1,
    "[g0, g1]": (0, 1),
    "[g0, [g0, g1]]": (0, (0, 1)),
    "[g1, [g0, g1]]": (1, (0, 1)),
    "[g0, [g1, [g0, g1]]]": (0, (1, (0, 1))),
}


def brackets_of(fields: Sequence[sp.Matrix], words: Sequence[BracketWord]) -> list[sp.Matrix]:
    cache = BracketCache(list(fields), Z_SYMBOLS)
    return [cache(w) for w in words]


@dataclass(frozen=True)
class NilpotencyOfApproximation:
    max_nonzero_length: int
    nonzero_per_length: dict[int, int]
    rank_at_origin: int


def nilpotency_of(fields: Sequence[sp.Matrix], max_length: int = 6) -> NilpotencyOfApproximation:
    """Brackets of the approximate system: the longest non-vanishing length and the rank at z = 0."""
    cache = BracketCache(list(fields), Z_SYMBOLS)
    counts: dict[int, int] = {}
    origin = dict.fromkeys(Z_SYMBOLS, 0)
    values = []
    for w in enumerate_words(len(fields), max_length):
        field = cache(w)
        nonzero = any(sp.simplify(e) != 0 for e in field)
        counts[word_length(w)] = counts.get(word_length(w), 0) + int(nonzero)
        if nonzero:
            values.append(np.array([float(sp.N(e.subs(origin).subs({THETA20: 0.5, H_SYMBOL: 1.5}))) for e in field]))
    longest = max((k for k, v in counts.items() if v), default=0)
    return NilpotencyOfApproximation(longest, counts, numerical_rank(values))


def word_names(words: Sequence[BracketWord]) -> list[str]:
    return [format_word(w, ("f", "g")) for w in words]


@dataclass(frozen=True)
class EpsilonRow:
    epsilon: float
    true_z3: float
    ours_z3: float
    paper_z3: float

    @property
    def ratio_ours(self) -> float:
        return self.true_z3 / self.ours_z3

    @property
    def ratio_paper(self) -> float:
        return self.true_z3 / self.paper_z3


def arm_with_H(H: float) -> model.ArmParameters:
    """Uniform rods with l2 = 0.3 m and l1 chosen so that ``H = 1.5 l1 / l2`` takes the requested value."""
    return model.ArmParameters.uniform_rods(l1=H * 0.3 / 1.5)


def _integrate_polynomial_system(field: sp.Matrix, control: sp.Matrix, coefficients: np.ndarray) -> np.ndarray:
    drift = sp.lambdify([Z_SYMBOLS], list(field), "numpy")
    gain = sp.lambdify([Z_SYMBOLS], list(control), "numpy")

    def rhs(t: float, z: np.ndarray) -> np.ndarray:
        u = np.polynomial.polynomial.polyval(t, coefficients)
        return np.asarray(drift(z), dtype=float) + np.asarray(gain(z), dtype=float) * u

    sol = solve_ivp(rhs, (0.0, 1.0), np.zeros(4), rtol=1e-12, atol=1e-16, method="DOP853")
    return sol.y[:, -1]


def epsilon_check(
    theta20: float,
    H: float,
    epsilons: Sequence[float] = (1e-1, 1e-2, 1e-3),
    a: tuple[float, float, float] = (1.0, 1.0, 1.0),
    n_steps: int = 4000,
) -> list[EpsilonRow]:
    """True ``z3(1)`` (full PFL model, ``model.integrate_acceleration_polynomial``) vs each approximation.

    The input is ``epsilon`` times the Eq. (33) polynomial with coefficients ``a``, from
    rest at ``(0, theta20, 0, 0)`` over T = 1 s. The correct approximation has ratio -> 1.
    """
    validate_regular_point(theta20, H)
    approx = system14_approximation(theta20, H)
    z_of_x = sp.lambdify([STATE_SYMBOLS], list(approx.z_of_x), "numpy")
    paper_f, paper_g = (m.subs({THETA20: theta20, H_SYMBOL: H}) for m in paper_eq27())
    ours_f, ours_g = approx.principal_parts
    params = arm_with_H(H)
    x0 = np.array([0.0, theta20, 0.0, 0.0])
    rows = []
    for eps in epsilons:
        coefficients = eps * paper_family_coefficients(*a)
        x1 = model.integrate_acceleration_polynomial(params, x0, coefficients, 1.0, n_steps)
        true_z3 = float(np.asarray(z_of_x(x1), dtype=float)[2])
        ours = _integrate_polynomial_system(ours_f, ours_g, coefficients)[2]
        paper = _integrate_polynomial_system(paper_f, paper_g, coefficients)[2]
        rows.append(EpsilonRow(float(eps), true_z3, float(ours), float(paper)))
    return rows
