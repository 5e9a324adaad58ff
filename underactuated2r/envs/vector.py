"""A native vector env: N arms stepped together by the batched model kernels.

``gym.make_vec("Underactuated2R-v0", num_envs=N, vectorization_mode="vector_entry_point")``
returns ``Underactuated2RVectorEnv``. Env ``i`` behaves exactly like a single
``gym.make("Underactuated2R-v0")`` seeded with ``seed + i`` inside a ``SyncVectorEnv``:
same tasks, same trajectories (bit for bit), same rewards, terminations, truncations and
infos (with Gymnasium's ``_key`` masks). Stepping is one compiled call over the batch,
so no Python loop runs per env except at resets.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from underactuated2r import MAX_EPISODE_STEPS, model
from underactuated2r._validate import choice, integer
from underactuated2r.envs.underactuated2r import Underactuated2REnv, target_features, write_observations
from underactuated2r.metrics import success_from_errors

__all__ = [
    "Underactuated2RVectorEnv",
]

_AUTORESET_NAMES = {
    "next_step": AutoresetMode.NEXT_STEP,
    "nextstep": AutoresetMode.NEXT_STEP,
    "same_step": AutoresetMode.SAME_STEP,
    "samestep": AutoresetMode.SAME_STEP,
}
_INFO_KEYS = ("state", "target", "error", "time", "torque", "action_clipped", "is_success")


class Underactuated2RVectorEnv(VectorEnv):
    """``num_envs`` copies of Underactuated2R-v0 in one batch.

    Args:
        num_envs: number of arms, >= 1.
        max_episode_steps: truncation horizon (the registered 1000 by default).
        autoreset_mode: ``"next_step"`` (Gymnasium's default) or ``"same_step"`` (the
            SB3 convention: the reset observation is returned at once and the last one is
            in ``info["final_obs"]``).
        render_mode: ``None`` or ``"rgb_array"`` (a tuple of frames).
        **env_kwargs: any keyword argument of the single env, applied to every arm.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"]}  # noqa: RUF012

    def __init__(
        self,
        num_envs: int,
        max_episode_steps: int | None = MAX_EPISODE_STEPS,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        **env_kwargs: Any,
    ) -> None:
        integer("num_envs", num_envs, low=1)
        if max_episode_steps is not None:
            integer("max_episode_steps", max_episode_steps, low=1)
        mode = _AUTORESET_NAMES.get(str(autoreset_mode).lower()) if isinstance(autoreset_mode, str) else autoreset_mode
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode must be one of 'next_step', 'same_step', got {autoreset_mode!r}")
        choice("render_mode", render_mode, (None, "rgb_array"))
        # One validated single env holds the configuration, spaces, task sampler and reward.
        self.template = Underactuated2REnv(render_mode=render_mode, **env_kwargs)
        self.num_envs = int(num_envs)
        self.max_episode_steps = max_episode_steps
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "autoreset_mode": mode, "render_fps": self.template.metadata["render_fps"]}
        self.render_mode = render_mode
        self.single_action_space = self.template.action_space
        self.single_observation_space = self.template.observation_space
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)

        n = self.num_envs
        self._coefficients = self.template.params.coefficients()
        self.states = np.zeros((n, 4))
        self._next_states = np.zeros((n, 4))
        self.targets = np.zeros((n, 2))
        self._target_features = np.zeros((n, 4), dtype=np.float32)
        self._steps = np.zeros(n, dtype=np.int64)
        self._torques = np.zeros(n)
        self._autoreset = np.zeros(n, dtype=bool)
        self._rngs: list[np.random.Generator] = [seeding.np_random(None)[0] for _ in range(n)]
        self._renderers: list[Any] = []

    # ------------------------------------------------------------------ API
    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        seeds = self._seeds(seed)
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(self.num_envs, dtype=bool)
        elif not (isinstance(mask, np.ndarray) and mask.dtype == np.bool_ and mask.shape == (self.num_envs,)):
            raise ValueError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},)")
        elif not mask.any():
            raise ValueError("options['reset_mask'] must select at least one env")
        for i in np.flatnonzero(mask):
            if seeds[i] is not None:
                self._rngs[i], _ = seeding.np_random(seeds[i])
            self._reset_one(i, options)
        self._autoreset[mask] = False
        obs, errors = self._observe()
        return obs, self._infos(errors, np.zeros(self.num_envs, dtype=bool), mask)

    def step(
        self, actions: Any
    ) -> tuple[NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        a = self._validated_actions(actions)
        clipped = (a > 1.0) | (a < -1.0)
        a = np.clip(a, -1.0, 1.0)
        torques = a * self.template.torque_limit
        reset_now = self._autoreset.copy() if self.autoreset_mode == AutoresetMode.NEXT_STEP else None
        if reset_now is not None:
            # Gymnasium NEXT_STEP: envs that ended last step are reset now and ignore their action.
            torques[reset_now] = 0.0
        t = self.template
        model.step_batch_into(self._coefficients, self.states, torques, t.dt, t.substeps, self._next_states)
        if not np.all(np.isfinite(self._next_states)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(self._next_states), axis=1))[0])
            raise RuntimeError(f"integration diverged in env {bad} from state {self.states[bad].tolist()}")
        self.states, self._next_states = self._next_states, self.states
        self._steps += 1
        self._torques[:] = torques
        if reset_now is not None and reset_now.any():
            for i in np.flatnonzero(reset_now):
                self._reset_one(i, {})
        obs, errors = self._observe()
        infos = self._infos(errors, clipped, np.ones(self.num_envs, dtype=bool))
        success = infos["is_success"]
        rewards = t.reward(errors[:, 0], errors[:, 1], self.states[:, 2], self.states[:, 3], a, success)
        terminated = success & t.terminate_on_success
        truncated = np.zeros(self.num_envs, dtype=bool)
        if self.max_episode_steps is not None:
            truncated = self._steps >= self.max_episode_steps
        if reset_now is not None:
            rewards[reset_now], terminated[reset_now], truncated[reset_now] = 0.0, False, False
            infos["action_clipped"][reset_now] = False
            self._autoreset = terminated | truncated
        else:
            done = terminated | truncated
            if done.any():
                infos = self._same_step_reset(done, obs, infos, clipped & ~done)
                obs, errors = self._observe()
        return obs, rewards, terminated, truncated, infos

    def render(self) -> tuple[NDArray[np.uint8], ...] | None:
        if self.render_mode is None:
            return None
        from underactuated2r.envs.rendering import ArmRenderer

        if not self._renderers:
            self._renderers = [ArmRenderer(self.template.params)]
        renderer = self._renderers[0]
        limit = self.template.torque_limit
        return tuple(
            renderer.draw(self.states[i], self.targets[i], self._torques[i] / limit) for i in range(self.num_envs)
        )

    def close_extras(self, **kwargs: Any) -> None:
        self._renderers = []

    # -------------------------------------------------------------- helpers
    def _seeds(self, seed: int | list[int | None] | None) -> list[int | None]:
        if seed is None:
            return [None] * self.num_envs
        if isinstance(seed, (int, np.integer)):
            return [int(seed) + i for i in range(self.num_envs)]
        seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(f"seed list must have num_envs={self.num_envs} entries, got {len(seeds)}")
        return seeds

    def _reset_one(self, i: int, options: dict[str, Any]) -> None:
        initial, target = self.template.task_from_options(options or None, self._rngs[i])
        self.states[i] = initial
        self.targets[i] = target
        self._target_features[i] = target_features(self.targets[i])
        self._steps[i] = 0
        self._torques[i] = 0.0

    def _validated_actions(self, actions: Any) -> NDArray[np.float64]:
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"actions must be numeric with shape ({self.num_envs}, 1)") from exc
        if a.shape != (self.num_envs, 1):
            raise ValueError(f"actions must have shape ({self.num_envs}, 1), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(
                f"actions must be finite (nominal range [-1, 1]); env(s) {np.flatnonzero(~np.isfinite(a[:, 0])).tolist()} are not"
            )
        return a[:, 0].copy()

    def _observe(self) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
        obs = np.empty((self.num_envs, 12), dtype=np.float32)
        errors = np.empty((self.num_envs, 2))
        t = self.template
        write_observations(self.states, self.targets, self._target_features, t.speed_scale, t.max_speed, obs, errors)
        return obs, errors

    def _infos(
        self, errors: NDArray[np.float64], clipped: NDArray[np.bool_], mask: NDArray[np.bool_]
    ) -> dict[str, Any]:
        t = self.template
        success = success_from_errors(
            errors[:, 0], errors[:, 1], self.states[:, 2], self.states[:, 3], t.pos_tol, t.vel_tol
        )
        values = {
            "state": self.states.copy(),
            "target": self.targets.copy(),
            "error": errors,
            "time": self._steps * t.dt,
            "torque": self._torques.copy(),
            "action_clipped": np.asarray(clipped, dtype=bool).copy(),
            "is_success": np.asarray(success, dtype=bool),
        }
        infos: dict[str, Any] = {}
        partial = not mask.all()
        for key in _INFO_KEYS:
            value = values[key]
            if partial:
                value = np.where(mask.reshape(-1, *([1] * (value.ndim - 1))), value, np.zeros_like(value))
            infos[key], infos[f"_{key}"] = value, mask.copy()
        return infos

    def _same_step_reset(
        self, done: NDArray[np.bool_], obs: NDArray[np.float32], infos: dict[str, Any], clipped: NDArray[np.bool_]
    ) -> dict[str, Any]:
        final_obs = np.full(self.num_envs, None, dtype=object)
        final_info: dict[str, Any] = {}
        for key in _INFO_KEYS:
            final_info[key] = np.where(
                done.reshape(-1, *([1] * (infos[key].ndim - 1))), infos[key], np.zeros_like(infos[key])
            )
            final_info[f"_{key}"] = done.copy()
        for i in np.flatnonzero(done):
            final_obs[i] = obs[i].copy()
            self._reset_one(i, {})
        _, errors = self._observe()
        reset_infos = self._infos(errors, clipped, np.ones(self.num_envs, dtype=bool))
        reset_infos["final_obs"], reset_infos["_final_obs"] = final_obs, done.copy()
        reset_infos["final_info"], reset_infos["_final_info"] = final_info, done.copy()
        return reset_infos
