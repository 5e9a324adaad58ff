"""Section 4: the generic nilpotent approximation applied to system (14)."""

from __future__ import annotations

import math

import pytest

sp = pytest.importorskip("sympy", reason='the symbolic analysis needs the "analysis" extra (sympy)')

from underactuated2r.analysis import nilpotent
from underactuated2r.analysis.symbolic import H_SYMBOL, STATE_SYMBOLS, reduced_fields


def test_growth_vector_weights_and_A_match_the_paper() -> None:
    approx = nilpotent.system14_approximation()
    assert approx.growth_vector == (1, 2, 3, 4)
    assert approx.weights == (1, 2, 3, 4)
    assert sp.simplify(approx.A - nilpotent.paper_A()) == sp.zeros(4, 4)
    assert approx.corrections == (0, 0, 0, 0)


def test_greedy_basis_gives_the_same_approximation() -> None:
    greedy = nilpotent.system14_approximation(0.5, 1.5, use_paper_basis=False)
    paper = nilpotent.system14_approximation(0.5, 1.5)
    for a, b in zip(greedy.principal_parts, paper.principal_parts, strict=True):
        assert sp.simplify(a - b) == sp.zeros(4, 1)


def test_privileged_coordinates_have_orders_equal_to_weights() -> None:
    approx = nilpotent.system14_approximation()
    f, g = reduced_fields()
    point = (0, nilpotent.THETA20, 0, 0)
    numeric = {nilpotent.THETA20: 0.5, H_SYMBOL: 1.5}
    orders = [nilpotent.nonholonomic_order(z, [f, g], STATE_SYMBOLS, point, 5, numeric) for z in approx.z_of_x]
    assert orders == [1, 2, 3, 4]


def test_principal_part_of_g_has_the_term_eq27_drops() -> None:
    f_hat, g_hat = nilpotent.system14_approximation().principal_parts
    paper_f, paper_g = nilpotent.paper_eq27()
    z2 = nilpotent.Z_SYMBOLS[1]
    H, c = H_SYMBOL, sp.cos(nilpotent.THETA20)
    assert sp.simplify(f_hat - paper_f) == sp.zeros(4, 1)
    assert sp.simplify(g_hat[2] - (-(1 + H * c) * z2 / (2 * H * c))) == 0
    assert paper_g[2] == 0


def test_epsilon_ratio_tends_to_one_only_for_the_corrected_model() -> None:
    rows = nilpotent.epsilon_check(0.5, 1.5, epsilons=(1e-1, 1e-3))
    assert abs(rows[-1].ratio_ours - 1) < 1e-3
    assert abs(rows[-1].ratio_ours - 1) < abs(rows[0].ratio_ours - 1)
    assert rows[-1].ratio_paper < 0  # wrong sign


def test_approximation_is_nilpotent_of_order_4_and_accessible() -> None:
    result = nilpotent.nilpotency_of(nilpotent.system14_approximation().principal_parts, max_length=5)
    assert result.max_nonzero_length == 4
    assert result.nonzero_per_length[5] == 0
    assert result.rank_at_origin == 4


@pytest.mark.parametrize("theta20", [0.0, math.pi / 2, -math.pi])
def test_singular_point_is_rejected(theta20: float) -> None:
    with pytest.raises(ValueError, match="theta20 must stay off the singular set"):
        nilpotent.system14_approximation(theta20, 1.5)


def test_nonpositive_H_is_rejected() -> None:
    with pytest.raises(ValueError, match="H must be"):
        nilpotent.system14_approximation(0.5, 0.0)
