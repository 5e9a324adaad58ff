"""Section 3 of the seed paper, each property computed by a function.

Every function works from ``underactuated2r.analysis.symbolic.reduced_fields`` (the
Lagrangian-derived ``f``, ``g``) and the generic bracket routine of
``underactuated2r.analysis.lie``. Numeric integrations call ``underactuated2r.model``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import sympy as sp
from numpy.typing import NDArray

from underactuated2r import model
from underactuated2r._validate import finite, positive
from underactuated2r.analysis.lie import (
    BracketCache,
    BracketWord,
    enumerate_words,
    format_word,
    lie_bracket,
    lie_derivative,
    word_counts,
    word_length,
)
from underactuated2r.analysis.symbolic import H_SYMBOL, STATE_SYMBOLS, reduced_fields

__all__ = [
    "EQ11_WORDS",
    "FIELD_NAMES",
    "AccessibilityRow",
    "BadBracketTest",
    "EntryComparison",
    "Linearisation",
    "NecessaryConditionTest",
    "NilpotencyCheck",
    "PairOutputAnalysis",
    "RelativeDegree",
    "RuledManifoldResult",
    "ZeroDynamicsCheck",
    "accessibility_grid",
    "bracket_cache",
    "bracket_value",
    "check_eq10_by_integration",
    "compare_eq11",
    "distance_to_singular_set",
    "distribution_is_involutive",
    "eq10_theta1",
    "equilibrium",
    "g3_value",
    "growth_vector",
    "linearisation",
    "nilpotency_check",
    "numerical_rank",
    "output_pair_analysis",
    "paper_basis_rank",
    "paper_eq11",
    "relative_degree",
    "ruled_manifold_check",
    "stlc_necessary_condition",
    "sussmann_bad_bracket_test",
    "validate_H",
    "validate_theta2",
    "words_up_to",
    "zero_dynamics_theta2_output",
]

theta1, theta2, dtheta1, dtheta2 = STATE_SYMBOLS
FIELD_NAMES = ("f", "g")

#: The words of the paper's Eq. (11): g0 = f, g1 = g, g2 = [f,g], g3 = [f,[f,g]], g4 = [g,[f,g]], g5 = [f,[g,[f,g]]].
EQ11_WORDS: dict[str, BracketWord] = {
    "g0": 0,
    "g1": 1,
    "g2": (0, 1),
    "g3": (0, (0, 1)),
    "g4": (1, (0, 1)),
    "g5": (0, (1, (0, 1))),
}


def validate_H(H: float) -> float:
    positive("H", H)
    return float(H)


def validate_theta2(theta2_value: float) -> float:
    finite("theta2 (rad)", theta2_value)
    return float(theta2_value)


def distance_to_singular_set(theta2_value: float) -> float:
    """Distance to the nearest ``k pi / 2``, where the paper's accessibility basis degenerates."""
    r = math.fmod(abs(theta2_value), math.pi / 2)
    return min(r, math.pi / 2 - r)


@lru_cache(maxsize=1)
def bracket_cache() -> BracketCache:
    f, g = reduced_fields()
    return BracketCache([f, g], STATE_SYMBOLS)


@lru_cache(maxsize=8)
def words_up_to(max_length: int) -> tuple[BracketWord, ...]:
    return tuple(enumerate_words(2, max_length))


@lru_cache(maxsize=256)
def _numeric_bracket(word: BracketWord) -> Callable[..., NDArray[np.float64]]:
    return sp.lambdify((H_SYMBOL, *STATE_SYMBOLS), list(bracket_cache()(word)), "numpy")


def bracket_value(word: BracketWord, state: Sequence[float], H: float) -> NDArray[np.float64]:
    return np.asarray(_numeric_bracket(word)(H, *state), dtype=np.float64).reshape(4)


def equilibrium(theta2_value: float, theta1_value: float = 0.0) -> tuple[float, float, float, float]:
    return (float(theta1_value), float(theta2_value), 0.0, 0.0)


def numerical_rank(vectors: Sequence[NDArray[np.float64]] | NDArray[np.float64], rtol: float = 1e-9) -> int:
    """Rank by SVD with a tolerance relative to the largest singular value (1 by default scale)."""
    m = np.atleast_2d(np.asarray(vectors, dtype=np.float64))
    if m.size == 0:
        return 0
    s = np.linalg.svd(m, compute_uv=False)
    scale = max(float(s[0]), 1.0)
    return int(np.sum(s > rtol * scale))


# --------------------------------------------------------------------------------------
# Eq. (11): brackets against the printed expressions
# --------------------------------------------------------------------------------------


