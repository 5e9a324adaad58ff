"""The paper's scheme as a controller: determinism, detection of unsolvable cycles, interface."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import underactuated2r
from underactuated2r.control import paper_scheme
from underactuated2r.control.paper_scheme import (
    DERIVED,
    PRINTED,
    PaperCyclePlan,
    PaperSchemeController,
    no_real_solution_certificate,
    p_coefficients,
    plan_cycle,
)
from underactuated2r.control.planner import paper_family_coefficients
from underactuated2r.evaluation import evaluate_policy
from underactuated2r.tasks import paper_cases


def test_a_solved_plan_commands_the_paper_family_with_its_coefficients() -> None:
    period = 2.0
    plan = plan_cycle(PRINTED, 0.5, -0.3, 0.8, 1.5, period=period)
    assert plan.status == "solved" and isinstance(plan, PaperCyclePlan)
    poly = np.polynomial.Polynomial(plan.polynomial)
    # Eq. (33): u(0) = u(1) = 0 (28), zero mean, and a1, a2, a3 are the s, s^2, s^3 coefficients.
    assert poly(0.0) == 0.0 and poly(1.0) == pytest.approx(0.0, abs=1e-12)
    assert poly.integ()(1.0) == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(plan.polynomial[1:4], plan.a, rtol=1e-15)
    # For T = 2 the T = 1 coefficients are divided by T^2.
    unit = plan_cycle(PRINTED, 0.5, -0.3, 0.8, 1.5, period=1.0)
    np.testing.assert_allclose(np.asarray(plan.a) * period**2, unit.a, rtol=1e-12)


def test_the_old_names_still_import_with_a_deprecation_warning() -> None:
    with pytest.warns(DeprecationWarning, match="paper_family_coefficients"):
        assert paper_scheme.input_polynomial is paper_family_coefficients
    with pytest.warns(DeprecationWarning, match="PaperCyclePlan"):
        assert paper_scheme.CyclePlan is PaperCyclePlan


def test_printed_plan_solves_43_44() -> None:
    plan = plan_cycle(PRINTED, 0.5, -0.3, 0.8, 1.5)
    assert plan.status == "solved"
    p1, p2 = p_coefficients(PRINTED, 0.5, -0.3, (0.5, 0.5), 1.5, 0.8)
    a1, a3 = plan.a[0], plan.a[2]
    for p in (p1, p2):
        assert p[0] * a1**2 + p[1] * a3**2 + p[2] * a1 * a3 + p[3] * a1 + p[4] * a3 + p[5] == pytest.approx(0, abs=1e-8)
    # Eq. (40): int z1 = (1 - eta1) e1 holds with a2 from (42).
    assert plan.a[0] / 21 + plan.a[1] / 84 + plan.a[2] / 420 == pytest.approx(0.25, rel=1e-10)


@pytest.mark.parametrize("e1", [0.5, -0.2, 1e-3])
def test_derived_plan_is_proved_unsolvable(e1: float) -> None:
    plan = plan_cycle(DERIVED, e1, 0.3, 0.8, 1.5)
    assert plan.status == "no_real_solution"
    assert plan.certificate is not None and plan.certificate.equation == 43
    # The minimum of (43) is int z1^2 at its optimum: at least the Cauchy-Schwarz bound ((1 - eta1) e1)^2.
    assert plan.certificate.extremum >= plan.cauchy_schwarz_bound * (1 - 1e-9) > 0
    assert np.all(plan.polynomial == 0)


def test_printed_quadratics_are_not_definite() -> None:
    p1, p2 = p_coefficients(PRINTED, 0.5, -0.3, (0.5, 0.5), 1.5, 0.8)
    assert no_real_solution_certificate(p1, p2) is None


def _episode(coefficients: str, steps: int = 300) -> tuple[np.ndarray, dict]:
    env = gym.make(underactuated2r.ENV_ID)
    ctrl = PaperSchemeController.from_env(env, coefficients=coefficients)
    obs, _ = env.reset(options=paper_cases()[0].options())
    actions = []
    for k in range(steps):
        action, _ = ctrl.predict(obs, episode_start=np.array([k == 0]))
        actions.append(action[0])
        obs, *_ = env.step(action)
    env.close()
    return np.array(actions), ctrl.diagnostics


def test_printed_controller_is_deterministic() -> None:
    a, diag_a = _episode("printed")
    b, diag_b = _episode("printed")
    np.testing.assert_array_equal(a, b)
    assert diag_a["cycles"][1]["a1"] == diag_b["cycles"][1]["a1"]
    assert diag_a["status_counts"] == {"solved": 3}
    assert np.all(np.isfinite(a)) and np.any(a != 0)


def test_derived_controller_holds_still_and_reports() -> None:
    actions, diag = _episode("derived", steps=150)
    assert diag["status_counts"] == {"no_real_solution": 2}
    assert all(not c["converged"] and c["certificate_equation"] == 43 for c in diag["cycles"])
    np.testing.assert_allclose(actions, 0.0, atol=1e-7)  # at rest, u = 0 needs zero torque


def test_printed_scheme_moves_theta1_towards_target_on_paper_case() -> None:
    result = evaluate_policy(lambda env: PaperSchemeController.from_env(env), paper_cases()[:1], max_steps=400)
    cycles = result.records[0].diagnostics["cycles"]
    e1 = [abs(c["e1"]) for c in cycles]
    assert e1[-1] < 0.2 * e1[0]  # theta1 contracts roughly like eta1^k


def test_constructor_validation() -> None:
    params = underactuated2r.ArmParameters()
    with pytest.raises(ValueError, match="period"):
        PaperSchemeController(params, 0.01, 2.0, period=0.015)
    with pytest.raises(ValueError, match="eta"):
        PaperSchemeController(params, 0.01, 2.0, eta=(0.5, 1.0))
    with pytest.raises(ValueError, match="coefficients"):
        PaperSchemeController(params, 0.01, 2.0, coefficients="other")  # type: ignore[arg-type]


def test_singular_target_holds_still() -> None:
    plan = plan_cycle(PRINTED, 0.3, 0.3, np.pi / 2, 1.5)
    assert plan.status == "singular_point" and np.all(plan.polynomial == 0)
