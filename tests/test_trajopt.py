"""The time-optimal planner: its symbolic dynamics against the model, its optimum, and its replay in the env."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("casadi")

from underactuated2r.control import trajopt
from underactuated2r.control.trajopt import (
    SolverSettings,
    TimeOptimalPlanner,
    TrajoptConfig,
    casadi_dynamics,
    casadi_step,
    replay,
    resample,
    solve_rest_to_rest,
)
from underactuated2r.model import ArmParameters, accelerations, step
from underactuated2r.tasks import paper_cases

# Small problems keep the tests fast; the benchmark uses the defaults.
FAST = TrajoptConfig(n_intervals=20, substeps=2, n_random=2, refine_count=1)
CASE1 = paper_cases()[0]
FRICTION = ArmParameters(b1=0.02, b2=0.01, coulomb2=0.03)


@pytest.fixture(scope="module")
def case1_result() -> trajopt.TimeOptimalResult:
    return TimeOptimalPlanner(config=FAST).solve(CASE1.initial_state, CASE1.target)


@pytest.mark.parametrize("params", [ArmParameters(), FRICTION], ids=["nominal", "friction"])
def test_casadi_dynamics_match_model(params: ArmParameters) -> None:
    # The independent check that keeps the two copies of Eq. (1) identical.
    rng = np.random.default_rng(0)
    states = rng.uniform([-np.pi, -np.pi, -8, -8], [np.pi, np.pi, 8, 8], (200, 4))
    torques = rng.uniform(-6, 6, 200)
    f = casadi_dynamics(params)
    symbolic = np.array([np.asarray(f(x, u)).ravel() for x, u in zip(states, torques, strict=True)])
    expected = accelerations(params, states, torques)
    np.testing.assert_allclose(symbolic[:, 2:], expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(symbolic[:, :2], states[:, 2:])


@pytest.mark.parametrize("params", [ArmParameters(), FRICTION], ids=["nominal", "friction"])
def test_casadi_step_matches_model_step(params: ArmParameters) -> None:
    rng = np.random.default_rng(1)
    states = rng.uniform(-3, 3, (50, 4))
    torques = rng.uniform(-5, 5, 50)
    F = casadi_step(params, 8)
    symbolic = np.array([np.asarray(F(x, u, 0.01)).ravel() for x, u in zip(states, torques, strict=True)])
    np.testing.assert_allclose(symbolic, step(params, states, torques, 0.01, 8), rtol=1e-12, atol=1e-12)


def test_time_optimal_case1_converges_and_beats_the_expert_period(case1_result: trajopt.TimeOptimalResult) -> None:
    r = case1_result
    assert r.converged, r.status
    assert r.status in trajopt.CONVERGED_STATUSES
    assert len(r.starts) == 1 + FAST.n_random + int(FAST.use_expert)  # the line, random, expert
    # The expert needs one 1 s cycle at peak 2.6 N m; stretched to 5 N m it would take ~0.72 s.
    assert 0.3 < r.T_star < 0.72
    free = r.free
    assert free is not None and free.peak_torque <= 5.0 + 1e-6
    # Refinement starts feasible on the split grid, so it can only keep or improve the coarse optimum.
    assert r.T_star <= r.coarse_T + 1e-6
    assert free.interval <= 0.01 + 1e-12
    np.testing.assert_allclose(free.states[0], [*CASE1.initial_state], atol=1e-8)
    np.testing.assert_allclose(free.states[-1], [*CASE1.target, 0.0, 0.0], atol=1e-8)


def test_rounded_replay_is_exact_in_env(case1_result: trajopt.TimeOptimalResult) -> None:
    r = case1_result
    assert r.replay is not None and r.replay.converged
    assert r.T_replay == pytest.approx(math.ceil(r.T_star / 0.01 - 1e-9) * 0.01, abs=1e-12)
    assert r.replay.interval == pytest.approx(0.01)
    for feedback in trajopt.FEEDBACKS:
        result = replay(r.replay, CASE1, feedback=feedback)
        # Only the float32 action quantisation separates the env from the plan.
        assert result.final_error < 1e-5, feedback
        assert result.final_speed < 1e-4, feedback
        assert result.success and result.convergence_time <= r.T_replay + 1e-9


def test_time_scales_as_inverse_sqrt_of_torque_limit() -> None:
    # Frictionless rest-to-rest is homogeneous in time: 4x the torque halves the time.
    task = paper_cases()[1]
    config = TrajoptConfig(n_intervals=20, substeps=2, n_random=0, use_expert=False, refine=False)
    times = []
    for limit in (5.0, 20.0):
        result = TimeOptimalPlanner(torque_limit=limit, config=config).solve(task.initial_state, task.target)
        assert result.converged, result.status
        times.append(result.T_star)
    assert times[1] == pytest.approx(times[0] / 2, rel=1e-5)


def test_fixed_time_minimum_effort(case1_result: trajopt.TimeOptimalResult) -> None:
    planner = TimeOptimalPlanner(config=FAST)
    T = 0.8
    solution = planner.solve_fixed_time(CASE1.initial_state, CASE1.target, T)
    assert solution.converged, solution.status
    assert solution.objective == "effort" and solution.T == pytest.approx(T)
    assert solution.n_intervals == 80 and solution.peak_torque <= 5.0 + 1e-6
    # More time allows less effort than the time-optimal (saturated) profile.
    assert case1_result.replay is not None
    assert solution.effort < case1_result.replay.effort
    result = replay(solution, CASE1)
    assert result.success and result.final_error < 1e-5


def test_resample_stretch_keeps_the_homogeneous_scaling() -> None:
    states = np.array([[0.0, 1.0, 0.0, 0.0], [0.5, 0.8, 2.0, -1.0], [1.0, 0.6, 0.0, 0.0]])
    X, U, T = resample(states, np.array([3.0, -3.0]), 1.0, 2, 2.0)
    assert T == 2.0
    np.testing.assert_allclose(X[:, :2], states[:, :2])
    np.testing.assert_allclose(X[:, 2:], states[:, 2:] / 2)
    np.testing.assert_allclose(U, [0.75, -0.75])


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"torque_limit": 0.0}, "torque_limit"),
        ({"torque_limit": math.inf}, "torque_limit"),
        ({"dt": -0.01}, "dt"),
        ({"substeps": 0}, "substeps"),
        ({"params": "arm"}, "params"),
    ],
)
def test_planner_rejects_bad_arguments(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        TimeOptimalPlanner(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"n_intervals": 1}, "n_intervals"),
        ({"substeps": 0}, "substeps"),
        ({"n_random": -1}, "n_random"),
        ({"T_bounds": (1.0, 0.5)}, "T_bounds"),
        ({"refine_count": 0}, "refine_count"),
    ],
)
def test_config_rejects_bad_fields(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=rf"TrajoptConfig\.{field}"):
        TrajoptConfig(**kwargs)


def test_solver_inputs_are_validated() -> None:
    x0, target = CASE1.initial_state, CASE1.target
    guess = (np.zeros((21, 4)), np.zeros(20), 1.0)
    params = ArmParameters()
    with pytest.raises(ValueError, match="objective"):
        solve_rest_to_rest(params, x0, target, 5.0, 20, 2, guess, objective="energy")
    with pytest.raises(ValueError, match="T must be given"):
        solve_rest_to_rest(params, x0, target, 5.0, 20, 2, guess, objective="effort")
    with pytest.raises(ValueError, match="guess"):
        solve_rest_to_rest(params, x0, target, 5.0, 20, 2, (np.zeros((5, 4)), np.zeros(4), 1.0))
    with pytest.raises(ValueError, match="initial_state"):
        solve_rest_to_rest(params, [0.0, 1.0, 2.0], target, 5.0, 20, 2, guess)
    with pytest.raises(ValueError, match="target"):
        solve_rest_to_rest(params, x0, [np.nan, 0.0], 5.0, 20, 2, guess)
    with pytest.raises(ValueError, match=r"SolverSettings\.max_iter"):
        SolverSettings(max_iter=0)
    with pytest.raises(ValueError, match="T must be"):
        TimeOptimalPlanner().solve_fixed_time(x0, target, -1.0)


def test_replay_rejects_a_grid_other_than_the_env_step(case1_result: trajopt.TimeOptimalResult) -> None:
    assert case1_result.starts
    with pytest.raises(ValueError, match=r"solution\.interval"):
        replay(case1_result.starts[0], CASE1)
    with pytest.raises(ValueError, match="feedback"):
        replay(case1_result.starts[0], CASE1, feedback="pid")


def test_missing_casadi_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "casadi", None)
    with pytest.raises(ImportError, match=r"underactuated2r\[trajopt\]"):
        trajopt.import_casadi()


def test_importing_the_package_does_not_need_casadi() -> None:
    # casadi is an optional extra: with it blocked, the package and the MPC still import.
    code = (
        "import sys; sys.modules['casadi'] = None; "
        "import underactuated2r.control.trajopt, underactuated2r.control.mpc; "
        "from underactuated2r.control.trajopt import TrajoptConfig; TrajoptConfig()"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


@pytest.mark.parametrize("name", ["POS_TOL", "VEL_TOL"])
def test_tolerances_resolve_from_metrics_with_a_deprecation_warning(name: str) -> None:
    from underactuated2r import metrics

    with pytest.warns(DeprecationWarning, match=r"underactuated2r\.metrics"):
        value = getattr(trajopt, name)
    assert value == getattr(metrics, name)
