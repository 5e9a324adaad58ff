"""Behaviour cloning and DAgger from the steering expert on Underactuated2RCycle-v0, written on SB3 policy objects.

    python baselines/imitation.py            # bc_cycle, dagger_cycle, the plain-label ablation, the results
    python baselines/imitation.py --quick    # smoke sizes, into a scratch folder

The learner is the actor of an SB3 ``SAC("MlpPolicy", cycle_env)``: its deterministic
action ``tanh(mean)`` is regressed with Adam on (cycle-start observation, label) pairs.
A label is the expert's cycle solution from that observation (the planner of
``SteeringExpert`` with its defaults), normalised by the cycle env's
``coefficient_scale``. The expert stretches the period where the torque needs it; the
cycle env cannot, so such states get no label and are counted.

The expert's least-effort choice jumps between solution branches from one state to the
next. DAgger therefore labels the states the learner visits by continuation: the same
Gauss-Newton solve, warm-started from the learner's own prediction only (no library,
no random starts, period fixed), converges to the solution nearest to what the learner
already does. Where that fails, the expert's own label is used. An ablation runs the
same DAgger with the expert's own labels throughout.

Every task of training and tuning comes from ``random_suite(n, seed)`` with a seed
below ``EVALUATION_SEED`` (10 000). The final agents are scored through
``SB3Agent.load`` on ``Underactuated2R-v0`` on ``random_suite(100, seed=10000)`` at four
tolerances; ``benchmarks/results/imitation.{md,json}`` hold the numbers.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import yaml
from stable_baselines3 import SAC

from underactuated2r import CYCLE_ENV_ID
from underactuated2r._provenance import git_commit
from underactuated2r.control.expert import SteeringExpert
from underactuated2r.control.planner import CyclePlanner
from underactuated2r.envs.underactuated2r import decode_observation
from underactuated2r.evaluation import EVALUATION_SEED, evaluate_policy, random_suite
from underactuated2r.evaluation.agents import CycleAgent, SB3Agent
from underactuated2r.metrics import convergence_time, inside_tolerance, joint_errors
from underactuated2r.tasks import Task

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "baselines" / "models"
#: The cycle env the agents are trained on and saved for: the default period and basis.
ENV_KWARGS: dict[str, Any] = {"period": 1.0, "n_basis": 8, "coefficient_scale": 1500.0}
#: Learning-curve suite: the same development seed as ``baselines/train.py``.
DEV_SUITE_SEED = 1000
#: Held-out states for the imitation loss and its consequences: a development seed no training draw uses.
HELD_OUT_SEED = 2000
BC_TASK_SEED = 1
DAGGER_TASK_SEED = 100
#: (position, speed) tolerances of the measurement (rad, rad/s), the loosest first.
TOLERANCES = ((0.35, 1.0), (0.1, 0.2), (0.05, 0.1), (0.01, 0.05))
#: Labels are clipped to this inside tanh's range, where its inverse and gradient stay finite.
LABEL_LIMIT = 0.999
NET_ARCH = {"pi": [256, 256], "qf": [64, 64]}


def development_tasks(n: int, seed: int) -> list[Task]:
    """``random_suite(n, seed)`` for training and tuning; refuses the evaluation seeds."""
    if not 0 <= seed < EVALUATION_SEED:
        raise ValueError(f"training seed must lie in [0, {EVALUATION_SEED}), got {seed}")
    return random_suite(n, seed)


def make_cycle_env() -> gym.Env:
    return gym.make(CYCLE_ENV_ID, **ENV_KWARGS)


# ----------------------------------------------------------------------------- teacher


@dataclass
class LabelCounts:
    """What labelling cost and how often a state got no usable label."""

    planner_calls: int = 0
    planner_time_s: float = 0.0
    expert_labels: int = 0
    continuation_labels: int = 0
    continuation_failures: int = 0
    hold_labels: int = 0
    skipped_stretched: int = 0
    skipped_failed: int = 0
    clipped: int = 0

    def add(self, other: LabelCounts) -> None:
        for f in dataclasses.fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))


class Teacher:
    """The expert's cycle decision at a cycle-start observation, as a normalised cycle-env action.

    ``expert_label`` is what ``SteeringExpert`` plans from that observation on a fresh
    episode: hold still (zero action) inside its hold tolerance, else its planner's
    least-effort solution (via targets included). ``continuation_label`` runs the same
    solve from the learner's prediction alone, at the fixed period.
    """

    def __init__(self) -> None:
        env = make_cycle_env()
        base = env.unwrapped
        self.scale = float(base.coefficient_scale)
        self.period = float(base.period)
        self.speed_scale = float(base.plant.speed_scale)
        self.expert = SteeringExpert.from_env(base.plant, objective="effort")  # the fixed period of the cycle env
        env.close()
        planner = self.expert.planner
        if planner.config.n_basis != base.n_basis or abs(planner.period - self.period) > 1e-9:
            raise ValueError("the expert's planner and the cycle env disagree on the basis or the period")
        config = dataclasses.replace(planner.config, n_random=0, max_period_factor=1.0)
        self.continuation = CyclePlanner(
            planner.params, planner.dt, planner.torque_limit, planner.period, 0.0, config, None, self.expert.seed
        )
        self.counts = LabelCounts()

    def _plan(self, planner: CyclePlanner, state: np.ndarray, target: np.ndarray, previous: np.ndarray | None) -> Any:
        planner.rng = np.random.default_rng(self.expert.seed)  # as the expert on a fresh episode
        plan = planner.plan(state, target, previous=previous)
        self.counts.planner_calls += 1
        self.counts.planner_time_s += plan.solve_time
        return plan

    def _normalise(self, coefficients: np.ndarray) -> np.ndarray:
        a = np.asarray(coefficients, dtype=np.float64) / self.scale
        if np.any(np.abs(a) > 1.0):
            self.counts.clipped += 1
        return np.clip(a, -1.0, 1.0)

    def _holds(self, state: np.ndarray, target: np.ndarray) -> bool:
        e = np.abs(joint_errors(state, target))
        return bool(
            np.all(e <= self.expert.hold_position_tolerance)
            and np.all(np.abs(state[2:]) <= self.expert.hold_speed_tolerance)
        )

    def expert_label(self, observation: np.ndarray) -> np.ndarray | None:
        """The expert's decision, or None where the expert stretches the period or finds no plan."""
        state, target = decode_observation(observation, self.speed_scale)
        if self._holds(state, target):
            self.counts.hold_labels += 1
            return np.zeros(self.continuation.config.n_basis)
        plan = self._plan(self.expert.planner, state, target, None)
        if not plan.success:
            self.counts.skipped_failed += 1
            return None
        if abs(plan.period - self.period) > 1e-9:
            self.counts.skipped_stretched += 1
            return None
        self.counts.expert_labels += 1
        return self._normalise(plan.coefficients)

    def continuation_label(self, observation: np.ndarray, learner_action: np.ndarray) -> np.ndarray | None:
        """The solution nearest to the learner's action; None where Gauss-Newton does not converge from it."""
        state, target = decode_observation(observation, self.speed_scale)
        if self._holds(state, target):
            self.counts.hold_labels += 1
            return np.zeros(self.continuation.config.n_basis)
        previous = np.asarray(learner_action, dtype=np.float64) * self.scale
        plan = self._plan(self.continuation, state, target, previous)
        if not plan.success or plan.via:
            self.counts.continuation_failures += 1
            return None
        self.counts.continuation_labels += 1
        return self._normalise(plan.coefficients)


