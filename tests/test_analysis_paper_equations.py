"""Section 5: the symbolic derivation, the Appendix comparison and the infeasibility of (37) with (40)."""

from __future__ import annotations

from fractions import Fraction

import pytest

sp = pytest.importorskip("sympy", reason='the symbolic analysis needs the "analysis" extra (sympy)')

from underactuated2r.analysis import paper_equations as pe
from underactuated2r.analysis import report
from underactuated2r.control import paper_scheme


def test_eq33_from_boundary_conditions() -> None:
    s = pe.section5()
    expected = (
        pe.a1 * pe.tau
        + pe.a2 * pe.tau**2
        + pe.a3 * pe.tau**3
        - (10 * pe.a1 + 5 * pe.a2 + sp.Rational(5, 2) * pe.a3) * pe.tau**4
        + (9 * pe.a1 + 4 * pe.a2 + sp.Rational(3, 2) * pe.a3) * pe.tau**5
    )
    assert sp.expand(s.u - expected) == 0
    assert sp.expand(s.xi1 - (pe.a1 / 21 + pe.a2 / 84 + pe.a3 / 420)) == 0


def test_sympy_and_controller_derivations_agree() -> None:
    s = pe.section5()
    assert tuple(Fraction(str(v)) for v in s.b) == paper_scheme.DERIVED.b
    assert tuple(Fraction(str(v)) for v in s.c) == paper_scheme.DERIVED.c
    assert tuple(Fraction(str(v)) for v in pe.printed_b()) == paper_scheme.PRINTED.b


def test_appendix_discrepancies() -> None:
    rows = {r.name: r for r in pe.coefficient_table()}
    assert rows["b1"].agrees and rows["b1"].derived == Fraction(29, 8580)
    assert rows["b4"].printed == Fraction(15343, 51480) and rows["b4"].derived == Fraction(269, 154440)
    assert not rows["b2"].agrees
    assert rows["c1"].printed == -rows["c1"].derived


def test_derived_p_coefficients_match_the_controller() -> None:
    p1_sym, p2_sym = pe.derived_p_coefficients()
    values = {pe.e1: 0.4, pe.e2: -0.2, pe.eta1: 0.5, pe.eta2: 0.5, pe.H: 1.5, pe.c20: sp.cos(0.8), pe.s20: sp.sin(0.8)}
    p1, p2 = paper_scheme.p_coefficients(paper_scheme.DERIVED, 0.4, -0.2, (0.5, 0.5), 1.5, 0.8)
    assert [float(sp.N(v.subs(values))) for v in p1_sym] == pytest.approx(list(p1), rel=1e-12, abs=1e-15)
    assert [float(sp.N(v.subs(values))) for v in p2_sym] == pytest.approx(list(p2), rel=1e-12, abs=1e-15)


def test_infeasibility_symbolic_and_numeric() -> None:
    inf = pe.infeasibility()
    assert inf.gram_positive_definite
    assert inf.minimum_factor == sp.Rational(350, 297) and inf.minimum_factor >= 1
    for e1 in (0.5, -0.1, 1e-3):
        rhs = 0.5 * e1
        value, _ = pe.numerical_minimum(rhs)
        assert value > 0
        assert value >= rhs**2 * (1 - 1e-6)
        assert value == pytest.approx(float(inf.minimum_factor) * rhs**2, rel=1e-5)
    zero, _ = pe.numerical_minimum(0.0)
    assert zero == pytest.approx(0.0, abs=1e-18)


def test_report_cli(capsys: pytest.CaptureFixture[str]) -> None:
    assert report.main(["--theta2", "0.5", "--H", "-1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "H must be" in err
    assert report.main(["--theta2", "abc"]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_report_contains_every_section() -> None:
    text = report.format_report(0.5, 1.5)
    for heading in ("Eq. (11)", "3.1", "3.2", "3.3", "3.4", "3.5", "## 4", "## 5"):
        assert heading in text
    singular = report.format_report(float(sp.pi / 2), 1.5)
    assert "not available" in singular
