"""Expert rollout datasets in Minari format.

``create_dataset`` records episodes of a policy through ``minari.DataCollector``
wrapped around ``gym.make("Underactuated2R-v0", ...)``, so the env spec (id, kwargs,
time limit) is stored with the data and ``dataset.recover_environment()`` rebuilds the
env. Datasets land where Minari keeps them: ``$MINARI_DATASETS_PATH``, or
``~/.minari/datasets``.

Tasks. Episode ``i`` is reset with ``seed + i`` and no options, so its task (initial
state and target) is drawn by the env's own seeded reset. Minari stores that seed with
the episode, and resetting a fresh env with it gives the same task; since the env is
deterministic, replaying the recorded actions then reproduces the recorded
observations and rewards exactly (``replay_episode``).

Per-episode metadata (``dataset.storage.get_episode_metadata``): Minari's reward
statistics plus ``seed``, ``initial_state``, ``target``, ``success``,
``convergence_time`` (NaN unless success), ``final_error``, ``final_speed``,
``peak_torque``, ``effort`` and ``steps``, all from ``underactuated2r.metrics``
applied to the recorded ``info["state"]`` (float64, not the float32 observation).

Observation noise. With ``observation_noise = sigma > 0`` the POLICY sees each
observation plus independent N(0, sigma^2) noise (in observation units: about sigma rad
on the angles, ``sigma * speed_scale`` rad/s on the speeds); the dataset records the
env's true observations and the actions the policy took from the noisy ones. So the
recorded data stays a plain, replayable trajectory of the registered env, with the
wider state coverage of a noisy expert. The noise of episode ``i`` is drawn from
``numpy.random.default_rng([noise_seed, i])`` (``noise_seed`` defaults to ``seed``).
"""

from __future__ import annotations

import importlib.util
import shutil
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import underactuated2r
from underactuated2r import _progress
from underactuated2r._deprecation import moved_names
from underactuated2r._provenance import git_commit
from underactuated2r._validate import integer, nonnegative
from underactuated2r.control.base import Policy
from underactuated2r.evaluation.policies import POLICIES
from underactuated2r.evaluation.policies import resolve_policy as _resolve_policy
from underactuated2r.metrics import episode_metrics

__all__ = [
    "BufferRecorder",
    "NoisyObservationPolicy",
    "collector_available",
    "create_dataset",
    "default_dataset_id",
    "replay_episode",
]

DEFAULT_AUTHOR = "underactuated2r developers"
#: Episodes of the uniform-random policy behind ``ref_min_score`` (cheap: env steps only).
REFERENCE_RANDOM_EPISODES = 10


class NoisyObservationPolicy(Policy):
    """Wraps a policy so that it sees ``obs + N(0, sigma^2)``; a ``Policy`` itself.

    Only the policy's input is perturbed; the env (and any recorder around it) is not.
    """

    def __init__(self, policy: Policy, sigma: float, rng: np.random.Generator | None = None) -> None:
        self.sigma = nonnegative("observation_noise", sigma)
        self.policy = policy
        self.rng = rng if rng is not None else np.random.default_rng()

    @property
    def diagnostics(self) -> dict[str, Any]:
        return getattr(self.policy, "diagnostics", {})

    def reset(self, rng: np.random.Generator | None = None) -> None:
        if rng is not None:
            self.rng = rng
        if hasattr(self.policy, "reset"):
            self.policy.reset()

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> Any:
        if isinstance(observation, dict):
            raise ValueError("observation_noise supports Box observations only (Underactuated2R-v0)")
        obs = np.asarray(observation, dtype=np.float32)
        noisy = (obs + self.rng.normal(0.0, self.sigma, obs.shape)).astype(np.float32)
        return self.policy.predict(noisy, state=state, episode_start=episode_start, deterministic=deterministic)


def collector_available() -> bool:
    """``minari.DataCollector`` needs jax (``pip install "minari[create]"``) to buffer steps."""
    return importlib.util.find_spec("jax") is not None