# ----------------------------------------------------------------------------- learner


def make_learner(seed: int) -> SAC:
    """An SB3 SAC whose actor is the cycle-level policy; its critic is kept small for the repository."""
    env = make_cycle_env()
    return SAC(
        "MlpPolicy", env, seed=seed, device="cpu", buffer_size=1, learning_starts=0,
        policy_kwargs={"net_arch": NET_ARCH},
    )  # fmt: skip


def _squashed_mean(model: SAC, obs: torch.Tensor) -> torch.Tensor:
    mean, _, _ = model.policy.actor.get_action_dist_params(obs)
    return torch.tanh(mean)  # SAC's deterministic action, in the env's [-1, 1] box


def learner_actions(model: SAC, observations: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        obs = torch.as_tensor(np.atleast_2d(observations), dtype=torch.float32)
        return _squashed_mean(model, obs).numpy().astype(np.float64)


def imitation_loss(model: SAC, observations: np.ndarray, labels: np.ndarray) -> float:
    """Mean squared error of the learner's deterministic action against the labels (normalised units)."""
    prediction = learner_actions(model, observations)
    return float(np.mean((prediction - np.clip(labels, -LABEL_LIMIT, LABEL_LIMIT)) ** 2))


def train_actor(
    model: SAC, observations: np.ndarray, labels: np.ndarray, epochs: int, seed: int, lr: float = 1e-3, batch: int = 128
) -> float:
    """Regress the actor's ``tanh(mean)`` on the labels with Adam; returns the last epoch's training loss."""
    generator = torch.Generator().manual_seed(seed)
    obs = torch.as_tensor(observations, dtype=torch.float32)
    target = torch.as_tensor(np.clip(labels, -LABEL_LIMIT, LABEL_LIMIT), dtype=torch.float32)
    actor = model.policy.actor
    optimizer = torch.optim.Adam(actor.parameters(), lr=lr)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=max(epochs, 1), eta_min=lr * 0.02)
    actor.train()
    loss_value = math.nan
    for _ in range(epochs):
        order = torch.randperm(obs.shape[0], generator=generator)
        total = 0.0
        for start in range(0, obs.shape[0], batch):
            idx = order[start : start + batch]
            loss = torch.mean((_squashed_mean(model, obs[idx]) - target[idx]) ** 2)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            total += float(loss.detach()) * idx.numel()
        schedule.step()
        loss_value = total / obs.shape[0]
    actor.eval()
    return loss_value


