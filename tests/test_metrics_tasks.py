"""The shared metrics and task suites."""

from __future__ import annotations

import math

import numpy as np
import pytest

from underactuated2r.control import Controller, decode_observation
from underactuated2r.evaluation import evaluate_policy, summarize
from underactuated2r.metrics import (
    convergence_time,
    episode_metrics,
    final_error,
    inside_tolerance,
    joint_errors,
    wrap_angle,
)
from underactuated2r.tasks import Task, TaskDistribution, distance_to_singular, paper_cases, random_suite


def test_wrap_angle_range_and_float_array_agreement() -> None:
    angles = np.linspace(-20, 20, 2001)
    wrapped = wrap_angle(angles)
    assert np.all(wrapped >= -math.pi) and np.all(wrapped < math.pi)
    np.testing.assert_allclose(np.cos(wrapped), np.cos(angles), atol=1e-12)
    assert all(wrap_angle(float(a)) == w for a, w in zip(angles[::97], wrapped[::97], strict=True))
    assert wrap_angle(math.pi) == -math.pi


def test_errors_wrap_across_pi() -> None:
    e = joint_errors(np.array([3.1, -3.1, 0, 0]), np.array([-3.1, 3.1]))
    np.testing.assert_allclose(e, [2 * math.pi - 6.2, -(2 * math.pi - 6.2)], atol=1e-12)


def test_inside_tolerance_uses_both_position_and_speed() -> None:
    target = np.array([0.0, 1.0])
    assert inside_tolerance(np.array([0.0, 1.0, 0.0, 0.0]), target)
    assert not inside_tolerance(np.array([0.011, 1.0, 0.0, 0.0]), target)
    assert not inside_tolerance(np.array([0.0, 1.0, 0.0, 0.051]), target)
    assert inside_tolerance(np.array([0.0, 1.0, 0.0, 0.051]), target, vel_tol=0.06)


def test_convergence_time_is_last_entry_into_tolerance() -> None:
    t = np.arange(6) * 0.5
    assert convergence_time(t, [False, True, False, True, True, True]) == 1.5
    assert convergence_time(t, [True] * 6) == 0.0
    assert math.isnan(convergence_time(t, [True, True, True, True, True, False]))
    with pytest.raises(ValueError, match="equal-length"):
        convergence_time(t, [True])


def test_episode_metrics_effort_and_peak() -> None:
    t = np.array([0.0, 0.1, 0.2])
    states = np.array([[0.0, 1.0, 0, 0], [0.0, 1.0, 0, 0], [0.002, 1.003, 0.0, 0.0]])
    m = episode_metrics(t, states, [0.0, 1.0], [2.0, -1.0], dt=0.1)
    assert m.success and m.convergence_time == 0.0
    assert m.final_error == pytest.approx(0.003) and m.peak_torque == 2.0 and m.effort == pytest.approx(0.5)
    assert final_error(states[-1], [0.0, 1.0]) == pytest.approx(0.003)


def test_paper_cases_have_the_papers_error_signs() -> None:
    cases = paper_cases()
    signs = [np.sign(c.initial_error) for c in cases]
    assert signs[0][0] * signs[0][1] < 0
    assert np.all(signs[1] < 0)
    assert np.all(signs[2] > 0)
    for c in cases:
        assert distance_to_singular(c.target[1]) >= 0.2 and c.initial_state[2:] == (0.0, 0.0)


def test_random_suite_is_seeded_and_respects_the_distribution() -> None:
    a, b = random_suite(50, seed=4), random_suite(50, seed=4)
    assert a == b and a != random_suite(50, seed=5)
    errors = np.array([t.initial_error for t in a])
    assert np.all(np.abs(errors) <= 1.0 + 1e-12)
    narrow = random_suite(50, seed=4, distribution=TaskDistribution(max_error=0.3))
    assert np.all(np.abs([t.initial_error for t in narrow]) <= 0.3 + 1e-12)
    with pytest.raises(ValueError, match="n must be"):
        random_suite(0, seed=1)


def test_task_validation() -> None:
    assert Task((0.1, 0.2), (0.0, 1.0)).initial_state == (0.1, 0.2, 0.0, 0.0)
    with pytest.raises(ValueError, match="initial_state"):
        Task((0.1, math.nan), (0.0, 1.0))
    with pytest.raises(ValueError, match="target"):
        Task((0.1, 0.2), (0.0, 1.0, 2.0))


class _ProportionalOnJoint1(Controller):
    def compute_torque(self, state: np.ndarray, target: np.ndarray) -> float:
        return 2.0 * wrap_angle(target[0] - state[0]) - 0.5 * state[2]


def test_decode_observation_inverts_the_env_layout() -> None:
    import gymnasium as gym

    env = gym.make("Underactuated2R-v0")
    obs, info = env.reset(seed=0, options={"initial_state": [0.3, -2.0, 1.5, -0.7], "target": [2.9, 1.0]})
    state, target = decode_observation(obs)
    np.testing.assert_allclose(state, info["state"], atol=1e-5)
    np.testing.assert_allclose(target, info["target"], atol=1e-6)


def test_harness_scores_a_policy_with_the_shared_metrics() -> None:
    policy = _ProportionalOnJoint1(dt=0.01, torque_limit=5.0)
    result = evaluate_policy(policy, paper_cases(), max_steps=300, keep_trajectories=True)
    assert len(result.records) == 3
    record = result.records[0]
    assert record.states.shape == (301, 4) and record.torques.shape == (300,)
    recomputed = episode_metrics(record.times, record.states, record.task.target, record.torques, dt=0.01)
    assert recomputed == record.metrics
    summary = result.summary
    assert summary["n"] == 3 and summary["success_rate"] == 0.0  # joint 1 alone cannot fix joint 2
    assert summarize([r.metrics for r in result.records]) == summary
    assert set(result.rows()[0]) >= {"task", "success", "convergence_time", "final_error", "peak_torque", "effort"}


def test_controller_rejects_bad_observations_and_holds_on_nan() -> None:
    policy = _ProportionalOnJoint1(dt=0.01, torque_limit=5.0)
    with pytest.raises(ValueError, match="observation"):
        policy.predict(np.zeros(5))
    with pytest.raises(ValueError, match="batch"):
        policy.predict(np.zeros((2, 12)))
    action, _ = policy.predict(np.full(12, np.nan))
    assert action.shape == (1,) and action[0] == 0.0 and "non-finite" in policy.diagnostics["last_fault"]
    with pytest.raises(ValueError, match="dt"):
        _ProportionalOnJoint1(dt=0.0, torque_limit=1.0)
