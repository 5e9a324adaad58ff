"""Train one SB3 agent on Underactuated2R-v0 from an rl-baselines3-zoo hyperparameter file.

    python baselines/train.py --algo sac --seed 0
    python baselines/train.py --algo ppo --seed 1 --timesteps 200000 --n-envs 8 --env-kwargs '{"torque_limit": 5.0}'

Reads ``baselines/hyperparams/<algo>.yml`` (the zoo's format, keyed by env id), trains
with periodic evaluation on a development suite (seeds below 10 000, disjoint from the
evaluation suites) scored with the shared metrics, checkpoints the model, replay buffer and
``VecNormalize`` statistics, and resumes from the latest checkpoint when run again with
the same output folder. The final agent lands in ``baselines/models/<algo>/seed<k>/``:
``model.zip``, ``vecnormalize.pkl`` (if normalised), ``config.yml`` (hyperparameters,
env, budget: steps, wall time and CPU time) and ``evaluations.csv`` (the learning curve,
with the training's elapsed wall and CPU time at each evaluation). Wall and CPU time
add up over resumed runs; CPU time is the training process's user plus system time
and its finished children's, so subprocess envs count too. ``--max-wall-time S`` checkpoints
and stops a run after S seconds of training, so a budget longer than one sitting is trained
by running the same command again.
"""

from __future__ import annotations

import argparse
import csv
import importlib
import json
import os
import pickle
import re
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import yaml
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize

import underactuated2r
from underactuated2r._provenance import git_commit
from underactuated2r.envs.sb3 import make_sb3_vec_env
from underactuated2r.evaluation import evaluate_policy
from underactuated2r.evaluation.agents import ALGORITHMS, ResidualAgent, SB3Agent, algorithm_class
from underactuated2r.evaluation.harness import _one_torch_thread, summarize
from underactuated2r.metrics import episode_metrics
from underactuated2r.tasks import EVALUATION_SEED, Task, random_suite

HERE = Path(__file__).resolve().parent


def command_line() -> str:
    """This run's command, with the script relative to the repository (as the README writes it)."""
    script = Path(sys.argv[0]).resolve()
    shown = script.relative_to(HERE.parent) if script.is_relative_to(HERE.parent) else script
    return " ".join(["python", str(shown), *sys.argv[1:]])


#: Development suite for learning curves: seeds below the evaluation range (>= 10 000).
DEV_SUITE_SEED = 1000
#: Points of a learning curve when ``--eval-freq`` is not given.
EVALUATIONS_PER_RUN = 50


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", required=True, choices=ALGORITHMS)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timesteps", type=int, default=None, help="override n_timesteps of the YAML file")
    parser.add_argument("--n-envs", type=int, default=None, help="override n_envs of the YAML file")
    parser.add_argument("--env-kwargs", type=json.loads, default={}, help="JSON object of gym.make kwargs")
    parser.add_argument("--conf-file", type=Path, default=None, help="default: baselines/hyperparams/<algo>.yml")
    parser.add_argument("--output", type=Path, default=None, help="default: baselines/models/<algo>/seed<seed>")
    parser.add_argument(
        "--eval-freq", type=int, default=None, help="env steps between evaluations (default: 1/50 of the budget)"
    )
    parser.add_argument("--eval-tasks", type=int, default=10, help="tasks of the development suite per evaluation")
    parser.add_argument("--checkpoint-freq", type=int, default=50_000, help="env steps between checkpoints")
    parser.add_argument("--tensorboard", type=Path, default=None, help="TensorBoard log folder")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--fresh", action="store_true", help="ignore existing checkpoints")
    parser.add_argument(
        "--max-wall-time",
        type=float,
        default=None,
        help="seconds of training in this invocation after which the run checkpoints and stops (run again to resume)",
    )
    args = parser.parse_args(argv)
    if args.timesteps is not None and args.timesteps < 1:
        parser.error("--timesteps must be >= 1")
    if args.eval_freq is not None and args.eval_freq < 1:
        parser.error("--eval-freq must be >= 1")
    if args.max_wall_time is not None and not args.max_wall_time > 0:
        parser.error(f"--max-wall-time must be > 0 seconds, got {args.max_wall_time}")
    if args.n_envs is not None and args.n_envs < 1:
        parser.error("--n-envs must be >= 1")
    if not isinstance(args.env_kwargs, dict):
        parser.error("--env-kwargs must be a JSON object")
    return args


