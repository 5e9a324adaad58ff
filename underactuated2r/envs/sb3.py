"""Stable-Baselines3 ``VecEnv`` over the native vector env, so PPO/SAC train on it directly.

SB3 expects same-step autoreset with the last observation of a finished episode in
``info["terminal_observation"]`` and ``info["TimeLimit.truncated"]`` set on time-outs;
this adapter runs ``Underactuated2RVectorEnv`` in Gymnasium's SAME_STEP mode and
translates its batched infos into SB3's list of dicts.

    from underactuated2r.envs.sb3 import make_sb3_vec_env
    venv = make_sb3_vec_env(num_envs=8, seed=0)
    PPO("MlpPolicy", venv).learn(10_000)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

from underactuated2r import MAX_EPISODE_STEPS
from underactuated2r.envs.vector import Underactuated2RVectorEnv

__all__ = ["SB3VecEnvAdapter", "make_sb3_vec_env"]


class SB3VecEnvAdapter(VecEnv):
    """SB3 ``VecEnv`` view of a SAME_STEP ``Underactuated2RVectorEnv``."""

    def __init__(self, vector_env: Underactuated2RVectorEnv) -> None:
        if vector_env.autoreset_mode != AutoresetMode.SAME_STEP:
            raise ValueError("SB3VecEnvAdapter needs a vector env with autoreset_mode='same_step'")
        self.vector_env = vector_env
        super().__init__(vector_env.num_envs, vector_env.single_observation_space, vector_env.single_action_space)
        self._actions: np.ndarray | None = None
        self.render_mode = vector_env.render_mode

    def reset(self) -> VecEnvObs:
        seeds = [s for s in self._seeds] if any(s is not None for s in self._seeds) else None
        obs, _ = self.vector_env.reset(seed=seeds)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float32).reshape(self.num_envs, -1)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait called before step_async")
        obs, rewards, terminated, truncated, info = self.vector_env.step(self._actions)
        self._actions = None
        dones = terminated | truncated
        success = info["is_success"]
        infos: list[dict[str, Any]] = [{"is_success": bool(success[i])} for i in range(self.num_envs)]
        if dones.any():
            final_success = info["final_info"]["is_success"]
            for i in np.flatnonzero(dones):
                infos[i] = {
                    "is_success": bool(final_success[i]),
                    "terminal_observation": info["final_obs"][i],
                    "TimeLimit.truncated": bool(truncated[i] and not terminated[i]),
                }
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.vector_env.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        frames = self.vector_env.render()
        return list(frames) if frames is not None else [None] * self.num_envs

    def _targets(self, indices: VecEnvIndices) -> list[int]:
        return list(self._get_indices(indices))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self.vector_env.template, attr_name)
        return [value for _ in self._targets(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError("the native vector env shares one configuration; build a new one to change it")

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        method = getattr(self.vector_env.template, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._targets(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._targets(indices)]


def make_sb3_vec_env(
    num_envs: int, seed: int | None = None, max_episode_steps: int = MAX_EPISODE_STEPS, **env_kwargs: Any
) -> SB3VecEnvAdapter:
    """A seeded SB3 ``VecEnv`` of ``num_envs`` arms (env ``i`` seeded with ``seed + i``)."""
    venv = SB3VecEnvAdapter(
        Underactuated2RVectorEnv(
            num_envs, max_episode_steps=max_episode_steps, autoreset_mode="same_step", **env_kwargs
        )
    )
    if seed is not None:
        venv.seed(seed)
    return venv
