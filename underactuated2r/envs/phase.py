"""Cycle-phase observation: Underactuated2R-v0 seen by a torque-level policy that keeps a steering cycle's clock.

The expert's torque at a step depends on where it is in its cycle and on the state the
cycle started from, not on the current state alone. A torque-level policy that imitates
it therefore sees, besides the standard observation, the observation at the start of the
current cycle and the phase in the cycle:

| index  | observation |
|--------|-------------|
| 0-11   | the standard observation of Underactuated2R-v0 |
| 12-23  | the standard observation at the start of the current cycle |
| 24, 25 | sin and cos of 2 pi (step mod period_steps) / period_steps |

Cycles start at step 0 and every ``period_steps`` steps after it. ``CyclePhase`` is this
clock; ``CyclePhaseObservation`` wraps an env with it for training, and
``underactuated2r.evaluation.agents.PhaseAgent`` holds it as policy state, so the same
agent runs on the plain env.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from underactuated2r._validate import integer

__all__ = ["CyclePhase", "CyclePhaseObservation", "phase_observation_space"]


class CyclePhase:
    """The cycle clock and the cycle-start observation of one episode.

    Call ``reset`` with the episode's first observation, ``features`` with each
    observation before acting on it, and ``advance`` after each step.
    """

    def __init__(self, period_steps: int) -> None:
        self.period_steps = integer("period_steps", period_steps, low=1)
        self.step = 0
        self.start: NDArray[np.float32] | None = None

    def reset(self) -> None:
        self.step, self.start = 0, None

    def features(self, observation: Any) -> NDArray[np.float32]:
        obs = np.asarray(observation, dtype=np.float32).reshape(-1)
        position = self.step % self.period_steps
        if position == 0 or self.start is None:
            self.start = obs.copy()
        angle = 2.0 * math.pi * position / self.period_steps
        return np.concatenate([obs, self.start, np.array([math.sin(angle), math.cos(angle)], dtype=np.float32)])

    def advance(self) -> None:
        self.step += 1


def phase_observation_space(space: spaces.Box) -> spaces.Box:
    """The wrapped observation space of a standard ``Box(12)`` observation space."""
    low = np.concatenate([space.low, space.low, -np.ones(2, dtype=np.float32)])
    high = np.concatenate([space.high, space.high, np.ones(2, dtype=np.float32)])
    return spaces.Box(low, high, dtype=np.float32)


class CyclePhaseObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Underactuated2R-v0 with the cycle-start observation and the cycle phase appended (see the module)."""

    def __init__(self, env: gym.Env, period_steps: int = 100) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, period_steps=period_steps)
        gym.ObservationWrapper.__init__(self, env)
        if not isinstance(env.observation_space, spaces.Box) or env.observation_space.shape != (12,):
            raise ValueError("CyclePhaseObservation needs Underactuated2R-v0's Box(12) observation space")
        self.clock = CyclePhase(period_steps)
        self.observation_space = phase_observation_space(env.observation_space)

    def reset(self, **kwargs: Any) -> tuple[NDArray[np.float32], dict[str, Any]]:
        self.clock.reset()
        return super().reset(**kwargs)

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        self.clock.advance()
        return super().step(action)

    def observation(self, observation: Any) -> NDArray[np.float32]:
        return self.clock.features(observation)
