"""The one policy interface, Stable-Baselines3's ``predict`` / ``reset``, and the controller base class.

``Policy`` is what every rollout loop and the evaluation harness drive: a trained
SB3 agent, the reference expert, the paper's scheme or any wrapper of them. Every
controller of the package derives from ``Controller``, a ``Policy`` that reads
the env's observation, decodes the raw state and target from it (see
``decode_observation``), and returns a normalised torque action in ``[-1, 1]``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from underactuated2r._validate import positive
from underactuated2r.envs.underactuated2r import decode_observation

__all__ = ["OBSERVATION_DIM", "Controller", "Policy", "decode_observation"]

OBSERVATION_DIM = 12


@runtime_checkable
class Policy(Protocol):
    """SB3's ``predict`` interface plus ``reset``: what the harness and every rollout loop call.

    ``predict`` maps an observation to ``(action, state)``, where ``state`` is a
    recurrent state handed back on the next call (``None`` for feed-forward policies).
    ``reset`` is called before the first step of every episode.
    """

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[Any, Any]:
        """The action for ``observation`` and the policy's next recurrent state."""
        ...

    def reset(self) -> None:
        """Forget the episode: the next ``predict`` starts a new one."""
        ...


class Controller(Policy, ABC):
    """Base class: SB3-style ``predict(obs, state, episode_start, deterministic) -> (action, state)``.

    Subclasses implement ``compute_torque`` on the decoded state and may override
    ``reset``. The controller counts control steps itself, so it must see every step
    of an episode in order, starting after ``reset()`` or with ``episode_start=True``.

    Args:
        dt: the env's control step (s).
        torque_limit: the env's torque limit (N m); actions are ``torque / torque_limit``.
        speed_scale: the env's observation speed scale (rad/s).
    """

    def __init__(self, dt: float, torque_limit: float, speed_scale: float = 10.0) -> None:
        self.dt = positive("dt", dt)
        self.torque_limit = positive("torque_limit", torque_limit)
        self.speed_scale = positive("speed_scale", speed_scale)
        self.step_count = 0
        self.diagnostics: dict[str, Any] = {}

    @staticmethod
    def settings_from_env(env: Any) -> dict[str, Any]:
        """The env's nominal model and control settings as constructor keyword arguments (for ``from_env``)."""
        base = env.unwrapped
        return {
            "params": base.params,
            "dt": base.dt,
            "torque_limit": base.torque_limit,
            "speed_scale": base.speed_scale,
        }

    def reset(self) -> None:
        """Forget the episode: the next call to ``predict`` starts a new one."""
        self.step_count = 0
        self.diagnostics = {}

    @abstractmethod
    def compute_torque(self, state: NDArray[np.float64], target: NDArray[np.float64]) -> float:
        """The torque (N m) to apply over the next control step."""

    def predict(
        self,
        observation: ArrayLike,
        state: Any = None,
        episode_start: ArrayLike | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], Any]:
        obs = np.asarray(observation, dtype=np.float64)
        batched = obs.ndim == 2
        if batched:
            if obs.shape[0] != 1:
                raise ValueError(
                    f"{type(self).__name__} is stateful and drives one env; got a batch of {obs.shape[0]} observations"
                )
            obs = obs[0]
        if obs.shape != (OBSERVATION_DIM,):
            raise ValueError(
                f"observation must have shape ({OBSERVATION_DIM},) or (1, {OBSERVATION_DIM}), got {obs.shape}"
            )
        if episode_start is not None and bool(np.any(episode_start)):
            self.reset()
        if not np.all(np.isfinite(obs)):
            self.diagnostics["last_fault"] = "non-finite observation: holding still"
            torque = 0.0
        else:
            x, target = decode_observation(obs, self.speed_scale)
            torque = float(self.compute_torque(x, target))
            if not math.isfinite(torque):
                self.diagnostics["last_fault"] = "non-finite torque computed: holding still"
                torque = 0.0
        self.step_count += 1
        action = np.array([np.clip(torque / self.torque_limit, -1.0, 1.0)], dtype=np.float32)
        return (action[None] if batched else action), state