def paper_eq11() -> dict[str, sp.Matrix]:
    """Eq. (11) exactly as printed."""
    H, s2, c2 = H_SYMBOL, sp.sin(theta2), sp.cos(theta2)
    return {
        "g0": sp.Matrix([dtheta1, dtheta2, 0, -H * s2 * dtheta1**2]),
        "g1": sp.Matrix([0, 0, 1, -(1 + H * c2)]),
        "g2": sp.Matrix([-1, 1 + H * c2, 0, H * (dtheta2 + 2 * dtheta1) * s2]),
        "g3": sp.Matrix(
            [
                0,
                -2 * H * s2 * (dtheta1 + dtheta2),
                0,
                H * c2 * (dtheta1 + dtheta2) ** 2 + H**2 * dtheta1**2 * sp.cos(2 * theta2),
            ]
        ),
        "g4": sp.Matrix([0, 0, 0, -2 * H**2 * s2 * c2]),
        "g5": sp.Matrix([0, 2 * H**2 * s2 * c2, 0, -2 * H**2 * dtheta2 * sp.cos(2 * theta2)]),
    }


@dataclass(frozen=True)
class EntryComparison:
    name: str
    word: str
    entry: int
    printed: str
    computed: str
    agrees: bool


def compare_eq11() -> list[EntryComparison]:
    """Every entry of g0..g5 computed by the generic bracket routine vs the printed one."""
    printed = paper_eq11()
    cache = bracket_cache()
    rows = []
    for name, word in EQ11_WORDS.items():
        computed = cache(word)
        for i in range(4):
            diff = sp.simplify(sp.expand_trig(computed[i] - printed[name][i]))
            rows.append(
                EntryComparison(
                    name, format_word(word, FIELD_NAMES), i + 1, str(printed[name][i]), str(computed[i]), diff == 0
                )
            )
    return rows


# --------------------------------------------------------------------------------------
# 3.1 Linearisation
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Linearisation:
    A: NDArray[np.float64]
    B: NDArray[np.float64]
    controllability_rank: int
    paper_rank: int = 1
    paper_A_is_zero: bool = True


@lru_cache(maxsize=1)
def _jacobian_f() -> sp.Matrix:
    f, _ = reduced_fields()
    return f.jacobian(sp.Matrix(STATE_SYMBOLS))


def linearisation(theta2_value: float, H: float) -> Linearisation:
    """``dx/dt = A dx + B u`` at the equilibrium ``[theta1*, theta2*, 0, 0]`` and its Kalman rank."""
    validate_H(H)
    validate_theta2(theta2_value)
    x_star = equilibrium(theta2_value)
    subs = {H_SYMBOL: H, **dict(zip(STATE_SYMBOLS, x_star, strict=True))}
    A = np.array(_jacobian_f().subs(subs), dtype=np.float64)
    _, g = reduced_fields()
    B = np.array(g.subs(subs), dtype=np.float64).reshape(4)
    kalman = np.column_stack([np.linalg.matrix_power(A, k) @ B for k in range(4)])
    return Linearisation(A, B, numerical_rank(kalman.T))


# --------------------------------------------------------------------------------------
# 3.2 Relative degree and zero dynamics
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RelativeDegree:
    output: str
    relative_degree: int | None
    lie_derivatives: tuple[str, ...]  # L_f^k y for k = 0..r
    decoupling: str  # L_g L_f^{r-1} y


def relative_degree(output: sp.Expr, max_order: int = 4) -> RelativeDegree:
    """Smallest r with ``L_g L_f^{r-1} y`` not identically zero (None if none up to ``max_order``)."""
    f, g = reduced_fields()
    lf = [sp.expand(output)]
    for r in range(1, max_order + 1):
        decoupling = sp.simplify(lie_derivative(lf[-1], g, STATE_SYMBOLS))
        lf.append(sp.simplify(lie_derivative(lf[-1], f, STATE_SYMBOLS)))
        if decoupling != 0:
            return RelativeDegree(str(output), r, tuple(map(str, lf)), str(decoupling))
    return RelativeDegree(str(output), None, tuple(map(str, lf)), "0")


@dataclass(frozen=True)
class PairOutputAnalysis:
    relative_degrees: tuple[int | None, int | None]
    decoupling_matrix: str
    decoupling_rank: int
    vector_relative_degree_exists: bool


def output_pair_analysis() -> PairOutputAnalysis:
    """Output ``y = (theta1, theta2)``: one input, two outputs, so the 2x1 decoupling matrix has rank 1 < 2."""
    r1, r2 = relative_degree(theta1), relative_degree(theta2)
    col = sp.Matrix([sp.sympify(r1.decoupling), sp.sympify(r2.decoupling)])
    rank = col.rank()
    return PairOutputAnalysis((r1.relative_degree, r2.relative_degree), str(list(col)), rank, rank == 2)