def read_hyperparameters(conf_file: Path, env_id: str) -> dict[str, Any]:
    """One entry of a zoo YAML file, with the zoo's string conventions turned into objects."""
    table = yaml.safe_load(conf_file.read_text())
    if env_id not in table:
        raise ValueError(f"{conf_file} has no entry for {env_id}; it has {sorted(table)}")
    hp = dict(table[env_id])
    namespace = {"dict": dict, "nn": torch.nn}
    for key in ("policy_kwargs", "replay_buffer_kwargs", "normalize"):
        if isinstance(hp.get(key), str):
            hp[key] = eval(hp[key], namespace)  # the zoo stores these as Python expressions
    for key in ("learning_rate", "clip_range"):
        match = re.fullmatch(r"lin_([0-9.e+-]+)", str(hp.get(key, "")))
        if match:
            start = float(match.group(1))
            hp[key] = lambda progress, start=start: progress * start
    if isinstance(hp.get("train_freq"), list):
        hp["train_freq"] = tuple(hp["train_freq"])
    return hp


def cpu_seconds() -> float:
    """User plus system CPU time of this process and of its finished children (s)."""
    times = os.times()
    return time.process_time() + times.children_user + times.children_system


class TrainingClock:
    """Elapsed wall and CPU time of one training, continued from earlier runs of the same output folder.

    ``cpu_time_s`` is None when an earlier run did not record its CPU time: a partial
    sum would understate the budget.
    """

    def __init__(self, previous_wall_s: float = 0.0, previous_cpu_s: float | None = 0.0) -> None:
        self.previous_wall_s, self.previous_cpu_s = float(previous_wall_s), previous_cpu_s
        self.wall_start, self.cpu_start = time.time(), cpu_seconds()

    def wall_time_s(self) -> float:
        return self.previous_wall_s + time.time() - self.wall_start

    def cpu_time_s(self) -> float | None:
        if self.previous_cpu_s is None:
            return None
        return float(self.previous_cpu_s) + cpu_seconds() - self.cpu_start


def append_row(path: Path, row: dict[str, Any]) -> None:
    """Append ``row`` to a CSV file; a file with fewer columns is rewritten with the new ones left empty."""
    fields = list(row)
    old_rows: list[dict[str, Any]] = []
    if path.exists():
        with path.open(newline="") as handle:
            reader = csv.DictReader(handle)
            old_rows = list(reader)
            old_fields = list(reader.fieldnames or [])
        fields = old_fields + [f for f in row if f not in old_fields]
        if fields == old_fields:
            old_rows = []
    mode = "a" if path.exists() and not old_rows else "w"
    with path.open(mode, newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields, restval="")
        if mode == "w":
            writer.writeheader()
            writer.writerows(old_rows)
        writer.writerow(row)


def make_env(algo: str, env_id: str, n_envs: int, seed: int, env_kwargs: dict[str, Any]) -> VecEnv:
    if algo == "residual":
        from underactuated2r.control.residual import ResidualExpertWrapper

        venv: VecEnv = make_vec_env(
            env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs, wrapper_class=ResidualExpertWrapper
        )
    elif env_id == underactuated2r.ENV_ID:
        venv = make_sb3_vec_env(n_envs, seed=seed, **env_kwargs)  # the native batched env
    else:
        venv = make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs)
    return VecMonitor(venv)


def lockstep_summary(
    agent: SB3Agent, tasks: list[Task], env_id: str, env_kwargs: dict[str, Any], max_steps: int | None = None
) -> dict[str, float]:
    """``evaluate_policy(agent, tasks, ...).summary``, with the episodes run side by side.

    One ``predict`` on the stacked observations of the running episodes per control step,
    instead of one per episode and step: at batch size 1 SB3's ``predict`` is mostly
    Python overhead, and the serial curve cost a fifth of a SAC run. Episode ``i`` is reset
    with ``EVALUATION_SEED + i`` as in the harness. A batched matrix product sums in another
    order than a single one, so an action can differ from the harness's in its last float32
    bits; the learning curve uses this, the comparison tables the harness.
    """
    envs = [gym.make(env_id, **env_kwargs) for _ in tasks]
    try:
        observations, times, states, torques = [], [], [], []
        for i, (env, task) in enumerate(zip(envs, tasks, strict=True)):
            obs, info = env.reset(seed=EVALUATION_SEED + i, options=task.options())
            observations.append(obs)
            times.append([info["time"]])
            states.append([info["state"]])
            torques.append([])
        running = list(range(len(tasks)))
        steps = 0
        with _one_torch_thread():  # as the harness runs its episodes
            while running:
                batch = stack_observations([observations[i] for i in running])
                actions, _ = agent.predict(batch, deterministic=True)
                steps += 1
                still = []
                for action, i in zip(actions, running, strict=True):
                    obs, _, terminated, truncated, info = envs[i].step(action)
                    observations[i] = obs
                    times[i].append(info["time"])
                    states[i].append(info["state"])
                    torques[i].append(info["torque"])
                    if not (terminated or truncated or (max_steps is not None and steps >= max_steps)):
                        still.append(i)
                running = still
        metrics = []
        for env, task, t, x, u in zip(envs, tasks, times, states, torques, strict=True):
            base = env.unwrapped
            metrics.append(
                episode_metrics(
                    np.asarray(t), np.asarray(x), task.target, np.asarray(u), base.dt, base.pos_tol, base.vel_tol
                )
            )
    finally:
        for env in envs:
            env.close()
    return summarize(metrics)


