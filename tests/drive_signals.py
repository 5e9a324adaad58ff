"""Drive signals shared by the identification tests: a seeded, smooth torque profile, its start, and the plant it drives."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

import underactuated2r  # noqa: F401  (registers the env)
from underactuated2r import ENV_ID
from underactuated2r.envs.perturbations import apply_perturbations
from underactuated2r.model import ArmParameters

START = {"initial_state": [0.3, 1.0, 0.0, 0.0], "target": [0.0, 1.0]}


def torque_sequence(n: int, seed: int) -> np.ndarray:
    """A smooth, seeded torque profile (N m) like a steering cycle's: a few sines of random phase."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.01
    amplitudes, frequencies, phases = rng.uniform(0.3, 1.5, 3), rng.uniform(0.5, 3.0, 3), rng.uniform(0, 2 * np.pi, 3)
    return np.sum(amplitudes * np.sin(2 * np.pi * frequencies * t[:, None] + phases), axis=1)


def plant_states(torques: np.ndarray, params: ArmParameters | None = None, **perturbations: Any) -> np.ndarray:
    """The plant's true states from ``START`` (the first, then one per torque in N m) behind ``apply_perturbations``."""
    env = apply_perturbations(gym.make(ENV_ID, params=params or ArmParameters()), **perturbations)
    limit = env.unwrapped.torque_limit
    env.reset(seed=0, options=START)
    history = [env.unwrapped.state.copy()]
    for u in torques:
        env.step(np.array([u / limit], dtype=np.float32))
        history.append(env.unwrapped.state.copy())
    env.close()
    return np.asarray(history)