def zero_dynamics_theta2_output() -> tuple[sp.Expr, sp.Expr]:
    """Output ``y = theta2``: the feedback (8) that keeps ``ddot y = 0`` and the zero dynamics (9) for ``ddtheta1``."""
    f, g = reduced_fields()
    lf1 = lie_derivative(theta2, f, STATE_SYMBOLS)
    lf2 = sp.simplify(lie_derivative(lf1, f, STATE_SYMBOLS))
    lglf = sp.simplify(lie_derivative(lf1, g, STATE_SYMBOLS))
    feedback = sp.simplify(-lf2 / lglf)
    return feedback, feedback  # with y = dy = 0 the input is ddtheta1 itself: (8) and (9) coincide


def eq10_theta1(t: NDArray[np.float64] | float, theta1_0: float, dtheta1_0: float, theta2_value: float, H: float):
    """The closed form (10): ``theta1(t) = theta1(0) + log(1 + dtheta1(0) H* t) / H*``."""
    h_star = H * math.sin(theta2_value) / (1 + H * math.cos(theta2_value))
    return theta1_0 + np.log1p(dtheta1_0 * h_star * np.asarray(t)) / h_star


@dataclass(frozen=True)
class ZeroDynamicsCheck:
    max_theta1_error: float
    max_theta2_drift: float
    max_dtheta2: float
    t_end: float
    h_star: float
    escape_time: float | None


def check_eq10_by_integration(
    params: model.ArmParameters,
    theta2_value: float,
    dtheta1_0: float,
    t_end: float,
    dt: float = 1e-3,
    theta1_0: float = 0.0,
) -> ZeroDynamicsCheck:
    """Integrate the full model under the zero-dynamics feedback (8) and compare theta1 with (10).

    The torque is ``model.torque_for_acceleration(params, x, u(x))`` with u from (8), and
    the plant is stepped with ``model.step`` (RK4), so the check exercises the numeric model.
    """
    H = params.H
    if not (1 + H * math.cos(theta2_value)) != 0:
        raise ValueError("theta2 must satisfy 1 + H cos(theta2) != 0 for the output y = theta2")
    feedback, _ = zero_dynamics_theta2_output()
    u_of_x = sp.lambdify((H_SYMBOL, *STATE_SYMBOLS), feedback, "math")
    h_star = H * math.sin(theta2_value) / (1 + H * math.cos(theta2_value))
    escape = -1.0 / (dtheta1_0 * h_star) if dtheta1_0 * h_star < 0 else None
    if escape is not None and t_end >= escape:
        raise ValueError(f"t_end must be < the finite escape time {escape:.6g} s of Eq. (10)")
    x = np.array([theta1_0, theta2_value, dtheta1_0, 0.0])
    n = round(t_end / dt)
    err1 = drift2 = speed2 = 0.0
    # Torque is held over a step while u(x) changes; sub-stepping keeps that error small.
    for k in range(n):
        tau = model.torque_for_acceleration(params, x, u_of_x(H, *x))
        x = model.step(params, x, tau, dt, substeps=1)
        t = (k + 1) * dt
        err1 = max(err1, abs(x[0] - float(eq10_theta1(t, theta1_0, dtheta1_0, theta2_value, H))))
        drift2 = max(drift2, abs(x[1] - theta2_value))
        speed2 = max(speed2, abs(x[3]))
    return ZeroDynamicsCheck(err1, drift2, speed2, n * dt, h_star, escape)


# --------------------------------------------------------------------------------------
# 3.3 Accessibility, Sussmann's conditions
# --------------------------------------------------------------------------------------


def growth_vector(state: Sequence[float], H: float, max_length: int = 6) -> tuple[int, ...]:
    """``(dim L^1, ..., dim L^r)`` at ``state`` for the fields (f, g) of system (14), stopping at full rank."""
    dims: list[int] = []
    values: list[NDArray[np.float64]] = []
    for length in range(1, max_length + 1):
        values.extend(bracket_value(w, state, H) for w in words_up_to(max_length) if word_length(w) == length)
        dims.append(numerical_rank(values))
        if dims[-1] == 4:
            break
    return tuple(dims)


def paper_basis_rank(theta2_value: float, H: float) -> int:
    """Rank of the paper's basis ``[g1, g2, g4, g5]`` at the equilibrium (the matrix A of Section 4)."""
    x_star = equilibrium(theta2_value)
    return numerical_rank([bracket_value(EQ11_WORDS[k], x_star, H) for k in ("g1", "g2", "g4", "g5")])


