"""``underactuated2r analyze``: every Section 3-5 property at one equilibrium, as a readable report.

Run as ``python -m underactuated2r.analysis.report --theta2 0.5 --H 1.5``.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence

import numpy as np
import sympy as sp

from underactuated2r.analysis import nilpotent, paper_equations, properties

__all__ = [
    "CONVENTION",
    "format_report",
    "main",
]

CONVENTION = "[X, Y] = (dY/dx) X - (dX/dx) Y"


def _yes(flag: bool) -> str:
    return "yes" if flag else "NO"


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def _section3(theta2: float, H: float) -> list[str]:
    out: list[str] = []
    rows = properties.compare_eq11()
    bad = [r for r in rows if not r.agrees]
    out += ["## Eq. (11): Lie brackets g0..g5", f"Bracket convention: {CONVENTION}."]
    out.append(f"Entries compared: {len(rows)}; agreeing with the printed expressions: {len(rows) - len(bad)}.")
    out += [f"  DIFFERS {r.name} entry {r.entry}: printed {r.printed}, computed {r.computed}" for r in bad]
    x_star = properties.equilibrium(theta2)
    for name, word in properties.EQ11_WORDS.items():
        out.append(
            f"  {name} = {properties.format_word(word, ('f', 'g'))} at x* = {np.round(properties.bracket_value(word, x_star, H), 6).tolist()}"
        )

    lin = properties.linearisation(theta2, H)
    out += ["", "## 3.1 Linearisation at the equilibrium"]
    out.append(f"A = {lin.A.tolist()}; B = {np.round(lin.B, 6).tolist()}")
    out.append(
        f"Kalman rank: ours {lin.controllability_rank}, paper 1 (with A = 0 and B = [0 0 1 -(1+H)]). "
        f"Paper's A = 0: {_yes(not np.any(lin.A))}. Conclusion 'not controllable': agrees "
        f"{_yes(lin.controllability_rank < 4)}."
    )

    out += ["", "## 3.2 Relative degree and zero dynamics"]
    for y in (properties.theta1, properties.theta2):
        rd = properties.relative_degree(y)
        out.append(
            f"y = {y}: relative degree {rd.relative_degree}, L_g L_f^(r-1) y = {rd.decoupling}, L_f^r y = {rd.lie_derivatives[-1]}"
        )
    out.append(
        "  paper (7): L_f^2 y = H sin(theta2) dtheta1^2, L_g L_f y = 1 + H cos(theta2): both signs flipped; (8) unaffected."
    )
    pair = properties.output_pair_analysis()
    out.append(
        f"y = (theta1, theta2): relative degrees {pair.relative_degrees}, decoupling matrix {pair.decoupling_matrix} "
        f"of rank {pair.decoupling_rank} < 2 outputs: vector relative degree exists: {_yes(pair.vector_relative_degree_exists)}"
    )
    feedback, _ = properties.zero_dynamics_theta2_output()
    out.append(f"Zero dynamics for y = theta2 (Eq. 9): ddtheta1 = {feedback}")
    params = nilpotent.arm_with_H(H)
    if 1 + H * math.cos(theta2) != 0 and math.sin(theta2) != 0:
        h_star = H * math.sin(theta2) / (1 + H * math.cos(theta2))
        for dq in (0.3, -0.3):
            escape = -1 / (dq * h_star) if dq * h_star < 0 else math.inf
            t_end = min(2.0, 0.5 * escape)
            chk = properties.check_eq10_by_integration(params, theta2, dq, t_end)
            out.append(
                f"  Eq. (10) vs integration, dtheta1(0) = {dq}: max |theta1 - (10)| = {chk.max_theta1_error:.2e} rad over "
                f"{chk.t_end:.2f} s, theta2 drift {chk.max_theta2_drift:.2e} rad; finite escape time "
                f"{'none' if chk.escape_time is None else _fmt(chk.escape_time) + ' s'}"
            )

    out += ["", "## 3.3 Accessibility and STLC"]
    gv = properties.growth_vector(x_star, H)
    out.append(
        f"Growth vector at x*: {gv}; rank of the paper's basis [g1 g2 g4 g5]: {properties.paper_basis_rank(theta2, H)}"
    )
    grid = properties.accessibility_grid(H, [0.0, math.pi / 8, math.pi / 4, 3 * math.pi / 8, math.pi / 2, math.pi])
    for row in grid:
        out.append(
            f"  theta2 = {row.theta2:.4f}: basis rank {row.paper_basis_rank}, rank L^4 {row.rank_length_4}, "
            f"rank L^6 {row.rank_length_6}, growth {row.growth_vector}"
        )
    out.append(
        "  paper: rank drops on theta2 = k pi/2 -> agrees for L^4 (yes); but LARC is recovered at length 6 there."
    )
    if properties.distance_to_singular_set(theta2) > 1e-6:
        bad_test = properties.sussmann_bad_bracket_test(theta2, H)
        out.append(
            f"Sussmann: {bad_test.bad_word} has (delta0, delta1) = ({bad_test.delta0}, {bad_test.delta1}), bad: "
            f"{_yes(bad_test.is_bad)}; neutralised by lower-degree good brackets for some theta in [0,1]: "
            f"{'yes' if bad_test.neutralised_for_some_theta else 'no'} (theta -> (rank good, rank with bad) = {bad_test.per_theta})"
        )
        nc = properties.stlc_necessary_condition(theta2, H)
        out.append(
            f"Necessary condition: dim span{{ad_f^k g (x*)}} = {nc.dim_ad_f_span} (paper: 2); [g,[f,g]](x*) in it: "
            f"{'yes' if nc.g4_in_span else 'no'} -> not STLC: {_yes(nc.stlc_excluded)}"
        )

    ruled = properties.ruled_manifold_check()
    out += ["", "## 3.4 Flatness"]
    out.append(f"F(x, p) = 0 after eliminating u: {list(ruled.equations)}")
    out.append(
        f"Ruled manifold (some a != 0 with F(x, p + lambda a) = 0 for all lambda): {'yes' if ruled.is_ruled else 'no'}, "
        f"along {list(ruled.ruling_directions)}: the criterion cannot exclude flatness (the paper says it does)."
    )
    out.append(f"Paper's Eq. (12) (u-term dropped) ruled: {'yes' if ruled.paper_equations_ruled else 'no'}.")
    out.append(
        f"span{{g, ad_f g}} involutive: {'yes' if ruled.distribution_D1_involutive else 'no'} -> static feedback "
        f"linearisable: {'yes' if ruled.static_feedback_linearisable else 'no'} -> (single input) not flat: "
        f"{_yes(not ruled.static_feedback_linearisable)}"
    )

    nil = properties.nilpotency_check(6)
    out += ["", "## 3.5 Nilpotency"]
    out.append(
        f"Non-vanishing brackets per length (up to 6): {nil.nonzero_brackets_per_length} -> not nilpotent of order <= 5"
    )
    out.append(
        f"g3 = 0 away from rest on: {list(nil.g3_zero_set)}; paper's 'g3 = 0 iff dtheta = 0' holds: {_yes(nil.paper_claim_g3_zero_iff_rest)}"
    )
    return out


def _section4(theta2: float, H: float) -> list[str]:
    out = ["", "## 4 Nilpotent approximation at x0 = (0, theta20, 0, 0)"]
    try:
        nilpotent.validate_regular_point(theta2, H)
    except ValueError as exc:
        return [*out, f"not available: {exc}"]
    approx = nilpotent.system14_approximation(theta2, H)
    sym = nilpotent.system14_approximation()
    out.append(
        f"Growth vector {approx.growth_vector} (paper (1, 2, 3, 4)); weights {approx.weights} (paper (1, 2, 3, 4))"
    )
    out.append(f"Basis: {nilpotent.word_names(approx.basis_words)}")
    diff = sp.simplify(sym.A - nilpotent.paper_A())
    out.append(f"A (symbolic) = {sym.A.tolist()}; equals the paper's A: {_yes(diff == sp.zeros(4, 4))}")
    out.append(f"Privileged-coordinate corrections z - y: {list(approx.corrections)} (paper: all zero)")
    f_hat, g_hat = sym.principal_parts
    pf, pg = nilpotent.paper_eq27()
    out.append(f"ours  g0_hat = {list(f_hat)}, g1_hat = {list(g_hat)}")
    out.append(f"paper g0_hat = {list(pf)}, g1_hat = {list(pg)}")
    out.append(
        f"g0_hat agrees: {_yes(sp.simplify(f_hat - pf) == sp.zeros(4, 1))}; "
        f"g1_hat agrees: {_yes(sp.simplify(g_hat - pg) == sp.zeros(4, 1))} (missing order -1 term "
        f"{sp.simplify(g_hat[2] - pg[2])} d/dz3)"
    )
    out.append("epsilon check (true z3(1) / model z3(1), input eps * Eq. (33) with a = (1, 1, 1)):")
    for row in nilpotent.epsilon_check(theta2, H):
        out.append(
            f"  eps = {row.epsilon:.0e}: true {row.true_z3:.4e}, ours {row.ours_z3:.4e} (ratio {row.ratio_ours:.5f}), "
            f"paper {row.paper_z3:.4e} (ratio {row.ratio_paper:.5f})"
        )
    for label, fields in (("ours", (f_hat, g_hat)), ("paper (27)", (pf, pg))):
        nil = nilpotent.nilpotency_of(fields)
        out.append(
            f"{label}: longest non-vanishing bracket length {nil.max_nonzero_length} (nilpotent of order 4: "
            f"{_yes(nil.max_nonzero_length == 4)}), rank at z = 0: {nil.rank_at_origin} (accessible: {_yes(nil.rank_at_origin == 4)})"
        )
    printed = nilpotent.paper_eq27_brackets()
    computed = nilpotent.brackets_of((pf, pg), list(nilpotent.PAPER_BRACKET_WORDS.values()))
    for (name, p), c in zip(printed.items(), computed, strict=True):
        ok = sp.simplify(p - c) == sp.zeros(4, 1)
        out.append(f"  bracket of (27) {name}: printed {list(p)}, computed {list(c)}: agrees {_yes(ok)}")
    return out


def _section5(theta2: float, H: float) -> list[str]:
    out = ["", "## 5 Steering equations"]
    out.append("Coefficient | printed | derived | agrees | derived - printed")
    for r in paper_equations.coefficient_table():
        out.append(f"  {r.name} | {r.printed} | {r.derived} | {_yes(r.agrees)} | {r.derived - r.printed} {r.note}")
    inf = paper_equations.infeasibility()
    out.append(
        f"Gram matrix of (phi1, phi2, phi3) positive definite: {_yes(inf.gram_positive_definite)} "
        f"(eigenvalues {[f'{v:.3g}' for v in inf.gram_eigenvalues]})"
    )
    out.append(
        f"min int z1^2 subject to (40) int z1 = r is exactly ({inf.minimum_factor}) r^2 = "
        f"{float(inf.minimum_factor):.6f} r^2 >= r^2 (Cauchy-Schwarz): (37) and (40) are incompatible for e1 != 0"
    )
    for e1 in (0.5, 0.1, 0.01):
        value, _ = paper_equations.numerical_minimum(0.5 * e1)
        out.append(f"  numerically, eta1 = 0.5, e1 = {e1}: min int z1^2 = {value:.6g} (CS bound {(0.5 * e1) ** 2:.6g})")
    del theta2, H
    return out


def format_report(theta2: float, H: float) -> str:
    """Every Section 3-5 property at the equilibrium ``(0, theta2, 0, 0)`` for the given ``H``."""
    H = properties.validate_H(H)
    theta2 = properties.validate_theta2(theta2)
    lines = [f"# Seed-paper analysis at theta2* = {theta2} rad, H = {H}", ""]
    lines += _section3(theta2, H)
    lines += _section4(theta2, H)
    lines += _section5(theta2, H)
    return "\n".join(lines) + "\n"


class _OneLineError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise _OneLineError(message)


def main(argv: Sequence[str] | None = None) -> int:
    parser = _Parser(prog="underactuated2r analyze", description=__doc__)
    parser.add_argument("--theta2", type=float, default=0.5, help="equilibrium theta2* (rad)")
    parser.add_argument("--H", type=float, default=1.5, help="H = m2 l1 lc2 / (I2 + m2 lc2^2), > 0")
    try:
        args = parser.parse_args(list(argv) if argv is not None else None)
        text = format_report(args.theta2, args.H)
    except (_OneLineError, ValueError) as exc:
        print(f"underactuated2r analyze: error: {exc}", file=sys.stderr)
        return 2
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