# ----------------------------------------------------------------------------- data


@dataclass
class Dataset:
    observations: np.ndarray
    labels: np.ndarray

    @classmethod
    def empty(cls, n_obs: int = 12, n_basis: int = 8) -> Dataset:
        return cls(np.zeros((0, n_obs), np.float32), np.zeros((0, n_basis)))

    def extend(self, observations: list[np.ndarray], labels: list[np.ndarray]) -> None:
        if observations:
            self.observations = np.concatenate([self.observations, np.asarray(observations, np.float32)])
            self.labels = np.concatenate([self.labels, np.asarray(labels, np.float64)])

    def __len__(self) -> int:
        return int(self.observations.shape[0])


def collect(
    teacher: Teacher,
    tasks: list[Task],
    model: SAC | None,
    beta: float,
    cycles: int,
    labels: str,
    rng: np.random.Generator,
) -> tuple[list[np.ndarray], list[np.ndarray], int]:
    """Roll out a beta-mixture of expert and learner in the cycle env and label every cycle start.

    Per cycle the expert's action is executed with probability ``beta`` (where it has
    one), else the learner's. ``labels`` is ``"expert"`` (the expert's own choice) or
    ``"continuation"`` (warm-started from the learner, falling back to the expert's).
    An episode without a learner stops at the first state the expert cannot label.
    Returns the observations, their labels and the cycle-env steps taken.
    """
    env = make_cycle_env()
    observations, targets, steps = [], [], 0
    for i, task in enumerate(tasks):
        obs, _ = env.reset(seed=i, options=task.options())
        for _ in range(cycles):
            expert = teacher.expert_label(obs)
            learner = None if model is None else learner_actions(model, obs)[0]
            label = expert
            if labels == "continuation" and learner is not None:
                continued = teacher.continuation_label(obs, learner)
                label = continued if continued is not None else expert
            if label is not None:
                observations.append(obs.copy())
                targets.append(label)
            if model is None and expert is not None and not np.any(expert):
                break  # the expert holds still from here on: one hold label per episode
            use_expert = expert is not None and (learner is None or rng.random() < beta)
            if not use_expert and learner is None:
                break
            action = expert if use_expert else learner
            obs, _, _, _, _ = env.step(np.asarray(action, dtype=np.float32))
            steps += 1
    env.close()
    return observations, targets, steps