@dataclass(frozen=True)
class AccessibilityRow:
    theta2: float
    paper_basis_rank: int
    rank_length_4: int
    rank_length_6: int
    growth_vector: tuple[int, ...]


def accessibility_grid(H: float, theta2_values: Sequence[float], max_length: int = 6) -> list[AccessibilityRow]:
    """LARC over equilibria: rank of the paper's basis, of ``L^4`` and of ``L^max_length``."""
    validate_H(H)
    rows = []
    for th in theta2_values:
        x_star = equilibrium(validate_theta2(th))
        gv = growth_vector(x_star, H, max_length)
        rank4 = gv[min(3, len(gv) - 1)]
        rows.append(AccessibilityRow(float(th), paper_basis_rank(th, H), rank4, gv[-1], gv))
    return rows


@dataclass(frozen=True)
class BadBracketTest:
    """Sussmann's sufficient condition, tested for ``[g, [f, g]]`` at one equilibrium."""

    bad_word: str
    delta0: int
    delta1: int
    is_bad: bool
    neutralised_for_some_theta: bool
    per_theta: dict[float, tuple[int, int]] = field(default_factory=dict)  # theta -> (rank of good, rank with bad)


def sussmann_bad_bracket_test(
    theta2_value: float, H: float, max_length: int = 5, thetas: Sequence[float] = (0.0, 0.25, 0.5, 0.75, 1.0)
) -> BadBracketTest:
    """Is ``[g, [f, g]]`` bad (delta^0 odd, delta^1 even) and is it in the span of good brackets of lower theta-degree?

    Sussmann's theorem (1987) asks that every bad bracket B be a combination of good
    brackets of smaller degree ``theta delta^0 + delta^1`` for some theta in [0, 1]. The
    test evaluates all brackets up to ``max_length`` at the equilibrium.
    """
    validate_H(H)
    x_star = equilibrium(validate_theta2(theta2_value))
    bad: BracketWord = (1, (0, 1))
    d0, d1 = word_counts(bad, 2)
    is_bad = d0 % 2 == 1 and d1 % 2 == 0
    bad_value = bracket_value(bad, x_star, H)
    per_theta = {}
    neutralised = False
    for th in thetas:
        bad_degree = th * d0 + d1
        good = []
        for w in words_up_to(max_length):
            w0, w1 = word_counts(w, 2)
            is_good = not (w0 % 2 == 1 and w1 % 2 == 0)
            if is_good and th * w0 + w1 < bad_degree - 1e-12:
                good.append(bracket_value(w, x_star, H))
        rank_good = numerical_rank(good) if good else 0
        rank_with = numerical_rank([*good, bad_value])
        per_theta[float(th)] = (rank_good, rank_with)
        neutralised = neutralised or rank_with == rank_good
    return BadBracketTest(format_word(bad, FIELD_NAMES), d0, d1, is_bad, neutralised, per_theta)


@dataclass(frozen=True)
class NecessaryConditionTest:
    """Single-input necessary condition for STLC: ``[g, [f, g]](x*)`` must lie in ``span{ad_f^k g (x*)}``."""

    dim_ad_f_span: int
    g4_in_span: bool
    stlc_excluded: bool


def stlc_necessary_condition(theta2_value: float, H: float, max_k: int = 4) -> NecessaryConditionTest:
    validate_H(H)
    x_star = equilibrium(validate_theta2(theta2_value))
    ad: list[BracketWord] = [1]
    for _ in range(max_k):
        ad.append((0, ad[-1]))
    span = [bracket_value(w, x_star, H) for w in ad]
    dim = numerical_rank(span)
    g4 = bracket_value((1, (0, 1)), x_star, H)
    inside = numerical_rank([*span, g4]) == dim
    return NecessaryConditionTest(dim, inside, not inside)


# --------------------------------------------------------------------------------------
# 3.4 Flatness
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RuledManifoldResult:
    equations: tuple[str, ...]
    ruling_directions: tuple[str, ...]
    is_ruled: bool
    paper_equations_ruled: bool
    distribution_D1_involutive: bool
    static_feedback_linearisable: bool