def stack_observations(observations: list[Any]) -> Any:
    """A batch of observations: one array, or a dict of arrays for a goal-conditioned env."""
    if isinstance(observations[0], dict):
        return {key: np.stack([obs[key] for obs in observations]) for key in observations[0]}
    return np.stack(observations)


class HarnessEvalCallback(BaseCallback):
    """Every ``eval_freq`` env steps, score the agent on the development suite with the shared metrics.

    Torque-level agents run their episodes side by side (``lockstep_summary``); the residual
    agent, which builds an expert per env, runs through the harness one episode at a time.
    """

    def __init__(
        self,
        algo: str,
        env_id: str,
        env_kwargs: dict[str, Any],
        eval_freq: int,
        n_tasks: int,
        log_path: Path,
        clock: TrainingClock | None = None,
    ) -> None:
        super().__init__()
        self.algo = algo
        self.clock = clock or TrainingClock()
        self.env_id, self.env_kwargs = env_id, env_kwargs
        self.eval_freq, self.tasks = eval_freq, random_suite(n_tasks, seed=DEV_SUITE_SEED)
        self.log_path = log_path
        self._next = eval_freq

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            # The next multiple of eval_freq, also after a resume far past the first one.
            self._next = (self.num_timesteps // self.eval_freq + 1) * self.eval_freq
            self.evaluate()
        return True

    def evaluate(self) -> dict[str, float]:
        normalizer = self.model.get_vec_normalize_env()
        if self.algo == "residual":
            residual = ResidualAgent(self.model, normalizer)
            summary = evaluate_policy(residual, self.tasks, env_kwargs=self.env_kwargs, env_id=self.env_id).summary
        else:
            summary = lockstep_summary(SB3Agent(self.model, normalizer), self.tasks, self.env_id, self.env_kwargs)
        cpu = self.clock.cpu_time_s()
        row = {"timesteps": self.num_timesteps, "wall_time": time.time(), **summary}
        row["wall_time_s"] = round(self.clock.wall_time_s(), 3)
        row["cpu_time_s"] = "" if cpu is None else round(cpu, 3)
        append_row(self.log_path, row)
        self.logger.record("eval/success_rate", summary["success_rate"])
        self.logger.record("eval/final_error_median", summary["final_error_median"])
        return summary


class LatestCheckpointCallback(CheckpointCallback):
    """``CheckpointCallback`` that keeps only the newest checkpoint (model, buffer, statistics, clock).

    Each checkpoint also records the training's elapsed wall and CPU time
    (``rl_model_clock_<steps>_steps.yml``), so a run resumed from it continues the budget from
    there. With ``stop_after_s``, the run saves a checkpoint and stops once this invocation has
    trained that long (``stopped`` is then True): the same command run again resumes.
    """

    def __init__(self, *args: Any, clock: TrainingClock, stop_after_s: float | None = None, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.clock, self.stop_after_s, self.stopped = clock, stop_after_s, False

    def _on_step(self) -> bool:
        self.stopped = self.stop_after_s is not None and time.time() - self.clock.wall_start >= self.stop_after_s
        if self.stopped or self.n_calls % self.save_freq == 0:
            self.save_now()
        return not self.stopped

    def save_now(self) -> None:
        """A checkpoint at the current step: the periodic ones and the one a stop writes."""
        self.model.save(self._checkpoint_path(extension="zip"))
        if self.save_replay_buffer and getattr(self.model, "replay_buffer", None) is not None:
            self.model.save_replay_buffer(self._checkpoint_path("replay_buffer_", extension="pkl"))
        normalizer = self.model.get_vec_normalize_env()
        if self.save_vecnormalize and normalizer is not None:
            normalizer.save(self._checkpoint_path("vecnormalize_", extension="pkl"))
        self._write_clock()
        self._keep_newest()

    def _write_clock(self) -> None:
        cpu = self.clock.cpu_time_s()
        elapsed = {
            "env_steps": int(self.num_timesteps),
            "wall_time_s": round(self.clock.wall_time_s(), 3),
            "cpu_time_s": None if cpu is None else round(cpu, 3),
        }
        Path(self._checkpoint_path("clock_", extension="yml")).write_text(yaml.safe_dump(elapsed, sort_keys=False))

    def _keep_newest(self) -> None:
        newest = latest_checkpoint(Path(self.save_path))
        if newest is not None:
            for path in Path(self.save_path).glob("rl_model_*_steps.*"):
                if not path.name.endswith(f"_{newest[1]}_steps{path.suffix}"):
                    path.unlink(missing_ok=True)


def zoo_callbacks(spec: Any) -> list[BaseCallback]:
    """The callbacks of a zoo file's ``callback`` entry: a class path, or a list of paths or ``{path: kwargs}``.

    The zoo's own reader is not imported: importing ``rl_zoo3`` patches gymnasium's ``TimeLimit``.
    """
    if spec is None:
        return []
    callbacks = []
    for item in spec if isinstance(spec, list) else [spec]:
        path, kwargs = next(iter(item.items())) if isinstance(item, dict) else (item, {})
        module, _, name = str(path).rpartition(".")
        callbacks.append(getattr(importlib.import_module(module), name)(**(kwargs or {})))
    return callbacks


def curriculum_record(callbacks: list[BaseCallback]) -> dict[str, Any]:
    """The final tolerance and the promotions of a curriculum callback, for ``config.yml``; empty without one."""
    for callback in callbacks:
        if hasattr(callback, "ladder"):
            pos_tol, vel_tol = callback.tolerance
            return {
                "curriculum": {
                    "final_pos_tol": pos_tol,
                    "final_vel_tol": vel_tol,
                    "promotions": [{"env_steps": steps, "level": level} for steps, level in callback.history],
                }
            }
    return {}


def latest_checkpoint(folder: Path) -> tuple[Path, int] | None:
    found = []
    for path in folder.glob("rl_model_*_steps.zip"):
        match = re.search(r"rl_model_(\d+)_steps", path.name)
        if match:
            found.append((int(match.group(1)), path))
    if not found:
        return None
    steps, path = max(found)
    return path, steps


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    conf_file = args.conf_file or HERE / "hyperparams" / f"{args.algo}.yml"
    env_id = underactuated2r.GOAL_ENV_ID if args.algo == "her" else underactuated2r.ENV_ID
    hp = read_hyperparameters(conf_file, env_id)
    total = int(args.timesteps or hp.pop("n_timesteps"))
    hp.pop("n_timesteps", None)
    n_envs = int(args.n_envs or hp.pop("n_envs", 1))
    hp.pop("n_envs", None)
    eval_freq = args.eval_freq or max(total // EVALUATIONS_PER_RUN, 1)
    normalize = hp.pop("normalize", False)
    env_kwargs = {**hp.pop("env_kwargs", {}), **args.env_kwargs}
    noise_type, noise_std = hp.pop("noise_type", None), float(hp.pop("noise_std", 0.1))
    extra_callbacks = zoo_callbacks(hp.pop("callback", None))
    if args.algo == "her":
        from stable_baselines3 import HerReplayBuffer

        hp["replay_buffer_class"] = HerReplayBuffer
    output = args.output or HERE / "models" / args.algo / f"seed{args.seed}"
    checkpoints = output / "checkpoints"
    output.mkdir(parents=True, exist_ok=True)
    for callback in extra_callbacks:  # a curriculum keeps its level across resumed runs
        if hasattr(callback, "state_path"):
            callback.state_path = output / "curriculum.json"

    set_random_seed(args.seed)
    torch.set_num_threads(1)
    venv = make_env(args.algo, env_id, n_envs, args.seed, env_kwargs)
    if normalize:
        options = normalize if isinstance(normalize, dict) else {}
        venv = VecNormalize(venv, **options)
    if noise_type == "normal":
        n_actions = venv.action_space.shape[0]
        hp["action_noise"] = NormalActionNoise(np.zeros(n_actions), noise_std * np.ones(n_actions))

    algo_class = algorithm_class(args.algo)
    resume = None if args.fresh else latest_checkpoint(checkpoints)
    if resume is not None:
        path, done_steps = resume
        print(f"resuming from {path} ({done_steps} steps)")
        stats = path.with_name(f"rl_model_vecnormalize_{done_steps}_steps.pkl")
        if normalize and stats.is_file():
            venv = VecNormalize.load(str(stats), venv.venv)
        model = algo_class.load(path, env=venv, device="cpu", tensorboard_log=args.tensorboard)
        buffer = path.with_name(f"rl_model_replay_buffer_{done_steps}_steps.pkl")
        if hasattr(model, "load_replay_buffer") and buffer.is_file():
            model.load_replay_buffer(buffer)
    else:
        (output / "evaluations.csv").unlink(missing_ok=True)
        (output / "curriculum.json").unlink(missing_ok=True)
        model = algo_class(env=venv, seed=args.seed, device="cpu", verbose=0, tensorboard_log=args.tensorboard, **hp)
    previous = (
        yaml.safe_load((output / "config.yml").read_text()) if (output / "config.yml").is_file() and resume else {}
    )
    previous_budget = previous.get("budget", {})
    if resume is not None:
        # A run stopped or lost after its last config.yml: its checkpoint's clock has the later total.
        clock_file = resume[0].with_name(f"rl_model_clock_{resume[1]}_steps.yml")
        if clock_file.is_file() and int(previous_budget.get("env_steps", -1)) < resume[1]:
            previous_budget = yaml.safe_load(clock_file.read_text())
    clock = TrainingClock(
        float(previous_budget.get("wall_time_s", 0.0)),
        previous_budget.get("cpu_time_s", None if previous_budget else 0.0),
    )
    checkpointing = LatestCheckpointCallback(
        save_freq=max(args.checkpoint_freq // n_envs, 1),
        save_path=str(checkpoints),
        save_replay_buffer=hasattr(model, "replay_buffer"),
        save_vecnormalize=bool(normalize),
        clock=clock,
        stop_after_s=args.max_wall_time,
    )
    callbacks = CallbackList(
        [
            checkpointing,
            HarnessEvalCallback(
                args.algo, env_id, env_kwargs, eval_freq, args.eval_tasks, output / "evaluations.csv", clock
            ),
            *extra_callbacks,
        ]
    )
    remaining = max(total - model.num_timesteps, 0)
    model.learn(
        total_timesteps=remaining,
        callback=callbacks,
        reset_num_timesteps=resume is None,
        progress_bar=not args.no_progress,
        tb_log_name=f"{args.algo}_seed{args.seed}",
    )
    if checkpointing.stopped:
        print(
            f"stopped by --max-wall-time {args.max_wall_time:g} s at {model.num_timesteps} of {total} env steps;"
            f" run the same command again to resume from {checkpoints}"
        )
        venv.close()
        return 0
    final = callbacks.callbacks[1].evaluate()
    # After the final evaluation, like the periodic ones: a resumed run's curve continues from this total.
    wall_total, cpu_total = clock.wall_time_s(), clock.cpu_time_s()
    wall = wall_total - clock.previous_wall_s

    model.save(output / "model.zip")
    if normalize:
        with (output / "vecnormalize.pkl").open("wb") as handle:
            pickle.dump(venv, handle)
    config = {
        "algo": args.algo,
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "seed": args.seed,
        "n_envs": n_envs,
        "hyperparams_file": str(
            conf_file.relative_to(HERE.parent) if conf_file.is_relative_to(HERE.parent) else conf_file
        ),
        "hyperparams": yaml.safe_load(conf_file.read_text())[env_id],
        "budget": {
            "env_steps": int(model.num_timesteps),
            "wall_time_s": round(wall_total, 1),
            "cpu_time_s": None if cpu_total is None else round(cpu_total, 1),
        },
        "final_dev_evaluation": {k: float(v) for k, v in final.items()},
        **curriculum_record(extra_callbacks),
        "command": command_line(),
        "git_commit": git_commit(),
    }
    (output / "config.yml").write_text(yaml.safe_dump(config, sort_keys=False))
    print(f"saved {output}: {model.num_timesteps} steps, {wall:.0f} s, dev success {final['success_rate']:.2f}")
    venv.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