def held_out_states(n: int) -> list[np.ndarray]:
    """Cycle-start observations of ``development_tasks(n, HELD_OUT_SEED)``: no training draw uses this seed."""
    env = make_cycle_env()
    states = []
    for i, task in enumerate(development_tasks(n, HELD_OUT_SEED)):
        obs, _ = env.reset(seed=i, options=task.options())
        states.append(obs)
    env.close()
    return states


# ----------------------------------------------------------------------------- measurement


def dev_evaluation(model: SAC, n_tasks: int) -> dict[str, float]:
    """The learning-curve point: the harness on ``Underactuated2R-v0``, development suite."""
    agent = CycleAgent(model, None, {"level": "cycle", "env_kwargs": ENV_KWARGS})
    summary = evaluate_policy(agent, development_tasks(n_tasks, DEV_SUITE_SEED), env_kwargs=agent.env_kwargs).summary
    return {"dev_success_rate": summary["success_rate"], "dev_final_error_median": summary["final_error_median"]}


def tolerance_table(folder: Path, n_tasks: int, seed: int = EVALUATION_SEED) -> dict[str, Any]:
    """Success and median convergence time at each tolerance, on ``Underactuated2R-v0`` via ``SB3Agent.load``."""
    agent = SB3Agent.load(folder)
    result = evaluate_policy(agent, random_suite(n_tasks, seed), env_kwargs=agent.env_kwargs, keep_trajectories=True)
    return tolerance_summary(result, seed)


def tolerance_summary(result: Any, seed: int = EVALUATION_SEED) -> dict[str, Any]:
    """``tolerance_table``'s numbers from an ``EvaluationResult`` kept with its trajectories."""
    n_tasks = len(result.records)
    rows = []
    for pos, vel in TOLERANCES:
        times = [
            convergence_time(r.times, np.asarray(inside_tolerance(r.states, r.task.target, pos, vel)))
            for r in result.records
        ]
        done = [t for t in times if not math.isnan(t)]
        rows.append({
            "pos_tol": pos, "vel_tol": vel, "success_rate": len(done) / len(times),
            "convergence_time_median": float(np.median(done)) if done else math.nan,
        })  # fmt: skip
    errors = [r.metrics.final_error for r in result.records]
    speeds = [r.metrics.final_speed for r in result.records]
    start = [float(np.max(np.abs(r.task.initial_error))) for r in result.records]
    return {
        "tolerances": rows,
        "final_error_median": float(np.median(errors)),
        "final_speed_median": float(np.median(speeds)),
        "start_error_median": float(np.median(start)),
        "n": n_tasks,
        "seed": seed,
    }


def one_cycle_error(observation: np.ndarray, action: np.ndarray) -> float:
    """``max |e|`` after one cycle of ``action`` from the state of ``observation`` in the cycle env."""
    state, target = decode_observation(observation)
    env = make_cycle_env()
    env.reset(seed=0, options={"initial_state": list(state), "target": list(target)})
    _, _, _, _, info = env.step(np.asarray(action, dtype=np.float32))
    env.close()
    return float(np.max(np.abs(info["error"])))


