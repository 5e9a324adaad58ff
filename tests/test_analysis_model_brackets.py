"""The Lagrangian-derived symbolic model and the Lie brackets against the numeric model and Eq. (11)."""

from __future__ import annotations

import math

import numpy as np
import pytest

sp = pytest.importorskip("sympy", reason='the symbolic analysis needs the "analysis" extra (sympy)')

from underactuated2r import model
from underactuated2r.analysis import properties
from underactuated2r.analysis.lie import lie_bracket
from underactuated2r.analysis.symbolic import (
    PHYSICAL_SYMBOLS,
    STATE_SYMBOLS,
    affine_fields_from_lagrangian,
    lagrangian_model,
    reduced_fields,
)

ARMS = [
    model.ArmParameters(),
    model.ArmParameters(m1=0.8, m2=0.3, l1=0.4, l2=0.25, lc1=0.1, lc2=0.2, I1=0.004, I2=0.002),
]


def _subs(params: model.ArmParameters, state: np.ndarray) -> dict:
    values = {PHYSICAL_SYMBOLS[k]: getattr(params, k) for k in PHYSICAL_SYMBOLS}
    values.update(dict(zip(STATE_SYMBOLS, state, strict=True)))
    return values


@pytest.mark.parametrize("params", ARMS)
def test_lagrangian_model_matches_numeric_model(params: model.ArmParameters) -> None:
    rng = np.random.default_rng(0)
    lm = lagrangian_model()
    f, g = affine_fields_from_lagrangian()
    for state in rng.uniform(-3, 3, size=(5, 4)):
        values = _subs(params, state)
        mass = np.array(lm.mass_matrix.subs(values), dtype=float)
        bias = np.array(lm.bias.subs(values), dtype=float).ravel()
        np.testing.assert_allclose(mass, model.mass_matrix(params, state[1]), rtol=1e-12)
        np.testing.assert_allclose(bias, model.bias_forces(params, state), rtol=1e-12, atol=1e-14)
        f_num, g_num = model.affine_fields(params, state)
        np.testing.assert_allclose(np.array(f.subs(values), dtype=float).ravel(), f_num, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(np.array(g.subs(values), dtype=float).ravel(), g_num, rtol=1e-12)
        assert float(lm.H.subs(values)) == pytest.approx(params.H, rel=1e-14)


def test_kinetic_energy_matches_numeric_model() -> None:
    params, state = ARMS[1], np.array([0.3, -1.1, 0.7, -0.4])
    value = float(lagrangian_model().kinetic_energy.subs(_subs(params, state)))
    assert value == pytest.approx(float(model.kinetic_energy(params, state)), rel=1e-12)


def test_reduced_fields_depend_only_on_H() -> None:
    f, g = reduced_fields()
    assert (f.free_symbols | g.free_symbols) - set(STATE_SYMBOLS) == {sp.Symbol("H", positive=True)}


def test_bracket_convention_gives_the_printed_f_g() -> None:
    f, g = reduced_fields()
    H, th2, dq1, dq2 = sp.Symbol("H", positive=True), STATE_SYMBOLS[1], STATE_SYMBOLS[2], STATE_SYMBOLS[3]
    expected = sp.Matrix([-1, 1 + H * sp.cos(th2), 0, H * (dq2 + 2 * dq1) * sp.sin(th2)])
    assert sp.simplify(lie_bracket(f, g, STATE_SYMBOLS) - expected) == sp.zeros(4, 1)
    # The other convention flips the sign, so this check would catch a swapped implementation.
    assert sp.simplify(lie_bracket(g, f, STATE_SYMBOLS) + expected) == sp.zeros(4, 1)


def test_eq11_entries_agree_with_the_paper() -> None:
    rows = properties.compare_eq11()
    assert len(rows) == 24
    assert [r for r in rows if not r.agrees] == []


def test_brackets_match_finite_differences_of_the_numeric_fields() -> None:
    """[f, g] from sympy vs a finite-difference bracket of model.affine_fields."""
    params = ARMS[0]
    state = np.array([0.2, 0.7, 0.4, -0.3])

    def f_num(x: np.ndarray) -> np.ndarray:
        return model.affine_fields(params, x)[0]

    def g_num(x: np.ndarray) -> np.ndarray:
        return model.affine_fields(params, x)[1]

    def jac(fun, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
        return np.column_stack([(fun(x + h * e) - fun(x - h * e)) / (2 * h) for e in np.eye(4)])

    fd = jac(g_num, state) @ f_num(state) - jac(f_num, state) @ g_num(state)
    np.testing.assert_allclose(properties.bracket_value((0, 1), state, params.H), fd, atol=1e-7)


def test_rank_of_paper_basis_vanishes_only_on_singular_set() -> None:
    for th in (0.3, 1.0, 2.0, -0.7):
        assert properties.paper_basis_rank(th, 1.5) == 4
    for th in (0.0, math.pi / 2, math.pi, -math.pi / 2):
        assert properties.paper_basis_rank(th, 1.5) == 2
