"""Residual RL on top of the reference expert: the agent learns a bounded correction.

The applied action is ``clip(expert_action + residual_scale * agent_action, -1, 1)``. The
agent sees the env's observation followed by the expert's action, so it can learn when
to correct and by how much. ``ResidualExpertWrapper`` is the training env;
``ResidualPolicy`` is the same composition as a harness policy for evaluation.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from underactuated2r._validate import finite
from underactuated2r.control.base import Policy
from underactuated2r.control.expert import SteeringExpert

__all__ = ["DEFAULT_RESIDUAL_SCALE", "ResidualExpertWrapper", "ResidualPolicy"]

DEFAULT_RESIDUAL_SCALE = 0.2


def _check_scale(residual_scale: float) -> float:
    return finite("residual_scale", residual_scale, low=0.0, high=2.0, low_open=True)


def _compose(expert_action: NDArray[np.float32], residual: Any, scale: float) -> NDArray[np.float32]:
    correction = np.asarray(residual, dtype=np.float32).reshape(1)
    return np.clip(expert_action + scale * correction, -1.0, 1.0).astype(np.float32)


class ResidualExpertWrapper(gym.Wrapper):
    """Underactuated2R-v0 where the action is a correction to ``SteeringExpert``'s action."""

    def __init__(self, env: gym.Env, residual_scale: float = DEFAULT_RESIDUAL_SCALE) -> None:
        super().__init__(env)
        self.residual_scale = _check_scale(residual_scale)
        self.expert = SteeringExpert.from_env(env)
        base = env.observation_space
        self.observation_space = spaces.Box(
            np.concatenate([base.low, [-1.0]]).astype(np.float32),
            np.concatenate([base.high, [1.0]]).astype(np.float32),
            dtype=np.float32,
        )
        self._expert_action = np.zeros(1, dtype=np.float32)

    def _augment(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        self._expert_action, _ = self.expert.predict(obs)
        return np.concatenate([obs, self._expert_action]).astype(np.float32)

    def reset(self, **kwargs: Any) -> tuple[NDArray[np.float32], dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self.expert.reset()
        return self._augment(obs), info

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        applied = _compose(self._expert_action, action, self.residual_scale)
        obs, reward, terminated, truncated, info = self.env.step(applied)
        info["expert_action"] = float(self._expert_action[0])
        return self._augment(obs), reward, terminated, truncated, info


class ResidualPolicy(Policy):
    """Expert plus a trained residual model: a ``Policy`` for the shared harness."""

    def __init__(
        self,
        expert: SteeringExpert,
        model: Any,
        normalizer: Any | None = None,
        residual_scale: float = DEFAULT_RESIDUAL_SCALE,
    ) -> None:
        self.expert, self.model, self.normalizer = expert, model, normalizer
        self.residual_scale = _check_scale(residual_scale)
        self.diagnostics = expert.diagnostics

    def reset(self) -> None:
        self.expert.reset()

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[NDArray[np.float32], Any]:
        obs = np.asarray(observation, dtype=np.float32)
        expert_action, _ = self.expert.predict(obs, episode_start=episode_start)
        augmented = np.concatenate([obs, expert_action]).astype(np.float32)
        if self.normalizer is not None:
            augmented = self.normalizer.normalize_obs(augmented)
        residual, _ = self.model.predict(augmented, deterministic=deterministic)
        self.diagnostics = self.expert.diagnostics
        return _compose(expert_action, residual, self.residual_scale), state
