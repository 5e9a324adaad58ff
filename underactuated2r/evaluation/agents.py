"""Trained Stable-Baselines3 agents as policies of the shared harness.

A saved agent is a folder with ``model.zip``, optional ``vecnormalize.pkl`` (the
observation statistics of ``VecNormalize``) and ``config.yml`` (algorithm, env id and
env kwargs, training budget), as written by ``baselines/train.py``.

``config.yml`` may record ``level: cycle``: the agent was trained on
``Underactuated2RCycle-v0`` (its ``env_kwargs`` are that env's, ``period`` and
``n_basis`` included) and loads as a ``CycleAgent``, which runs on
``Underactuated2R-v0`` through ``underactuated2r.envs.cycle.CyclePolicy``. Without the
key, or with ``level: torque``, it is a torque-level agent. ``level: phase`` is a
torque-level agent trained on ``underactuated2r.envs.phase.CyclePhaseObservation`` with
``period_steps`` recorded: it loads as a ``PhaseAgent``, which keeps the cycle clock itself.
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import numpy as np

from underactuated2r import ENV_ID
from underactuated2r._validate import choice
from underactuated2r.control.base import Policy
from underactuated2r.envs.cycle import CyclePolicy, split_cycle_kwargs
from underactuated2r.envs.phase import CyclePhase

__all__ = ["ALGORITHMS", "LEVELS", "CycleAgent", "PhaseAgent", "ResidualAgent", "SB3Agent", "algorithm_class"]

ALGORITHMS = ("ppo", "sac", "td3", "tqc", "her", "residual")
#: What one action of the agent decides: one control step's torque, one steering cycle, or one
#: control step's torque from the observation with its cycle phase.
LEVELS = ("torque", "cycle", "phase")


def algorithm_class(name: str) -> type:
    """The SB3 / sb3-contrib class of an algorithm name.

    ``her`` is SAC with a HER buffer; ``residual`` is SAC learning a correction to the expert.
    """
    key = str(name).lower()
    if key not in ALGORITHMS:
        choice("algo", name, ALGORITHMS)
    if key == "tqc":
        from sb3_contrib import TQC

        return TQC
    import stable_baselines3 as sb3

    return {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3, "her": sb3.SAC, "residual": sb3.SAC}[key]


class SB3Agent(Policy):
    """SB3's ``predict`` with the training-time observation normalisation applied first: a ``Policy``."""

    def __init__(self, model: Any, normalizer: Any | None = None, config: dict[str, Any] | None = None) -> None:
        self.model = model
        self.normalizer = normalizer
        self.config = dict(config or {})
        self.diagnostics: dict[str, Any] = {}

    def reset(self) -> None:
        """Agents are stateless MLPs; nothing to forget."""

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        obs = observation
        if self.normalizer is not None:
            obs = self.normalizer.normalize_obs(obs)
        return self.model.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)

    @property
    def env_id(self) -> str:
        return str(self.config.get("env_id", "Underactuated2R-v0"))

    @property
    def env_kwargs(self) -> dict[str, Any]:
        return dict(self.config.get("env_kwargs") or {})

    @classmethod
    def load(cls, path: str | Path, device: str = "cpu") -> SB3Agent | ResidualAgent | CycleAgent | PhaseAgent:
        """Load from an agent folder or its ``model.zip``; a clear ``ValueError`` if it is not one.

        A residual agent comes back as a ``ResidualAgent``, a factory ``env -> policy``
        (it needs the env to build its expert), which ``evaluate_policy`` accepts as well.
        A cycle-level agent (``level: cycle``) comes back as a ``CycleAgent``.
        """
        import yaml

        target = Path(path)
        folder = target.parent if target.suffix == ".zip" else target
        model_path = target if target.suffix == ".zip" else folder / "model.zip"
        if not model_path.is_file():
            raise ValueError(f"no SB3 model at {model_path} (expected an agent folder or a model .zip)")
        config_path = folder / "config.yml"
        config = yaml.safe_load(config_path.read_text()) if config_path.is_file() else {}
        algo = str(config.get("algo", "ppo"))
        level = choice("level", str(config.get("level", "torque")), LEVELS)
        if level != "torque" and algo in ("her", "residual"):
            raise ValueError(f"level: {level} needs a plain SB3 algorithm, not {algo!r} ({config_path})")
        env = None
        if algo == "her":  # a HER buffer cannot be rebuilt without an env that has compute_reward
            from stable_baselines3.common.env_util import make_vec_env

            env = make_vec_env(config.get("env_id", "Underactuated2RGoal-v0"), env_kwargs=config.get("env_kwargs"))
        model = algorithm_class(algo).load(model_path, env=env, device=device)
        normalizer = None
        stats = folder / "vecnormalize.pkl"
        if stats.is_file():
            with stats.open("rb") as handle:
                normalizer = pickle.load(handle)
            normalizer.training = False
        if algo == "residual":
            return ResidualAgent(model, normalizer, config)
        if level == "cycle":
            return CycleAgent(model, normalizer, config)
        if level == "phase":
            return PhaseAgent(model, normalizer, config)
        return cls(model, normalizer, config)


