"""The expert's time objective: exact period scaling, least-peak selection, the shortest period that fits."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from underactuated2r import SteeringExpert
from underactuated2r.control.planner import (
    CyclePlanner,
    PlannerConfig,
    PlanningWork,
    basis_matrix,
    default_library,
    library_cache_key,
    normalised_peak,
    run_to_end,
    select_plan,
)
from underactuated2r.evaluation import evaluate_policy
from underactuated2r.metrics import POS_TOL, VEL_TOL
from underactuated2r.model import ArmParameters, rollout_acceleration_polynomial_zoh
from underactuated2r.tasks import random_suite

PARAMS = ArmParameters()
X0 = np.array([0.2, 1.1, 0.0, 0.0])
TARGET = np.array([0.7, 0.8])


@pytest.fixture(scope="module")
def library():  # type: ignore[no-untyped-def]
    return default_library(PARAMS.H)


def _rollout(params: ArmParameters, a: np.ndarray, period: float, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """The plan ``a`` (normalised coefficients) at ``period``, ``steps`` held-torque steps per cycle."""
    coefficients = a @ basis_matrix(a.size) / period**2
    return rollout_acceleration_polynomial_zoh(params, X0, coefficients, period, period / steps, 8)


@pytest.mark.parametrize("periods", [(1.0, 0.5), (0.8, 1.7)])
def test_period_scaling_is_exact_without_friction(periods: tuple[float, float]) -> None:
    rng = np.random.default_rng(3)
    a = rng.normal(size=8) * 40.0  # any normalised plan: the scaling is a property of the dynamics
    (s1, t1), (s2, t2) = (_rollout(PARAMS, a, T, 60) for T in periods)
    ratio = (periods[1] / periods[0]) ** 2
    # Torques scale as 1 / T^2, and the path in normalised time s = t / T is the same.
    np.testing.assert_allclose(t1, t2 * ratio, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(s1[:, :2], s2[:, :2], rtol=0.0, atol=1e-11)
    np.testing.assert_allclose(s1[:, 2:] * periods[0], s2[:, 2:] * periods[1], rtol=0.0, atol=1e-10)


def test_friction_breaks_the_scaling() -> None:
    # The check above can fail: passive-joint friction is not homogeneous in time.
    rng = np.random.default_rng(3)
    a = rng.normal(size=8) * 40.0
    rough = PARAMS.replace(b2=0.02, coulomb2=0.01)
    (s1, t1), (s2, t2) = (_rollout(rough, a, T, 60) for T in (1.0, 0.5))
    assert np.max(np.abs(s1[:, :2] - s2[:, :2])) > 1e-4
    assert np.max(np.abs(t1 - 0.25 * t2)) > 1e-4


def test_selection_picks_the_least_peak_candidate() -> None:
    rng = np.random.default_rng(7)
    s = np.linspace(0.0, 1.0, 50)
    # Candidates built independently: smooth profiles of known peaks; the flattest one has the most effort.
    flat = 2.0 * np.sin(np.pi * s) ** 0.2
    spiky = 3.0 * np.exp(-(((s - 0.5) / 0.05) ** 2))
    others = [rng.uniform(2.5, 4.0) * np.sin(np.pi * k * s) for k in (1, 2, 3)]
    torques = np.vstack([spiky, *others, flat])
    peaks = np.max(np.abs(torques), axis=1)
    efforts = np.sum(torques**2, axis=1)
    assert int(np.argmin(peaks)) == 4 and int(np.argmin(efforts)) == 0  # the two objectives disagree
    assert select_plan("time", torques, 0.7, 0.01, 4.5) == 4
    assert select_plan("effort", torques, 0.7, 0.01, 4.5) == 0
    # Effort only among the rows within the limit; time ranks by the peak itself.
    assert select_plan("effort", torques, 0.7, 0.01, 2.5) == 4
    assert select_plan("effort", torques, 0.7, 0.01, 1.0) is None
    np.testing.assert_allclose(normalised_peak(torques, 0.7), peaks * 0.49)


def test_the_time_plan_runs_at_the_shortest_period_that_fits(library) -> None:  # type: ignore[no-untyped-def]
    limit = 0.95 * 5.0  # the time objective's documented margin
    assert PlannerConfig().time_torque_margin == 0.95
    fast = CyclePlanner(PARAMS, 0.01, 5.0, library=library).plan(X0, TARGET)
    slow = CyclePlanner(PARAMS, 0.01, 5.0, config=PlannerConfig(objective="effort"), library=library).plan(X0, TARGET)
    assert fast.success and slow.success
    steps = fast.period / 0.01
    assert abs(steps - round(steps)) < 1e-9  # whole control steps
    assert fast.peak_torque <= limit + 1e-9
    # One step shorter, the same plan scaled (torques ~ 1 / T^2) would be over the margin.
    assert fast.peak_torque * (fast.period / (fast.period - 0.01)) ** 2 > limit
    # The time objective spends its own margin, beyond the effort objective's 0.9 x the limit.
    assert fast.peak_torque > 0.9 * 5.0
    assert fast.period < slow.period and slow.period == pytest.approx(1.0)
    assert normalised_peak(fast.torques, fast.period)[0] <= normalised_peak(slow.torques, slow.period)[0]
    # Re-executed independently at the env's integration, the plan lands at the target.
    coefficients = fast.coefficients @ basis_matrix(8) / fast.period**2
    states, torques = rollout_acceleration_polynomial_zoh(PARAMS, X0, coefficients, fast.period, 0.01, 8)
    assert np.max(np.abs(states[-1, :2] - TARGET)) < 1e-6 and np.max(np.abs(states[-1, 2:])) < 1e-5
    assert np.max(np.abs(torques)) <= limit + 1e-3


@pytest.mark.parametrize("index", [7, 10, 32])
def test_a_period_rounded_up_is_tried_a_step_shorter(library, index: int) -> None:  # type: ignore[no-untyped-def]
    # Development tasks on which the period from the scaled peak, rounded up to whole steps, was a step
    # longer than needed: the plan solved again a step shorter still fits the margin.
    task = random_suite(40, 2000)[index]
    state, target = np.asarray(task.initial_state, dtype=float), np.asarray(task.target, dtype=float)
    planner = CyclePlanner(PARAMS, 0.01, 5.0, library=library)
    plan = planner.plan(state, target)
    assert plan.success
    limit = 0.95 * 5.0
    # The plan solved again from its own coefficients a step shorter is over the margin.
    shorter = run_to_end(
        planner._converge(PARAMS, state, plan.goal, plan.coefficients[None], plan.period - 0.01, PlanningWork())
    )
    assert shorter[0].shape[0] == 1 and np.max(np.abs(shorter[3][0])) > limit
    # Independently re-executed at the env's integration: it lands at the target inside the limit.
    coefficients = plan.coefficients @ basis_matrix(8) / plan.period**2
    states, torques = rollout_acceleration_polynomial_zoh(PARAMS, state, coefficients, plan.period, 0.01, 8)
    assert np.max(np.abs(states[-1, :2] - target)) < 1e-6 and np.max(np.abs(states[-1, 2:])) < 1e-5
    assert np.max(np.abs(torques)) <= limit + 1e-3


def test_with_friction_the_period_is_re_solved_and_checked(library) -> None:  # type: ignore[no-untyped-def]
    rough = PARAMS.replace(b2=0.01, coulomb2=0.005)
    plan = CyclePlanner(rough, 0.01, 5.0, library=library).plan(X0, TARGET)
    assert plan.success and plan.peak_torque <= 0.95 * 5.0 + 1e-9
    coefficients = plan.coefficients @ basis_matrix(8) / plan.period**2
    states, _ = rollout_acceleration_polynomial_zoh(rough, X0, coefficients, plan.period, 0.01, 4)
    assert np.max(np.abs(states[-1, :2] - TARGET)) < 1e-6


def test_a_smaller_time_margin_gives_a_longer_period_in_the_ratio_of_the_square_root(library) -> None:  # type: ignore[no-untyped-def]
    # The margin sets the period: T ~ sqrt(normalised peak / (margin x limit)), up to whole control steps.
    plans = {
        margin: CyclePlanner(PARAMS, 0.01, 5.0, config=PlannerConfig(time_torque_margin=margin), library=library).plan(
            X0, TARGET
        )
        for margin in (0.95, 0.6)
    }
    assert all(plan.success for plan in plans.values())
    for margin, plan in plans.items():
        assert plan.peak_torque <= margin * 5.0 + 1e-9
    expected = plans[0.95].period * np.sqrt(0.95 / 0.6)
    assert abs(plans[0.6].period - expected) <= 0.03


def test_a_per_plan_minimax_budget_is_the_config_s(library) -> None:  # type: ignore[no-untyped-def]
    # A plan made ahead of its cycle asks for fewer descent iterations: the same plan as a config with that many.
    planner = CyclePlanner(PARAMS, 0.01, 5.0, library=library, seed=3)
    assert planner.config.minimax_iterations == 60
    override = planner.plan(X0, TARGET, minimax_iterations=20)
    configured = CyclePlanner(
        PARAMS, 0.01, 5.0, config=PlannerConfig(minimax_iterations=20), library=library, seed=3
    ).plan(X0, TARGET)
    assert override.success and configured.success
    np.testing.assert_array_equal(override.coefficients, configured.coefficients)
    assert override.period == configured.period
    # Without the descent the least-peak selection alone needs at least as long a period.
    selected = planner.plan(X0, TARGET, minimax_iterations=0)
    full = planner.plan(X0, TARGET)
    assert selected.success and full.success
    assert normalised_peak(full.torques, full.period)[0] <= normalised_peak(selected.torques, selected.period)[0]
    assert full.period <= selected.period
    with pytest.raises(ValueError, match="minimax_iterations"):
        planner.plan(X0, TARGET, minimax_iterations=-1)


def test_floor_and_ceiling_bound_the_period(library) -> None:  # type: ignore[no-untyped-def]
    floored = CyclePlanner(PARAMS, 0.01, 5.0, config=PlannerConfig(min_period=0.9), library=library).plan(X0, TARGET)
    assert floored.success and floored.period == pytest.approx(0.9)
    weak = CyclePlanner(PARAMS, 0.01, 0.05, config=PlannerConfig(max_period_factor=1.5), library=library)
    assert not weak.plan(X0, TARGET).success  # 0.05 N m would need a period beyond 1.5 s


@pytest.mark.parametrize(
    ("build", "field"),
    [
        (lambda: SteeringExpert(objective="fast"), "objective"),
        (lambda: SteeringExpert(objective=None), "objective"),
        (lambda: SteeringExpert(min_period=0.0), "min_period"),
        (lambda: SteeringExpert(min_period=0.001), "min_period"),
        (lambda: PlannerConfig(objective="speed"), "PlannerConfig.objective"),
        (lambda: PlannerConfig(min_period=-1.0), "PlannerConfig.min_period"),
        (lambda: PlannerConfig(minimax_iterations=-1), "PlannerConfig.minimax_iterations"),
        (lambda: PlannerConfig(time_torque_margin=0.0), "PlannerConfig.time_torque_margin"),
        (lambda: PlannerConfig(time_torque_margin=1.2), "PlannerConfig.time_torque_margin"),
        (lambda: select_plan("peak", np.ones((1, 3)), 1.0, 0.01, 1.0), "objective"),
        (lambda: library_cache_key(1.5, 8, 60, "quick"), "objective"),
    ],
)
def test_bad_objective_settings_name_the_field(build, field: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match=field) as raised:
        build()
    if "objective" in field:
        assert "'time'" in str(raised.value) and "'effort'" in str(raised.value)


def test_the_library_cache_key_includes_the_objective() -> None:
    assert library_cache_key(1.5, 8, 60, "time") != library_cache_key(1.5, 8, 60, "effort")
    assert library_cache_key(1.5, 8, 60) == library_cache_key(1.5, 8, 60, "time")


def test_objectives_on_seeded_tasks() -> None:
    tasks = random_suite(3, 4321)
    results = {
        objective: evaluate_policy(functools.partial(SteeringExpert.from_env, objective=objective), tasks)
        for objective in ("time", "effort")
    }
    for objective, result in results.items():
        for record in result.records:
            m = record.metrics
            assert m.success, (objective, record.task.name)  # inside POS_TOL, VEL_TOL to the episode's end
            assert m.final_error < 1e-4 and m.final_speed < 1e-3
            assert m.final_error <= POS_TOL and m.final_speed <= VEL_TOL
    fast, slow = (np.array([r.metrics.convergence_time for r in results[o].records]) for o in ("time", "effort"))
    assert np.all(fast < slow)
    assert all(c["period"] >= 1.0 - 1e-9 for r in results["effort"].records for c in r.diagnostics["cycles"])


@pytest.mark.parametrize(
    ("objective", "speed", "holds"), [("time", 1e-5, True), ("time", 1e-3, False), ("effort", 1e-3, True)]
)
def test_a_stopped_correction_resumes_when_the_passive_drift_would_leave_the_tolerance(
    objective: str, speed: float, holds: bool
) -> None:
    expert = SteeringExpert(objective=objective, horizon_steps=1000, library=None)
    expert.step_count = 100  # 9 s left: a drift of 1e-3 rad/s covers 0.009 rad, 1e-5 rad/s 9e-5 rad
    expert._stop_correcting = True  # the last correction did not halve the error
    target = np.array([0.5, 0.8])
    state = np.array([0.5, 0.8 + 0.002, 0.0, speed])  # inside POS_TOL and VEL_TOL
    assert expert._should_hold(state, target) is holds


def test_a_larger_basis_starts_from_the_padded_library(library) -> None:  # type: ignore[no-untyped-def]
    planner = CyclePlanner(PARAMS, 0.01, 5.0, config=PlannerConfig(n_basis=10), library=library)
    goal = planner.goal(X0, TARGET)
    starts = planner._starts(X0, goal, None, PARAMS.H)
    assert starts.shape[1] == 10 and np.all(starts[:, 8:] == 0.0)
    # Zero extra terms give the same input: the padded start is the library's solution as it is.
    short = _rollout(PARAMS, starts[0, :8], 1.0, 100)
    long = _rollout(PARAMS, starts[0], 1.0, 100)
    np.testing.assert_allclose(short[1], long[1], rtol=1e-12, atol=1e-9)
    plan = planner.plan(X0, TARGET)
    assert plan.success and plan.coefficients.size == 10 and plan.peak_torque <= 0.95 * 5.0 + 1e-9