def held_out_evidence(model: SAC, teacher: Teacher, observations: list[np.ndarray]) -> dict[str, float]:
    """How far the learner's held-out actions lie from a solution, and the cycle-end error that costs.

    At each held-out cycle start with an expert label: the squared error against the
    expert's label and against the solution nearest to the learner's action, and the
    one-cycle end error of the learner's action and of the expert's own label (the floor).
    """
    rows = []
    for obs in observations:
        expert = teacher.expert_label(obs)
        if expert is None:
            continue
        learner = learner_actions(model, obs)[0]
        nearest = teacher.continuation_label(obs, learner)
        rows.append((
            float(np.mean((learner - expert) ** 2)),
            math.nan if nearest is None else float(np.mean((learner - nearest) ** 2)),
            one_cycle_error(obs, learner),
            one_cycle_error(obs, expert),
        ))  # fmt: skip
    table = np.asarray(rows)
    nearest = table[:, 1][np.isfinite(table[:, 1])]
    return {
        "states": len(rows),
        "mse_vs_expert_label": float(np.mean(table[:, 0])),
        "mse_vs_nearest_solution": float(np.mean(nearest)) if nearest.size else math.nan,
        "nearest_solution_found": float(nearest.size / len(rows)),
        "one_cycle_error_median": float(np.median(table[:, 2])),
        "expert_one_cycle_error_median": float(np.median(table[:, 3])),
        "expert_one_cycle_error_max": float(np.max(table[:, 3])),
    }


# ----------------------------------------------------------------------------- folders


def write_curve(path: Path, rows: list[dict[str, Any]]) -> None:
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def save_agent(model: SAC, output: Path, config: dict[str, Any], curve: list[dict[str, Any]]) -> None:
    """``model.zip``, ``config.yml`` and ``evaluations.csv``: a folder ``SB3Agent.load`` reads."""
    output.mkdir(parents=True, exist_ok=True)
    model.save(output / "model.zip", exclude=["replay_buffer", "env"])
    base = {"algo": "sac", "level": "cycle", "env_id": CYCLE_ENV_ID, "env_kwargs": dict(ENV_KWARGS)}
    (output / "config.yml").write_text(yaml.safe_dump({**base, **config}, sort_keys=False))
    write_curve(output / "evaluations.csv", curve)


class Clock:
    """Wall and CPU time of this process, added to what earlier runs of the same folder spent."""

    def __init__(self, wall: float = 0.0, cpu: float = 0.0) -> None:
        self.offset = (wall, cpu)
        self.start = (time.perf_counter(), time.process_time())

    def wall(self) -> float:
        return self.offset[0] + time.perf_counter() - self.start[0]

    def cpu(self) -> float:
        return self.offset[1] + time.process_time() - self.start[1]


def _budget(dataset: Dataset, counts: LabelCounts, steps: int, clock: Clock) -> dict[str, Any]:
    return {
        "labels": len(dataset),
        "planner_calls": counts.planner_calls,
        "planner_time_s": round(counts.planner_time_s, 1),
        "cycle_env_steps": steps,
        "wall_time_s": round(clock.wall(), 1),
        "cpu_time_s": round(clock.cpu(), 1),
    }


# ----------------------------------------------------------------------------- BC


@dataclass
class Sizes:
    """The run's sizes; the defaults are the committed run, ``--quick`` the smoke run."""

    bc_tasks: int = 1400
    bc_epochs: int = 600
    bc_blocks: int = 4
    dagger_start_tasks: int = 300
    dagger_iterations: int = 4
    dagger_tasks: int = 60
    dagger_cycles: int = 6
    dagger_epochs: int = 200
    dev_tasks: int = 20
    held_out: int = 100
    eval_tasks: int = 100

    @classmethod
    def quick(cls) -> Sizes:
        return cls(8, 20, 2, 6, 2, 3, 3, 10, 2, 4, 3)