class BufferRecorder(gym.Wrapper):
    """What ``minari.DataCollector`` records (observations, actions, rewards, flags, infos, seed), without jax.

    Used when jax is not installed; the episodes go to ``minari.create_dataset_from_buffers``
    and end up in the same storage layout as the collector's.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.buffers: list[Any] = []
        self._current: dict[str, Any] | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        self._flush()
        obs, info = self.env.reset(seed=seed, options=options)
        self._current = {"seed": seed, "options": options, "observations": [obs], "actions": [], "rewards": []}
        self._current.update(terminations=[], truncations=[], infos={k: [v] for k, v in info.items()})
        return obs, info

    def step(self, action: Any) -> Any:
        if self._current is None:
            raise RuntimeError("BufferRecorder.step called before reset")
        obs, reward, terminated, truncated, info = self.env.step(action)
        cur = self._current
        cur["observations"].append(obs)
        cur["actions"].append(np.asarray(action))
        cur["rewards"].append(reward)
        cur["terminations"].append(terminated)
        cur["truncations"].append(truncated)
        if set(info) != set(cur["infos"]):
            raise ValueError(f"info keys changed within an episode: {sorted(info)} vs {sorted(cur['infos'])}")
        for key, value in info.items():
            cur["infos"][key].append(value)
        return obs, reward, terminated, truncated, info

    def _flush(self) -> None:
        from minari.data_collector import EpisodeBuffer

        cur, self._current = self._current, None
        if cur is None or not cur["rewards"]:
            return
        if not cur["terminations"][-1]:
            cur["truncations"][-1] = True  # as DataCollector: an episode cut short is truncated
        self.buffers.append(EpisodeBuffer(id=len(self.buffers), **cur))

    def finish(self) -> list[Any]:
        self._flush()
        return self.buffers


def _episode_metadata_callback(dt: float, pos_tol: float, vel_tol: float) -> type:
    """Minari instantiates the callback class itself, so the env's constants travel as class attributes."""
    from minari import EpisodeMetadataCallback

    class TaskMetadata(EpisodeMetadataCallback):
        def __call__(self, episode: dict[str, Any]) -> dict[str, Any]:
            meta = super().__call__(episode)
            infos = episode["infos"]
            states = np.asarray(infos["state"], dtype=np.float64)
            target = np.asarray(infos["target"][0], dtype=np.float64)
            # infos[0] is the reset's; the torque applied at step k is in infos[k + 1].
            torques = np.asarray(infos["torque"], dtype=np.float64)[1:]
            m = episode_metrics(infos["time"], states, target, torques, dt, pos_tol, vel_tol)
            meta.update(
                initial_state=states[0],
                target=target,
                success=bool(m.success),
                convergence_time=float(m.convergence_time),
                final_error=float(m.final_error),
                final_speed=float(m.final_speed),
                peak_torque=float(m.peak_torque),
                effort=float(m.effort),
                steps=len(episode["rewards"]),
            )
            return meta

    return TaskMetadata


def default_dataset_id(policy: str | Path, observation_noise: float = 0.0) -> str:
    """``underactuated2r/expert-v0``, ``underactuated2r/expert-noisy-v0``, ``underactuated2r/paper-scheme-v0``."""
    if str(policy) not in POLICIES:
        raise ValueError("dataset_id is required for an SB3 policy, e.g. 'underactuated2r/sac-v0'")
    base = "expert" if policy == "expert" else "paper-scheme"
    return f"underactuated2r/{base}{'-noisy' if observation_noise > 0 else ''}-v0"


def _code_permalink() -> str:
    """The commit this checkout is at, when it is a git checkout; the package version otherwise."""
    commit = git_commit()
    where = f"git commit {commit}" if commit != "unknown" else f"version {underactuated2r.__version__}"
    return f"underactuated2r {where}: underactuated2r/data/datasets.py (create_dataset)"


def _random_policy_return(env_id: str, env_kwargs: dict[str, Any], seed: int, episodes: int) -> float:
    """Mean return of uniform random actions on the same tasks (seeds ``seed + i``)."""
    env = gym.make(env_id, **env_kwargs)
    env.action_space.seed(seed)
    returns = []
    try:
        for i in range(episodes):
            env.reset(seed=seed + i)
            total, done = 0.0, False
            while not done:
                _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
                total += float(reward)
                done = terminated or truncated
            returns.append(total)
    finally:
        env.close()
    return float(np.mean(returns))


