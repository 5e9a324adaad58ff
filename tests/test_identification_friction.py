"""The friction fit of ``HEstimator``: used where the friction explains the cycle, ignored where it only fits error."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from underactuated2r import ENV_ID, SteeringExpert
from underactuated2r.control.identification import HEstimator, integral_regressors
from underactuated2r.control.planner import CyclePlanner, PlannerConfig, basis_matrix, default_library
from underactuated2r.evaluation import evaluate_policy
from underactuated2r.model import ArmParameters, rollout_acceleration_polynomial_zoh
from underactuated2r.tasks import random_suite

PARAMS = ArmParameters()
D = PARAMS.coefficients()[2]
# A development task (seed < 10_000) on which, under the mismatch below, an ungated fit finds friction.
TASK = random_suite(4, 404)[2]
CYCLES = [((0.0, 0.5), (0.5, 0.8)), ((0.3, -0.9), (-0.2, -0.4)), ((1.0, 2.0), (1.4, 1.2))]


@pytest.fixture(scope="module")
def plans() -> list[tuple[np.ndarray, object]]:
    """Three time-objective plans on the nominal model, as the expert's first cycles make them."""
    planner = CyclePlanner(PARAMS, 0.01, 5.0, config=PlannerConfig(), library=default_library(PARAMS.H))
    out = []
    for x0, target in CYCLES:
        start = np.array([*x0, 0.0, 0.0])
        plan = planner.plan(start, np.array(target))
        assert plan.success
        out.append((start, plan))
    return out


def _measured(plant: ArmParameters, start: np.ndarray, plan) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The plan's input on ``plant``, integrated as the env does (8 substeps)."""
    coefficients = plan.coefficients @ basis_matrix(plan.coefficients.size) / plan.period**2
    states, _ = rollout_acceleration_polynomial_zoh(plant, start, coefficients, plan.period, 0.01, 8)
    return states


def _plain_residual(states: np.ndarray) -> float:
    """Independently: the residual norm of the least-squares fit ``y = -H g`` (the model has no friction)."""
    y, g = integral_regressors(states, 0.01)
    return float(np.linalg.norm(y - g * (g @ y) / (g @ g)))


def _residual_ratio(states: np.ndarray, plan) -> float:  # type: ignore[no-untyped-def]
    """Measured residual over the plan's own, which is the quadrature error of the integral form only."""
    return _plain_residual(states) / _plain_residual(plan.states)


def _identify(plant: ArmParameters, plans, **kwargs) -> tuple[HEstimator, list[float]]:  # type: ignore[no-untyped-def]
    est = HEstimator(PARAMS.H, friction=True, coulomb_velocity=PARAMS.coulomb_velocity, **kwargs)
    ratios = []
    for start, plan in plans:
        states = _measured(plant, start, plan)
        ratios.append(_residual_ratio(states, plan))
        est.update(states, 0.01, plan.states, PARAMS.H, (0.0, 0.0))
    return est, ratios


def test_open_loop_mismatch_cycles_are_not_significant(plans) -> None:  # type: ignore[no-untyped-def]
    plant = PARAMS.scaled(m2=1.08, l1=0.93, lc2=1.05, I2=0.95)  # no friction at all
    est, ratios = _identify(plant, plans)
    assert max(ratios) < est.friction_significance  # the mismatch leaves the passive equation exact
    assert est.friction_estimate == (0.0, 0.0)
    assert est.estimate == pytest.approx(plant.H, rel=1e-3)


def _episode(plant: ArmParameters, significance: float | None) -> tuple[SteeringExpert, float]:
    """One episode of the expert (nominal model) on ``plant``; ``significance`` None keeps the default gate."""
    expert = SteeringExpert(params=PARAMS, horizon_steps=1000)
    if significance is not None:
        expert.estimator.friction_significance = significance
    env = gym.make(ENV_ID, params=plant)
    record = evaluate_policy(lambda _: expert, [TASK], env_factory=lambda i, t: env).records[0]
    return expert, record.metrics.final_error


def test_a_mass_mismatch_without_friction_fits_no_friction_in_closed_loop() -> None:
    plant = PARAMS.scaled(m2=1.08, l1=0.93, lc2=1.05, I2=0.95)
    gated, gated_error = _episode(plant, None)
    assert gated.estimator.friction_estimate == (0.0, 0.0)
    assert gated.estimator.estimate == pytest.approx(plant.H, rel=1e-3)
    # Without the significance test the same episode fits a friction the plant does not have (the test can fail),
    # and its plans, which carry it, land farther off.
    ungated, ungated_error = _episode(plant, 1.0 + 1e-9)
    assert max(ungated.estimator.friction_estimate) > 5e-4
    assert gated_error < ungated_error


def test_bearing_friction_passes_the_significance_test_in_closed_loop() -> None:
    plant = PARAMS.replace(b2=1e-3, coulomb2=1e-3)  # the rig's bearing friction
    gated, _ = _episode(plant, None)
    ungated, _ = _episode(plant, 1.0 + 1e-9)
    beta, gamma = gated.estimator.friction_estimate
    assert beta == pytest.approx(ungated.estimator.friction_estimate[0], rel=0.1)
    assert beta == pytest.approx(1e-3 / D, rel=0.25) and gamma > 0.0


def test_a_cycle_whose_friction_is_not_significant_counts_for_H_only(plans) -> None:  # type: ignore[no-untyped-def]
    start, plan = plans[0]
    est = HEstimator(PARAMS.H, friction=True, coulomb_velocity=PARAMS.coulomb_velocity)
    est.update(_measured(PARAMS.scaled(m2=1.08), start, plan), 0.01, plan.states, PARAMS.H, (0.0, 0.0))
    assert not est.friction_counted and est.friction_estimate == (0.0, 0.0)
    assert est.last_fault == ""  # a frictionless plant is no fault
    assert est.estimate == pytest.approx(PARAMS.scaled(m2=1.08).H, rel=1e-3)


@pytest.mark.parametrize("value", [1.0, 0.5, float("nan"), float("inf")])
def test_bad_friction_significance_names_the_field(value: float) -> None:
    with pytest.raises(ValueError, match="friction_significance"):
        HEstimator(PARAMS.H, friction=True, friction_significance=value)