def run_bc(output: Path, sizes: Sizes, seed: int = 0, command: str = "") -> dict[str, Any]:
    """Label the expert's own trajectories on development tasks, then regress; labels cached in ``checkpoints/``."""
    torch.manual_seed(seed)
    clock = Clock()
    teacher = Teacher()
    cache = output / "checkpoints" / "bc_data.npz"
    if cache.is_file():
        with np.load(cache) as data:
            dataset = Dataset(data["observations"], data["labels"])
            counts = LabelCounts(**json.loads(str(data["counts"])))
            steps = int(data["steps"])
            clock = Clock(float(data["wall"]), float(data["cpu"]))
    else:
        tasks = development_tasks(sizes.bc_tasks, BC_TASK_SEED)
        obs, labels, steps = collect(teacher, tasks, None, 1.0, 10, "expert", np.random.default_rng(seed))
        dataset = Dataset.empty()
        dataset.extend(obs, labels)
        counts = teacher.counts
        cache.parent.mkdir(parents=True, exist_ok=True)
        np.savez(
            cache, observations=dataset.observations, labels=dataset.labels, steps=steps,
            counts=json.dumps(dataclasses.asdict(counts)), wall=clock.wall(), cpu=clock.cpu(),
        )  # fmt: skip
    held_obs = held_out_states(sizes.held_out)
    held_teacher = Teacher()  # its planner calls are measurement, not the training budget
    held = [(o, held_teacher.expert_label(o)) for o in held_obs]
    held = [(o, a) for o, a in held if a is not None]
    held_x, held_y = np.asarray([o for o, _ in held]), np.asarray([a for _, a in held])
    model = make_learner(seed)
    curve = []
    per_block = max(sizes.bc_epochs // sizes.bc_blocks, 1)
    for block in range(sizes.bc_blocks):
        train_loss = train_actor(model, dataset.observations, dataset.labels, per_block, seed * 1000 + block)
        curve.append({
            "epochs": per_block * (block + 1), "labels": len(dataset), "env_steps": steps,
            "train_loss": train_loss, "held_out_loss": imitation_loss(model, held_x, held_y),
            **dev_evaluation(model, sizes.dev_tasks), "wall_time_s": round(clock.wall(), 1),
        })  # fmt: skip
    evidence = held_out_evidence(model, held_teacher, held_obs)
    config = {
        "seed": seed,
        "method": "behaviour cloning on the expert's own trajectories (expert labels)",
        "hyperparams": {"net_arch": NET_ARCH, "optimizer": "Adam", "lr": 1e-3, "batch": 128, "epochs": sizes.bc_epochs},
        "sizes": dataclasses.asdict(sizes),
        "label_counts": dataclasses.asdict(counts),
        "budget": _budget(dataset, counts, steps, clock),
        "held_out": evidence,
        "command": command,
        "git_commit": git_commit(),
    }
    save_agent(model, output, config, curve)
    return config


# ----------------------------------------------------------------------------- DAgger


def latest_iteration(checkpoints: Path) -> int | None:
    found = [int(p.stem.removeprefix("iter_")) for p in checkpoints.glob("iter_*.npz")]
    return max(found) if found else None


def save_checkpoint(checkpoints: Path, iteration: int, model: SAC, dataset: Dataset, state: dict[str, Any]) -> None:
    """The dataset, counters and curve as ``iter_<k>.npz`` and the weights as ``iter_<k>.zip``; older ones go."""
    checkpoints.mkdir(parents=True, exist_ok=True)
    model.save(checkpoints / f"iter_{iteration:03d}.zip", exclude=["replay_buffer", "env"])
    np.savez(
        checkpoints / f"iter_{iteration:03d}.npz",
        observations=dataset.observations, labels=dataset.labels, state=json.dumps(state),
    )  # fmt: skip
    for path in checkpoints.glob("iter_*"):
        if path.stem != f"iter_{iteration:03d}":
            path.unlink()


def run_dagger(
    output: Path, sizes: Sizes, labels: str = "continuation", seed: int = 0, command: str = "", fresh: bool = False
) -> dict[str, Any]:
    """DAgger: iteration 0 is BC on expert rollouts, then learner rollouts (beta = 0.5^k), labels, aggregate, retrain.

    Checkpoints after each iteration; a rerun with the same ``output`` resumes after the newest.
    Returns the config written, with ``iterations_run`` (the iterations this call did).
    """
    if labels not in ("continuation", "expert"):
        raise ValueError(f"labels must be one of ('continuation', 'expert'), got {labels!r}")
    torch.manual_seed(seed)
    checkpoints = output / "checkpoints"
    done = None if fresh else latest_iteration(checkpoints)
    teacher = Teacher()
    if done is None:
        model, dataset, counts, steps, curve, clock = make_learner(seed), Dataset.empty(), LabelCounts(), 0, [], Clock()
    else:
        with np.load(checkpoints / f"iter_{done:03d}.npz") as data:
            dataset = Dataset(data["observations"], data["labels"])
            state = json.loads(str(data["state"]))
        model = SAC.load(checkpoints / f"iter_{done:03d}.zip", env=make_cycle_env(), device="cpu")
        counts, steps, curve = LabelCounts(**state["counts"]), state["steps"], state["curve"]
        clock = Clock(state["wall"], state["cpu"])
    held_obs = held_out_states(sizes.held_out)
    run = []
    for iteration in range(0 if done is None else done + 1, sizes.dagger_iterations + 1):
        teacher.counts = LabelCounts()
        rng = np.random.default_rng([seed, iteration])
        if iteration == 0:
            tasks = development_tasks(sizes.dagger_start_tasks, DAGGER_TASK_SEED)
            obs, new, n = collect(teacher, tasks, None, 1.0, 10, "expert", rng)
        else:
            tasks = development_tasks(sizes.dagger_tasks, DAGGER_TASK_SEED + iteration)
            beta = 0.5**iteration
            obs, new, n = collect(teacher, tasks, model, beta, sizes.dagger_cycles, labels, rng)
        dataset.extend(obs, new)
        counts.add(teacher.counts)
        steps += n
        train_loss = train_actor(
            model, dataset.observations, dataset.labels, sizes.dagger_epochs, seed * 1000 + iteration
        )
        curve.append({
            "iteration": iteration, "labels": len(dataset), "planner_calls": counts.planner_calls, "env_steps": steps,
            "train_loss": train_loss, **dev_evaluation(model, sizes.dev_tasks), "wall_time_s": round(clock.wall(), 1),
        })  # fmt: skip
        state = {
            "counts": dataclasses.asdict(counts),
            "steps": steps,
            "curve": curve,
            "wall": clock.wall(),
            "cpu": clock.cpu(),
        }
        save_checkpoint(checkpoints, iteration, model, dataset, state)
        run.append(iteration)
    evidence = held_out_evidence(model, Teacher(), held_obs)
    config = {
        "seed": seed,
        "method": f"DAgger, {labels} labels, beta = 0.5^iteration, iteration 0 = BC on expert rollouts",
        "labels": labels,
        "hyperparams": {
            "net_arch": NET_ARCH,
            "optimizer": "Adam",
            "lr": 1e-3,
            "batch": 128,
            "epochs_per_iteration": sizes.dagger_epochs,
        },
        "sizes": dataclasses.asdict(sizes),
        "label_counts": dataclasses.asdict(counts),
        "budget": _budget(dataset, counts, steps, clock),
        "held_out": evidence,
        "command": command,
        "git_commit": git_commit(),
    }
    save_agent(model, output, config, curve)
    return {**config, "iterations_run": run}


# ----------------------------------------------------------------------------- results


def results_markdown(rows: dict[str, dict[str, Any]], configs: dict[str, dict[str, Any]], command: str) -> str:
    names = list(rows)
    lines = [
        "# Imitation of the expert at the cycle level",
        "",
        f"`{command}`; every policy loaded with `SB3Agent.load` and run on `Underactuated2R-v0` by",
        f"`evaluate_policy` on `random_suite({rows[names[0]]['n']}, seed={rows[names[0]]['seed']})` (10 s).",
        "",
        "## Success at each tolerance",
        "",
        "| policy | " + " | ".join(f"{p:g} rad, {v:g} rad/s" for p, v in TOLERANCES) + " | median final error (rad) |",
        "|---|" + "---:|" * (len(TOLERANCES) + 1),
    ]
    for name in names:
        cells = [f"{100 * t['success_rate']:.0f} %" for t in rows[name]["tolerances"]]
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {rows[name]['final_error_median']:.3g} |")
    start = rows[names[0]]["start_error_median"]
    lines += ["", f"Median start error: {start:.3g} rad.", "", "## Labels and budget", ""]
    lines += [
        "| policy | labels | planner calls | expert labels | continuation labels | continuation failures "
        "| stretched (skipped) | no plan (skipped) | clipped | wall (s) | CPU (s) |",
        "|---|" + "---:|" * 10,
    ]
    for name in names:
        c, b = configs[name]["label_counts"], configs[name]["budget"]
        lines.append(
            f"| {name} | {b['labels']} | {c['planner_calls']} | {c['expert_labels']} | {c['continuation_labels']} "
            f"| {c['continuation_failures']} | {c['skipped_stretched']} | {c['skipped_failed']} | {c['clipped']} "
            f"| {b['wall_time_s']:.0f} | {b['cpu_time_s']:.0f} |"
        )
    lines += ["", "## Held-out states: label error and what it costs in one cycle", ""]
    lines += [
        "| policy | states | MSE vs expert label | MSE vs nearest solution | nearest found "
        "| one-cycle error, learner (median, rad) | one-cycle error, expert label (median / max, rad) |",
        "|---|" + "---:|" * 6,
    ]
    for name in names:
        h = configs[name]["held_out"]
        lines.append(
            f"| {name} | {h['states']} | {h['mse_vs_expert_label']:.3g} | {h['mse_vs_nearest_solution']:.3g} "
            f"| {100 * h['nearest_solution_found']:.0f} % | {h['one_cycle_error_median']:.3g} "
            f"| {h['expert_one_cycle_error_median']:.2g} / {h['expert_one_cycle_error_max']:.2g} |"
        )
    return "\n".join(lines)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smoke sizes, written under --output-root")
    parser.add_argument("--output-root", type=Path, default=MODELS, help="folder of bc_cycle/ and dagger_cycle/")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--fresh", action="store_true", help="ignore DAgger checkpoints")
    parser.add_argument("--no-results", action="store_true", help="do not write benchmarks/results/imitation.*")
    args = parser.parse_args(argv)
    if args.quick and args.output_root == MODELS:
        parser.error("--quick needs --output-root (the committed folders are the full run)")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    torch.set_num_threads(1)
    sizes = Sizes.quick() if args.quick else Sizes()
    command = " ".join(["python baselines/imitation.py", *(sys.argv[1:] if argv is None else argv)])
    folders = {
        "BC (expert labels)": args.output_root / "bc_cycle" / f"seed{args.seed}",
        "DAgger (continuation labels)": args.output_root / "dagger_cycle" / f"seed{args.seed}",
        "DAgger (expert labels, ablation)": args.output_root
        / "dagger_cycle"
        / f"seed{args.seed}"
        / "checkpoints"
        / "expert_labels",
    }
    configs = {}
    names = list(folders)
    configs[names[0]] = run_bc(folders[names[0]], sizes, args.seed, command)
    configs[names[1]] = run_dagger(folders[names[1]], sizes, "continuation", args.seed, command, args.fresh)
    configs[names[2]] = run_dagger(folders[names[2]], sizes, "expert", args.seed, command, args.fresh)
    rows = {name: tolerance_table(folder, sizes.eval_tasks) for name, folder in folders.items()}
    for name in names:
        success = ", ".join(f"{t['success_rate']:.2f}" for t in rows[name]["tolerances"])
        print(
            f"{name}: success at {TOLERANCES} = {success}; median final error {rows[name]['final_error_median']:.3g} rad"
        )
    if not args.no_results:
        sys.path.insert(0, str(ROOT / "benchmarks"))
        from common import write_results  # benchmarks/common.py

        data = {"command": command, "evaluation": rows, "configs": configs}
        write_results("imitation", results_markdown(rows, configs, command), data)
    return 0


if __name__ == "__main__":
    sys.exit(main())