def create_dataset(
    policy: str | Path = "expert",
    episodes: int = 10,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    dataset_id: str | None = None,
    observation_noise: float = 0.0,
    *,
    max_episode_steps: int | None = None,
    coefficients: str = "printed",
    noise_seed: int | None = None,
    author: str = DEFAULT_AUTHOR,
    author_email: str | None = None,
    code_permalink: str | None = None,
    description: str | None = None,
    progress: bool = False,
    overwrite: bool = False,
) -> Any:
    """Record ``episodes`` episodes of ``policy`` as the Minari dataset ``dataset_id`` and return it.

    Args:
        policy: ``"expert"``, ``"paper"`` or a path to an SB3 agent (see
            ``underactuated2r.evaluation.policies.resolve_policy``).
        episodes: number of episodes, >= 1.
        seed: episode ``i`` is reset with ``seed + i``. Use seeds below 10 000 for
            training data; evaluation suites use seeds >= 10 000.
        env_kwargs: keyword arguments of ``gym.make`` (JSON-serialisable, since Minari
            stores them in the env spec); an SB3 agent's own env kwargs come first.
        dataset_id: Minari id ``namespace/name-vN``; default from ``default_dataset_id``.
        observation_noise: std of the Gaussian noise the policy sees (module docstring).
        max_episode_steps: the env's time limit (default: the registered 1000).
        coefficients: ``"printed"`` or ``"derived"``, for ``policy="paper"``.
        noise_seed: seed of the observation noise (default: ``seed``).
        author, author_email, code_permalink, description: dataset metadata (Minari
            warns that an email is recommended; the project has no shared address, so
            that warning is silenced when none is given).
        progress: show a progress bar over episodes on stderr.
        overwrite: replace an existing local dataset with the same id.
    """
    import minari
    from minari.storage import get_dataset_path

    episodes = integer("episodes", episodes, low=1)
    seed = integer("seed", seed, low=0)
    observation_noise = nonnegative("observation_noise", observation_noise)
    if max_episode_steps is not None:
        max_episode_steps = integer("max_episode_steps", max_episode_steps, low=1)
    if env_kwargs is not None and not isinstance(env_kwargs, dict):
        raise ValueError(f"env_kwargs must be a dict, got {type(env_kwargs).__name__}")
    source = _resolve_policy(policy, coefficients)  # a bad policy is named before a missing dataset id
    dataset_id = dataset_id or default_dataset_id(policy, observation_noise)
    from minari.dataset.minari_dataset import parse_dataset_id

    parse_dataset_id(dataset_id)  # ValueError on a malformed id, before any episode is run
    existing = Path(get_dataset_path(dataset_id))
    if existing.exists():
        if not overwrite:
            raise ValueError(
                f"dataset_id {dataset_id!r} already exists at {existing}; pass overwrite=True to replace it"
            )
        shutil.rmtree(existing)

    kwargs = {**source.env_kwargs, **(env_kwargs or {})}
    if max_episode_steps is not None:
        kwargs["max_episode_steps"] = max_episode_steps
    env = gym.make(source.env_id, **kwargs)  # invalid kwargs raise ValueError here
    base = env.unwrapped
    callback = _episode_metadata_callback(base.dt, base.pos_tol, base.vel_tol)
    use_collector = collector_available()
    recorder: Any = (
        minari.DataCollector(env, record_infos=True, episode_metadata_callback=callback)
        if use_collector
        else BufferRecorder(env)
    )
    episode_policy = source.build(env)
    noise_seed = seed if noise_seed is None else int(noise_seed)
    actor: Any = NoisyObservationPolicy(episode_policy, observation_noise) if observation_noise > 0 else episode_policy
    returns: list[float] = []
    successes = 0
    try:
        bar = _progress.progress(
            range(episodes), enabled=progress, total=episodes, desc=f"recording {dataset_id}", unit="episode"
        )
        for i in bar:
            obs, _ = recorder.reset(seed=seed + i)
            if isinstance(actor, NoisyObservationPolicy):
                actor.reset(np.random.default_rng([noise_seed, i]))
            elif hasattr(actor, "reset"):
                actor.reset()
            total, done, info = 0.0, False, {}
            while not done:
                action, _ = actor.predict(obs, deterministic=True)
                obs, reward, terminated, truncated, info = recorder.step(np.asarray(action, dtype=np.float32))
                total += float(reward)
                done = terminated or truncated
            returns.append(total)
            successes += bool(info.get("is_success", False))
            if hasattr(bar, "set_postfix"):
                bar.set_postfix(success=f"{successes}/{i + 1}")

        scores: dict[str, Any] = {}
        if source.name == "expert" and observation_noise == 0:
            # Minari's normalised score: 0 for random actions, 1 for the reference expert, on these tasks.
            ref_max = float(np.mean(returns))
            ref_min = _random_policy_return(source.env_id, kwargs, seed, min(episodes, REFERENCE_RANDOM_EPISODES))
            if ref_max > ref_min:
                scores = {"ref_max_score": ref_max, "ref_min_score": ref_min}
                scores["num_episodes_average_score"] = min(episodes, REFERENCE_RANDOM_EPISODES)
        noise_text = (
            f" The policy saw observations with N(0, {observation_noise}^2) noise (noise seed {noise_seed});"
            " the recorded observations are the env's true ones."
            if observation_noise > 0
            else ""
        )
        metadata: dict[str, Any] = {
            "eval_env": env.spec,
            "algorithm_name": {"expert": "SteeringExpert (iterative steering, exact-model shooting)"}.get(
                source.name, source.name
            ),
            "author": author,
            "author_email": author_email,
            "code_permalink": code_permalink or _code_permalink(),
            "description": description
            or (
                f"{episodes} episodes of {source.name} on {source.env_id} with env kwargs {kwargs or 'defaults'};"
                f" episode i is reset with seed {seed} + i (task drawn by the env).{noise_text}"
                f" {successes}/{episodes} episodes end in success (|e| <= pos_tol, |dtheta| <= vel_tol)."
            ),
            "requirements": [f"underactuated2r=={underactuated2r.__version__}", "gymnasium>=1.1"],
            **scores,
        }
        with warnings.catch_warnings():
            if author_email is None:
                warnings.filterwarnings("ignore", message="`author_email` is set to None", category=UserWarning)
            try:
                if use_collector:
                    dataset = recorder.create_dataset(dataset_id=dataset_id, **metadata)
                else:
                    dataset = minari.create_dataset_from_buffers(
                        dataset_id, recorder.finish(), env=env.spec, **metadata
                    )
            except BaseException:
                # Minari makes the folder first; a half-written dataset would block the next attempt.
                shutil.rmtree(existing, ignore_errors=True)
                raise
            # What DataCollector does on saving: the per-episode callback over the stored episodes.
            dataset.storage.update_episode_metadata(list(dataset.storage.apply(callback())))
        dataset.storage.update_metadata(
            {
                "policy": source.name,
                "seed": int(seed),
                "observation_noise": float(observation_noise),
                "noise_seed": int(noise_seed),
                "success_rate": successes / episodes,
                "recorder": "minari.DataCollector" if use_collector else "underactuated2r BufferRecorder",
            }
        )
    finally:
        if use_collector:
            recorder.close()
        else:
            env.close()
    return minari.load_dataset(dataset_id)


