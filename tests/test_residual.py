"""Residual RL on top of the expert: the composition and its training env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import underactuated2r  # noqa: F401
from underactuated2r.control import SteeringExpert
from underactuated2r.control.residual import ResidualExpertWrapper, ResidualPolicy
from underactuated2r.evaluation import evaluate_policy, paper_cases


class _ConstantModel:
    def __init__(self, value: float) -> None:
        self.value = value

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        assert obs.shape == (13,)  # the env observation plus the expert's action
        return np.array([self.value], dtype=np.float32), None


def test_zero_residual_reproduces_the_expert_exactly() -> None:
    task = paper_cases()[:1]
    expert = evaluate_policy(SteeringExpert.from_env, task, max_steps=150, keep_trajectories=True).records[0]
    residual = evaluate_policy(
        lambda env: ResidualPolicy(SteeringExpert.from_env(env), _ConstantModel(0.0)), task, max_steps=150,
        keep_trajectories=True,
    ).records[0]  # fmt: skip
    np.testing.assert_array_equal(residual.states, expert.states)


def test_wrapper_adds_the_scaled_correction_and_reports_the_expert_action() -> None:
    env = ResidualExpertWrapper(gym.make("Underactuated2R-v0"), residual_scale=0.2)
    obs, _ = env.reset(seed=0, options=paper_cases()[0].options())
    assert obs.shape == (13,) and env.observation_space.contains(obs)
    expert_action = float(obs[-1])
    _, _, _, _, info = env.step(np.array([1.0], dtype=np.float32))
    assert info["expert_action"] == pytest.approx(expert_action)
    assert info["torque"] == pytest.approx(np.clip(expert_action + 0.2, -1, 1) * 5.0, rel=1e-6)
    with pytest.raises(ValueError, match="residual_scale"):
        ResidualExpertWrapper(gym.make("Underactuated2R-v0"), residual_scale=0.0)
