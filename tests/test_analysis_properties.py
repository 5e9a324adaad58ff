"""Section 3 properties computed by the analysis functions."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("sympy", reason='the symbolic analysis needs the "analysis" extra (sympy)')

from underactuated2r import model
from underactuated2r.analysis import properties


def test_linearisation_rank_is_two_not_one() -> None:
    lin = properties.linearisation(0.5, 1.5)
    assert lin.controllability_rank == 2  # the paper prints 1 with A = 0, but A has the identity velocity block
    assert np.any(lin.A)
    assert lin.B[3] == pytest.approx(-(1 + 1.5 * math.cos(0.5)))


def test_relative_degrees_and_pair_output() -> None:
    assert properties.relative_degree(properties.theta1).relative_degree == 2
    rd2 = properties.relative_degree(properties.theta2)
    assert rd2.relative_degree == 2 and rd2.decoupling == "-H*cos(theta2) - 1"
    pair = properties.output_pair_analysis()
    assert pair.decoupling_rank == 1 and not pair.vector_relative_degree_exists


def test_eq10_closed_form_matches_integration() -> None:
    params = model.ArmParameters()
    growing = properties.check_eq10_by_integration(params, 0.5, 0.3, 2.0)
    assert growing.escape_time is None and growing.max_theta1_error < 1e-3 and growing.max_theta2_drift < 1e-3
    escaping = properties.check_eq10_by_integration(params, 0.5, -0.3, 2.0)
    assert escaping.escape_time == pytest.approx(-1 / (-0.3 * escaping.h_star))
    assert escaping.max_theta1_error < 1e-3


def test_growth_vector_and_rank_drop() -> None:
    assert properties.growth_vector(properties.equilibrium(0.5), 1.5) == (1, 2, 3, 4)
    rows = properties.accessibility_grid(1.5, [0.5, math.pi / 2])
    assert rows[0].rank_length_4 == 4
    assert rows[1].rank_length_4 == 2 and rows[1].paper_basis_rank == 2
    assert rows[1].rank_length_6 == 4  # longer brackets restore the rank: LARC still holds there


@pytest.mark.parametrize("theta2", [0.5, 1.2, -2.0])
def test_sussmann_bad_bracket_not_neutralised(theta2: float) -> None:
    test = properties.sussmann_bad_bracket_test(theta2, 1.5)
    assert test.is_bad and (test.delta0, test.delta1) == (1, 2)
    assert not test.neutralised_for_some_theta
    nc = properties.stlc_necessary_condition(theta2, 1.5)
    assert nc.dim_ad_f_span == 2 and nc.stlc_excluded


def test_ruled_manifold_criterion_and_involutivity() -> None:
    result = properties.ruled_manifold_check()
    assert result.is_ruled  # affine in u: ruled along g, so the criterion proves nothing
    assert not result.paper_equations_ruled
    assert not result.distribution_D1_involutive and not result.static_feedback_linearisable


def test_nilpotency_check() -> None:
    result = properties.nilpotency_check(5)
    assert all(result.nonzero_brackets_per_length[k] > 0 for k in range(1, 6))
    assert not result.paper_claim_g3_zero_iff_rest
    # A claimed zero of g3 away from rest really is one.
    state = (0.0, math.pi / 4, 0.7, -0.7)
    np.testing.assert_allclose(properties.g3_value(state, 1.5), 0.0, atol=1e-12)


def test_bad_inputs_raise_value_error() -> None:
    with pytest.raises(ValueError, match="H"):
        properties.linearisation(0.5, -1.0)
    with pytest.raises(ValueError, match="theta2"):
        properties.sussmann_bad_bracket_test(float("nan"), 1.5)