class CycleAgent(SB3Agent):
    """A trained cycle-level agent as a policy of ``Underactuated2R-v0``: one torque per ``predict``.

    The model decides a cycle's coefficients from the cycle-start observation (after the
    training-time normalisation); ``CyclePolicy`` executes them with the cycle env's own
    execution code, built from ``config["env_kwargs"]``. ``env_id`` and ``env_kwargs``
    name the torque-level env to run it on: ``Underactuated2R-v0`` with the plant's
    arguments (the cycle env's without ``period``, ``n_basis``, ...).
    """

    def __init__(self, model: Any, normalizer: Any | None = None, config: dict[str, Any] | None = None) -> None:
        super().__init__(model, normalizer, config)
        self.cycle_policy = CyclePolicy.from_env_kwargs(SB3Agent(model, normalizer, config), self.cycle_env_kwargs)
        self.diagnostics = self.cycle_policy.diagnostics

    def reset(self) -> None:
        self.cycle_policy.reset()
        self.diagnostics = self.cycle_policy.diagnostics

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        action, phase = self.cycle_policy.predict(observation, state, episode_start, deterministic)
        self.diagnostics = self.cycle_policy.diagnostics
        return action, phase

    @property
    def cycle_env_kwargs(self) -> dict[str, Any]:
        """The ``gym.make("Underactuated2RCycle-v0", ...)`` arguments the agent was trained with."""
        return dict(self.config.get("env_kwargs") or {})

    @property
    def env_id(self) -> str:
        return ENV_ID

    @property
    def env_kwargs(self) -> dict[str, Any]:
        return split_cycle_kwargs(self.cycle_env_kwargs)[1]


class PhaseAgent(SB3Agent):
    """A torque-level agent that sees the cycle phase: it keeps the clock of ``CyclePhaseObservation`` itself.

    ``config["period_steps"]`` is the cycle length it was trained with. The clock restarts
    on ``reset`` and on ``episode_start``; it drives one env at a time.
    """

    def __init__(self, model: Any, normalizer: Any | None = None, config: dict[str, Any] | None = None) -> None:
        super().__init__(model, normalizer, config)
        if "period_steps" not in self.config:
            raise ValueError("a level: phase agent needs period_steps in its config.yml")
        self.clock = CyclePhase(self.config["period_steps"])

    def reset(self) -> None:
        self.clock.reset()

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation)
        batched = obs.ndim == 2
        if batched and obs.shape[0] != 1:
            raise ValueError(f"PhaseAgent is stateful and drives one env; got a batch of {obs.shape[0]}")
        if episode_start is not None and bool(np.any(episode_start)):
            self.reset()
        features = self.clock.features(obs.reshape(-1))
        action, _ = super().predict(features[None] if batched else features, deterministic=deterministic)
        self.clock.advance()
        return action, self.clock.step


class ResidualAgent(SB3Agent):
    """A trained residual model: call it with an env to get the expert-plus-residual policy."""

    def __call__(self, env: Any) -> Any:
        from underactuated2r.control.expert import SteeringExpert
        from underactuated2r.control.residual import DEFAULT_RESIDUAL_SCALE, ResidualPolicy

        scale = float(self.config.get("residual_scale", DEFAULT_RESIDUAL_SCALE))
        return ResidualPolicy(SteeringExpert.from_env(env), self.model, self.normalizer, scale)

    def __getattribute__(self, name: str) -> Any:
        if name == "predict":  # the harness must build one policy per env, through __call__
            raise AttributeError(name)
        return super().__getattribute__(name)