def ruled_manifold_check() -> RuledManifoldResult:
    """The ruled-manifold criterion on ``F(x, p) = 0`` obtained by eliminating u from Eq. (3).

    Because (3) is affine in u, F is affine in p and every fibre contains the line of
    direction ``g(x)``: the criterion is satisfied and cannot prove non-flatness. The
    paper's Eq. (12) drops the u-term of the passive row; we also check that version.
    Non-flatness is then settled by the single-input theorem (flat iff static feedback
    linearisable) through the involutivity of ``span{g, ad_f g}``.
    """
    f, g = reduced_fields()
    p = sp.symbols("p1:5", real=True)
    a = sp.symbols("a1:5", real=True)
    lam = sp.Symbol("lambda", real=True)
    u = sp.Symbol("u", real=True)
    rhs = f + g * u
    u_solution = sp.solve(sp.Eq(p[2], rhs[2]), u)[0]  # the actuated row gives u = p3
    F = [sp.simplify(p[i] - rhs[i].subs(u, u_solution)) for i in (0, 1, 3)]
    ruled_eqs = []
    for Fi in F:
        shifted = sp.expand(Fi.subs({p[i]: p[i] + lam * a[i] for i in range(4)}, simultaneous=True) - Fi)
        ruled_eqs.extend(sp.Poly(shifted, lam).coeffs())
    solution = sp.solve(ruled_eqs, a, dict=True)
    directions = []
    for sol in solution:
        vec = sp.Matrix([sol.get(ai, ai) for ai in a])
        if any(sp.simplify(v) != 0 for v in vec):
            directions.append(str(list(vec)))
    # The paper's (12): q = dtheta2, dq = -H sin(theta2) dtheta1^2, in unknowns (dtheta2, dq, dtheta1) shifted by lambda a.
    q, dq = sp.symbols("q dq", real=True)
    paper_F = [q - dtheta2, dq + H_SYMBOL * sp.sin(theta2) * dtheta1**2]
    shift = {dtheta2: dtheta2 + lam * a[0], dq: dq + lam * a[1], dtheta1: dtheta1 + lam * a[2]}
    paper_eqs = []
    for Fi in paper_F:
        paper_eqs.extend(sp.Poly(sp.expand(Fi.subs(shift, simultaneous=True) - Fi), lam).coeffs())
    paper_solutions = sp.solve(paper_eqs, a[:3], dict=True)
    paper_ruled = any(any(sp.simplify(s.get(ai, ai)) != 0 for ai in a[:3]) for s in paper_solutions)
    involutive = distribution_is_involutive([g, lie_bracket(f, g, STATE_SYMBOLS)])
    return RuledManifoldResult(
        tuple(str(e) for e in F), tuple(directions), bool(directions), paper_ruled, involutive, involutive
    )


def distribution_is_involutive(fields: Sequence[sp.Matrix]) -> bool:
    """``[X_i, X_j]`` in ``span{X}`` at generic points (checked symbolically by the rank of the augmented matrix)."""
    base = sp.Matrix.hstack(*fields)
    r = base.rank(simplify=True)
    for i in range(len(fields)):
        for j in range(i + 1, len(fields)):
            bracket = lie_bracket(fields[i], fields[j], STATE_SYMBOLS)
            if sp.Matrix.hstack(base, bracket).rank(simplify=True) > r:
                return False
    return True


# --------------------------------------------------------------------------------------
# 3.5 Nilpotency
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class NilpotencyCheck:
    nonzero_brackets_per_length: dict[int, int]
    is_nilpotent_up_to: bool  # True iff every bracket of the top tested length vanishes identically
    g3_zero_set: tuple[str, ...]
    paper_claim_g3_zero_iff_rest: bool


def nilpotency_check(max_length: int = 6) -> NilpotencyCheck:
    """Count the brackets of each length that do not vanish identically, and solve ``g3 = 0``.

    A nilpotent system of order k has every bracket of length > k identically zero.
    The paper's argument also claims ``g3 = [f, [f, g]] = 0`` iff ``dtheta1 = dtheta2 = 0``;
    the zero set is computed here on ``theta2`` in one period.
    """
    cache = bracket_cache()
    counts: dict[int, int] = {}
    for w in words_up_to(max_length):
        counts[word_length(w)] = counts.get(word_length(w), 0) + int(any(sp.simplify(e) != 0 for e in cache(w)))
    g3 = cache(EQ11_WORDS["g3"])
    zero_set = sp.solve([g3[1], g3[3]], [dtheta2, theta2], dict=True)
    # Keep the real branches: with dtheta1 != 0 they are zeros of g3 away from rest.
    real_branches = [sol for sol in zero_set if not any(v.has(sp.I) for v in sol.values())]
    described = tuple(", ".join(f"{k} = {sp.simplify(v)}" for k, v in sol.items()) for sol in real_branches)
    claim = not real_branches
    return NilpotencyCheck(counts, counts.get(max_length, 0) == 0, described, claim)


def g3_value(state: Sequence[float], H: float) -> NDArray[np.float64]:
    return bracket_value(EQ11_WORDS["g3"], state, H)
