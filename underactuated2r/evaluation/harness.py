"""The evaluation harness: runs any ``underactuated2r.control.base.Policy`` on tasks and scores it.

``evaluate_policy`` runs a policy (the expert, the paper's scheme, an SB3 agent, ...) on
a list of ``underactuated2r.tasks.Task`` in ``Underactuated2R-v0`` and scores each
episode with the shared metrics of ``underactuated2r.metrics``; ``rollout`` is the
one episode loop that it and the command line use. The episodes run in this process,
a local process pool or on Ray (``underactuated2r.evaluation.executors``).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from underactuated2r import ENV_ID
from underactuated2r.control.base import Policy
from underactuated2r.evaluation.executors import Executor, NotPicklableError, check_executor, dumps, map_tasks
from underactuated2r.evaluation.policies import POLICIES, PolicySource, resolve_policy
from underactuated2r.metrics import EpisodeMetrics, episode_metrics
from underactuated2r.tasks import EVALUATION_SEED, Task

__all__ = [
    "EpisodeRecord",
    "EvaluationResult",
    "PolicyFactory",
    "evaluate_policy",
    "rollout",
    "summarize",
    "without_wall_clock",
]

#: Diagnostics that are wall-clock measurements (the expert's and the MPC's), different in every run.
WALL_CLOCK_DIAGNOSTICS = ("solve_time", "solve_times", "initial_plan_time")


def without_wall_clock(value: Any) -> Any:
    """``value`` (diagnostics: nested dicts and lists) without its ``WALL_CLOCK_DIAGNOSTICS`` entries.

    What is left is reproducible: a serial run and a run on workers give equal records.
    """
    if isinstance(value, dict):
        return {k: without_wall_clock(v) for k, v in value.items() if k not in WALL_CLOCK_DIAGNOSTICS}
    if isinstance(value, list):
        return [without_wall_clock(v) for v in value]
    return value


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
    #: CPU seconds of the episode in the process that ran it (a worker's, under a parallel executor).
    cpu_s: float = 0.0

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

    @property
    def cpu_s(self) -> float:
        """CPU seconds of all episodes, summed over the processes that ran them."""
        return float(sum(r.cpu_s for r in self.records))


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
    policy: Policy | PolicyFactory | str | Path,
    tasks: Sequence[Task],
    env_kwargs: dict[str, Any] | None = None,
    *,
    seed: int = EVALUATION_SEED,
    max_steps: int | None = None,
    keep_trajectories: bool = False,
    env_factory: Callable[[int, Task], gym.Env] | None = None,
    progress: bool = False,
    env_id: str | None = None,
    executor: Executor = None,
) -> EvaluationResult:
    """Score ``policy`` on every task with the shared metrics.

    Args:
        policy: a ``Policy`` (anything with SB3's ``predict``; ``reset`` is called
            when it has one), a ``PolicyFactory`` ``env -> policy``, called once
            per episode (e.g. ``SteeringExpert.from_env``), or what a ``--policy``
            argument names: ``"expert"``, ``"paper"`` or the path of an SB3 agent
            folder or model ``.zip`` (see ``underactuated2r.evaluation.policies``).
        tasks: the suite (``paper_cases()``, ``random_suite(n, seed)``, ...).
        env_kwargs: keyword arguments of ``gym.make("Underactuated2R-v0", ...)``; the
            same for every policy in a comparison. For an agent path they update the
            env kwargs of its ``config.yml``.
        seed: episode ``i`` is reset with ``seed + i`` (this only matters for stochastic
            env options; the task itself is set exactly).
        max_steps: stop early (default: the env's time limit, 10 s).
        keep_trajectories: keep times, states and torques in each record.
        env_factory: ``(index, task) -> env`` to build perturbed envs (robustness sweeps).
        progress: show a progress bar over the episodes on stderr.
        env_id: ``Underactuated2R-v0`` or ``Underactuated2RGoal-v0`` (goal-conditioned
            agents); default: an agent path's own env, else ``Underactuated2R-v0``.
        executor: where the episodes run: ``None`` in this process, one after another;
            an ``int``, that many local worker processes; ``"ray"``, the Ray cluster of
            ``RAY_ADDRESS``, else a local one (the ``distributed`` extra). Episode ``i``
            depends only on its task and ``seed + i``, so the records come back in task
            order and equal the serial ones. The policy, ``env_factory`` and the
            arguments travel to every worker pickled (cloudpickle: lambdas and closures
            work); an SB3 agent travels best as its folder path, which each worker
            loads once.

    Raises:
        ValueError: a bad ``executor``, an unknown ``policy`` name or path, or a policy
            or ``env_factory`` that cannot be sent to worker processes (the message
            says what to pass instead).
    """
    executor = check_executor(executor)
    kwargs = dict(env_kwargs or {})
    source: PolicySource | None = None
    if isinstance(policy, (str, Path)):
        source = resolve_policy(policy)
        kwargs = {**source.env_kwargs, **kwargs}
        env_id = env_id or source.env_id
        if not (isinstance(policy, str) and policy in POLICIES):
            policy = str(Path(policy).resolve())  # a worker may start in another folder
    job = _EpisodeJob(policy, env_id or ENV_ID, kwargs, env_factory, seed, max_steps, keep_trajectories, source)
    try:
        records = map_tasks(_run_episode, job, tasks, executor, progress=progress, desc="episodes", unit="episode")
    except NotPicklableError as exc:
        raise _not_sendable(job, executor, exc) from exc
    return EvaluationResult(records)


@dataclass
class _EpisodeJob:
    """What every episode of one ``evaluate_policy`` call shares: what travels to each worker."""

    policy: Any  # a Policy, a PolicyFactory, or a policy name or absolute agent path
    env_id: str
    env_kwargs: dict[str, Any]
    env_factory: Callable[[int, Task], gym.Env] | None
    seed: int
    max_steps: int | None
    keep_trajectories: bool
    source: PolicySource | None = None  # the resolved name or path; rebuilt in each worker

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "source": None}

    def build(self, env: gym.Env) -> Policy:
        policy = self.policy
        if isinstance(policy, str):
            if self.source is None:
                self.source = resolve_policy(policy)
            policy = self.source.build
        return policy if hasattr(policy, "predict") else policy(env)  # type: ignore[no-any-return]


@contextmanager
def _one_torch_thread() -> Iterator[None]:
    """torch's matrix products on one thread for the episode, when torch is loaded (an SB3 policy).

    The products sum in a different order on a different thread count, and the last bits
    of an action grow into a different trajectory: one thread makes an episode the same
    in this process, in a worker process and on any machine of the same CPU type. It is
    also the fast setting for a small MLP at batch size 1, where more threads only spin.
    """
    torch = sys.modules.get("torch")
    before = torch.get_num_threads() if torch is not None else 1
    if torch is not None and before != 1:
        torch.set_num_threads(1)
    try:
        yield
    finally:
        if torch is not None and before != 1:
            torch.set_num_threads(before)


def _run_episode(job: _EpisodeJob, i: int, task: Task) -> EpisodeRecord:
    cpu_started = time.process_time()
    env = job.env_factory(i, task) if job.env_factory is not None else gym.make(job.env_id, **job.env_kwargs)
    try:
        episode_policy = job.build(env)
        with _one_torch_thread():
            times, states, torques, _ = rollout(episode_policy, env, task, seed=job.seed + i, max_steps=job.max_steps)
        base = env.unwrapped
        metrics = episode_metrics(times, states, task.target, torques, base.dt, base.pos_tol, base.vel_tol)
        diagnostics = dict(getattr(episode_policy, "diagnostics", {}) or {})
    finally:
        env.close()
    keep = job.keep_trajectories
    return EpisodeRecord(
        task=task,
        metrics=metrics,
        times=times if keep else None,
        states=states if keep else None,
        torques=torques if keep else None,
        diagnostics=diagnostics,
        cpu_s=time.process_time() - cpu_started,
    )


def _not_sendable(job: _EpisodeJob, executor: Executor, exc: NotPicklableError) -> ValueError:
    """Which argument cannot travel to worker processes, and what to pass instead."""
    where = f"executor={executor!r} sends it to worker processes pickled"
    for name, value, instead in (
        (
            "policy",
            job.policy,
            "pass a factory env -> policy that builds it in each worker (e.g. SteeringExpert.from_env), "
            "or the path of an SB3 agent folder (e.g. 'baselines/models/sac/seed0')",
        ),
        (
            "env_factory",
            job.env_factory,
            "pass a function (index, task) -> env that builds the env from picklable values",
        ),
    ):
        try:
            dumps(value)
        except NotPicklableError as why:
            return ValueError(f"{name}: a {type(value).__name__} cannot be pickled ({why}); {where}: {instead}")
    return ValueError(f"the evaluation's arguments cannot be pickled ({exc}); {where}")