def replay_episode(dataset: Any, index: int) -> dict[str, float]:
    """Replay episode ``index``'s actions in a fresh recovered env reset with its recorded seed.

    Returns the largest absolute differences between the replay and the record, for
    observations and rewards, and whether terminations and truncations agree (1.0) or not (0.0).
    A deterministic env gives zeros and ones.
    """
    episode = dataset[index]
    meta = next(iter(dataset.storage.get_episode_metadata([int(dataset.episode_indices[index])])))
    env = dataset.recover_environment()
    try:
        obs, _ = env.reset(seed=meta["seed"])
        observations, rewards, terminations, truncations = [obs], [], [], []
        for action in episode.actions:
            obs, reward, terminated, truncated, _ = env.step(action)
            observations.append(obs)
            rewards.append(reward)
            terminations.append(terminated)
            truncations.append(truncated)
    finally:
        env.close()
    return {
        "observation_max_abs_diff": float(np.max(np.abs(np.asarray(observations) - episode.observations))),
        "reward_max_abs_diff": float(np.max(np.abs(np.asarray(rewards) - episode.rewards))),
        "terminations_equal": float(np.array_equal(terminations, episode.terminations)),
        "truncations_equal": float(np.array_equal(truncations, episode.truncations)),
    }


__getattr__ = moved_names(
    __name__, {name: f"underactuated2r.evaluation.policies:{name}" for name in ("resolve_policy", "PolicySource")}
)
