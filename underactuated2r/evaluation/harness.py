"""The evaluation harness: runs any ``underactuated2r.control.base.Policy`` on tasks and scores it.

``evaluate_policy`` runs a policy (the expert, the paper's scheme, an SB3 agent, ...) on
a list of ``underactuated2r.tasks.Task`` in ``Underactuated2R-v0`` and scores each
episode with the shared metrics of ``underactuated2r.metrics``; ``rollout`` is the
one episode loop that it and the command line use.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from underactuated2r import ENV_ID, _progress
from underactuated2r.control.base import Policy
from underactuated2r.metrics import EpisodeMetrics, episode_metrics
from underactuated2r.tasks import EVALUATION_SEED, Task

__all__ = [
    "EpisodeRecord",
    "EvaluationResult",
    "PolicyFactory",
    "evaluate_policy",
    "rollout",
    "summarize",
]

#: Builds one policy for an env, e.g. ``SteeringExpert.from_env``: for policies that need the env.
PolicyFactory = Callable[[gym.Env], Policy]


@dataclass
class EpisodeRecord:
    """One episode: the task, its metrics and, if asked for, the trajectory."""

    task: Task
    metrics: EpisodeMetrics
    times: np.ndarray | None = None
    states: np.ndarray | None = None
    torques: np.ndarray | None = None
    diagnostics: dict[str, Any] = field(default_factory=dict)

    def as_row(self) -> dict[str, Any]:
        x0, tgt = self.task.initial_state, self.task.target
        row: dict[str, Any] = {
            "task": self.task.name,
            "theta1_0": x0[0],
            "theta2_0": x0[1],
            "theta1_d": tgt[0],
            "theta2_d": tgt[1],
        }
        row.update(self.metrics.as_dict())
        return row


@dataclass
class EvaluationResult:
    """The records of one ``evaluate_policy`` call, with their summary statistics."""

    records: list[EpisodeRecord]

    @property
    def summary(self) -> dict[str, float]:
        return summarize([r.metrics for r in self.records])

    def rows(self) -> list[dict[str, Any]]:
        return [r.as_row() for r in self.records]


def summarize(metrics: Sequence[EpisodeMetrics]) -> dict[str, float]:
    """Success rate, convergence time over successes (median, p90), final error (median, max), effort."""
    ok = np.array([m.success for m in metrics], dtype=bool)
    t_conv = np.array([m.convergence_time for m in metrics])[ok]
    err = np.array([m.final_error for m in metrics])

    def stat(values: np.ndarray, fn: Callable[[np.ndarray], float]) -> float:
        return float(fn(values)) if values.size else math.nan

    return {
        "n": float(len(metrics)),
        "success_rate": float(ok.mean()) if ok.size else math.nan,
        "convergence_time_median": stat(t_conv, np.median),
        "convergence_time_p90": stat(t_conv, lambda v: np.percentile(v, 90)),
        "final_error_median": stat(err, np.median),
        "final_error_max": stat(err, np.max),
        "peak_torque_median": stat(np.array([m.peak_torque for m in metrics]), np.median),
        "effort_median": stat(np.array([m.effort for m in metrics]), np.median),
    }


def rollout(
    policy: Policy,
    env: gym.Env,
    task: Task,
    seed: int | None = None,
    max_steps: int | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
    """Run one episode of ``policy`` on ``task``; returns times, states (T+1, 4), torques (T,), infos."""
    obs, info = env.reset(seed=seed, options=task.options())
    if hasattr(policy, "reset"):  # a bare SB3 model has predict only
        policy.reset()
    times, states, torques, infos = [info["time"]], [info["state"]], [], [info]
    policy_state, episode_start = None, np.array([True])
    steps = 0
    while True:
        action, policy_state = policy.predict(obs, state=policy_state, episode_start=episode_start, deterministic=True)
        episode_start = np.array([False])
        obs, _, terminated, truncated, info = env.step(action)
        steps += 1
        times.append(info["time"])
        states.append(info["state"])
        torques.append(info["torque"])
        infos.append(info)
        if terminated or truncated or (max_steps is not None and steps >= max_steps):
            break
    return np.asarray(times), np.asarray(states), np.asarray(torques), infos


def evaluate_policy(
    policy: Policy | PolicyFactory,
    tasks: Sequence[Task],
    env_kwargs: dict[str, Any] | None = None,
    *,
    seed: int = EVALUATION_SEED,
    max_steps: int | None = None,
    keep_trajectories: bool = False,
    env_factory: Callable[[int, Task], gym.Env] | None = None,
    progress: bool = False,
    env_id: str = ENV_ID,
) -> EvaluationResult:
    """Score ``policy`` on every task with the shared metrics.

    Args:
        policy: a ``Policy`` (anything with SB3's ``predict``; ``reset`` is called
            when it has one), or a ``PolicyFactory`` ``env -> policy``, called once
            per episode (e.g. ``SteeringExpert.from_env``).
        tasks: the suite (``paper_cases()``, ``random_suite(n, seed)``, ...).
        env_kwargs: keyword arguments of ``gym.make("Underactuated2R-v0", ...)``; the
            same for every policy in a comparison.
        seed: episode ``i`` is reset with ``seed + i`` (this only matters for stochastic
            env options; the task itself is set exactly).
        max_steps: stop early (default: the env's time limit, 10 s).
        keep_trajectories: keep times, states and torques in each record.
        env_factory: ``(index, task) -> env`` to build perturbed envs (robustness sweeps).
        progress: show a progress bar over the episodes on stderr.
        env_id: ``Underactuated2R-v0`` or ``Underactuated2RGoal-v0`` (goal-conditioned agents).
    """
    kwargs = dict(env_kwargs or {})
    records: list[EpisodeRecord] = []
    episodes = _progress.progress(enumerate(tasks), enabled=progress, total=len(tasks), desc="episodes", unit="episode")
    for i, task in episodes:
        env = env_factory(i, task) if env_factory is not None else gym.make(env_id, **kwargs)
        try:
            episode_policy: Policy = policy if hasattr(policy, "predict") else policy(env)  # type: ignore[operator]
            times, states, torques, _ = rollout(episode_policy, env, task, seed=seed + i, max_steps=max_steps)
            base = env.unwrapped
            metrics = episode_metrics(times, states, task.target, torques, base.dt, base.pos_tol, base.vel_tol)
            diagnostics = dict(getattr(episode_policy, "diagnostics", {}) or {})
        finally:
            env.close()
        records.append(
            EpisodeRecord(
                task=task,
                metrics=metrics,
                times=times if keep_trajectories else None,
                states=states if keep_trajectories else None,
                torques=torques if keep_trajectories else None,
                diagnostics=diagnostics,
            )
        )
    return EvaluationResult(records)
