"""Behaviour cloning and DAgger from the steering expert at the torque level, with the cycle phase observed.

    python baselines/imitation_torque.py --seeds 0 1 2 3 4   # bc_phase/ and dagger_phase/, then the results
    python baselines/imitation_torque.py --quick --output-root /tmp/x   # smoke sizes

The learner is the actor of an SB3 ``SAC("MlpPolicy", CyclePhaseObservation(env))``: one
torque per control step from the standard observation, the observation at the start of
the current cycle, and the phase in the cycle (``underactuated2r.envs.phase``). Its
deterministic action ``tanh(mean)`` is regressed with Adam on the expert's torques.

The teacher is ``SteeringExpert`` with its period held at the learner's cycle length
(``max_period_factor=1``) and a failed plan braking for a whole period, so its cycles
start exactly where the learner's clock says they do. It runs beside the learner on the
states the rollout actually visits, plans at each cycle start from them, and labels every
step with the torque it would apply there. DAgger executes the expert's torque with
probability beta = 0.5^iteration per step and the learner's otherwise; iteration 0 is
behaviour cloning on the expert's own rollouts. Steps whose expert cycle is not aligned
with the clock are not labelled, and are counted.

Tasks come from ``random_suite(n, seed)`` with seeds below 10 000; the agents are scored
through ``SB3Agent.load`` (a ``PhaseAgent``) on ``Underactuated2R-v0`` on
``random_suite(100, seed=10000)`` at four tolerances, into
``benchmarks/results/imitation_torque.{md,json}``. Each DAgger iteration checkpoints; a
rerun resumes after the newest, and a finished seed is not retrained.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import yaml
from stable_baselines3 import SAC

from underactuated2r import ENV_ID, SteeringExpert
from underactuated2r.control.planner import PlannerConfig
from underactuated2r.envs.phase import CyclePhaseObservation
from underactuated2r.evaluation import evaluate_policy
from underactuated2r.evaluation.agents import PhaseAgent
from underactuated2r.tasks import Task

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from imitation import (  # noqa: E402  (baselines/imitation.py, a script beside this one)
    TOLERANCES,
    Clock,
    development_tasks,
    git_commit,
    imitation_loss,
    learner_actions,
    tolerance_table,
    train_actor,
    write_curve,
)

MODELS = HERE / "models"
#: The learner's cycle: the expert's default period at the standard dt.
PERIOD_STEPS = 100
NET_ARCH = {"pi": [256, 256], "qf": [64, 64]}
BC_TASK_SEED = 20
DAGGER_TASK_SEED = 400
HELD_OUT_SEED = 2100
DEV_SUITE_SEED = 1000


@dataclass
class Sizes:
    """The run's sizes; the defaults are the committed run, ``quick()`` the smoke run."""

    episode_steps: int = 400
    bc_tasks: int = 400
    dagger_iterations: int = 4
    dagger_tasks: int = 60
    epochs: int = 60
    held_out_tasks: int = 20
    dev_tasks: int = 10
    eval_tasks: int = 100

    @classmethod
    def quick(cls) -> Sizes:
        return cls(60, 3, 1, 2, 2, 2, 1, 2)


@dataclass
class StepCounts:
    """What the rollouts produced: env steps, labels, and the steps left unlabelled."""

    env_steps: int = 0
    labels: int = 0
    unaligned: int = 0
    planner_calls: int = 0

    def add(self, other: StepCounts) -> None:
        for field in dataclasses.fields(self):
            setattr(self, field.name, getattr(self, field.name) + getattr(other, field.name))


def make_env() -> gym.Env:
    return CyclePhaseObservation(gym.make(ENV_ID), PERIOD_STEPS)


def make_teacher(env: gym.Env) -> SteeringExpert:
    """The expert on the learner's clock: fixed period, a failed plan brakes for one whole period."""
    period = PERIOD_STEPS * env.unwrapped.dt
    return SteeringExpert.from_env(
        env,
        period=period,
        planner_config=PlannerConfig(max_period_factor=1.0),
        brake_time=period,
        objective="effort",
    )


def make_learner(seed: int) -> SAC:
    """An SB3 SAC whose actor is the torque-level policy; its critic is kept small for the repository."""
    return SAC(
        "MlpPolicy", make_env(), seed=seed, device="cpu", buffer_size=1, learning_starts=0,
        policy_kwargs={"net_arch": NET_ARCH},
    )  # fmt: skip


def aligned(teacher: SteeringExpert, step: int) -> bool:
    """True while the expert's current cycle (or hold) began on the learner's clock."""
    cycles = teacher.diagnostics["cycles"]
    if not cycles or teacher.diagnostics.get("mode") == "hold":
        return True
    start_step = round(cycles[-1]["start_time"] / teacher.dt)
    return start_step % PERIOD_STEPS == 0 and step - start_step < PERIOD_STEPS


def rollout(
    tasks: list[Task], model: SAC | None, beta: float, steps: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, StepCounts]:
    """Run a per-step beta-mixture of expert and learner; label every aligned step with the expert's torque."""
    env = make_env()
    observations, labels, counts = [], [], StepCounts()
    for i, task in enumerate(tasks):
        obs, _ = env.reset(seed=i, options=task.options())
        teacher = make_teacher(env)
        teacher.reset()
        for step in range(steps):
            plain = obs[:12]
            expert_action, _ = teacher.predict(plain, episode_start=np.array([step == 0]))
            if aligned(teacher, step):
                observations.append(obs.copy())
                labels.append(np.asarray(expert_action, dtype=np.float64).reshape(-1))
            else:
                counts.unaligned += 1
            use_expert = model is None or rng.random() < beta
            action = expert_action if use_expert else learner_actions(model, obs)[0]
            obs, _, _, _, _ = env.step(np.asarray(action, dtype=np.float32).reshape(1))
            counts.env_steps += 1
        counts.planner_calls += len(teacher.diagnostics["cycles"])
    env.close()
    counts.labels = len(labels)
    return np.asarray(observations, np.float32).reshape(-1, 26), np.asarray(labels).reshape(-1, 1), counts


def dev_evaluation(model: SAC, n_tasks: int) -> dict[str, float]:
    """The learning-curve point: the harness on ``Underactuated2R-v0``, development suite."""
    agent = PhaseAgent(model, None, {"level": "phase", "period_steps": PERIOD_STEPS})
    summary = evaluate_policy(agent, development_tasks(n_tasks, DEV_SUITE_SEED)).summary
    return {"dev_success_rate": summary["success_rate"], "dev_final_error_median": summary["final_error_median"]}


def save_agent(model: SAC, output: Path, config: dict[str, Any], curve: list[dict[str, Any]]) -> None:
    """``model.zip``, ``config.yml`` and ``evaluations.csv``: a folder ``SB3Agent.load`` reads."""
    output.mkdir(parents=True, exist_ok=True)
    model.save(output / "model.zip", exclude=["replay_buffer", "env"])
    base = {"algo": "sac", "level": "phase", "period_steps": PERIOD_STEPS, "env_id": ENV_ID, "env_kwargs": {}}
    (output / "config.yml").write_text(yaml.safe_dump({**base, **config}, sort_keys=False))
    write_curve(output / "evaluations.csv", curve)


def run(output: Path, sizes: Sizes, dagger: bool, seed: int, command: str) -> dict[str, Any]:
    """BC (iteration 0 only) or DAgger into ``output``; resumes from its checkpoints, returns the config."""
    if (output / "config.yml").is_file() and (output / "model.zip").is_file():
        return yaml.safe_load((output / "config.yml").read_text())
    torch.manual_seed(seed)
    checkpoints = output / "checkpoints"
    last = max((int(p.stem.removeprefix("iter_")) for p in checkpoints.glob("iter_*.npz")), default=None)
    if last is None:
        model, counts, curve, clock = make_learner(seed), StepCounts(), [], Clock()
        observations, labels = np.zeros((0, 26), np.float32), np.zeros((0, 1))
    else:
        with np.load(checkpoints / f"iter_{last:03d}.npz") as data:
            observations, labels, state = data["observations"], data["labels"], json.loads(str(data["state"]))
        model = SAC.load(checkpoints / f"iter_{last:03d}.zip", env=make_env(), device="cpu")
        counts, curve, clock = StepCounts(**state["counts"]), state["curve"], Clock(state["wall"], state["cpu"])
    held_x, held_y, _ = rollout(
        development_tasks(sizes.held_out_tasks, HELD_OUT_SEED), None, 1.0, sizes.episode_steps, np.random.default_rng(0)
    )
    iterations = sizes.dagger_iterations if dagger else 0
    for iteration in range(0 if last is None else last + 1, iterations + 1):
        rng = np.random.default_rng([seed, iteration])
        if iteration == 0:
            tasks = development_tasks(sizes.bc_tasks, BC_TASK_SEED)
            new_x, new_y, new_counts = rollout(tasks, None, 1.0, sizes.episode_steps, rng)
        else:
            tasks = development_tasks(sizes.dagger_tasks, DAGGER_TASK_SEED + iteration)
            new_x, new_y, new_counts = rollout(tasks, model, 0.5**iteration, sizes.episode_steps, rng)
        observations, labels = np.concatenate([observations, new_x]), np.concatenate([labels, new_y])
        counts.add(new_counts)
        train_loss = train_actor(model, observations, labels, sizes.epochs, seed * 1000 + iteration, batch=512)
        curve.append({
            "iteration": iteration, "labels": len(labels), "env_steps": counts.env_steps,
            "train_loss": train_loss, "held_out_loss": imitation_loss(model, held_x, held_y),
            **dev_evaluation(model, sizes.dev_tasks), "wall_time_s": round(clock.wall(), 1),
            "cpu_time_s": round(clock.cpu(), 1),
        })  # fmt: skip
        checkpoints.mkdir(parents=True, exist_ok=True)
        model.save(checkpoints / f"iter_{iteration:03d}.zip", exclude=["replay_buffer", "env"])
        state = {"counts": dataclasses.asdict(counts), "curve": curve, "wall": clock.wall(), "cpu": clock.cpu()}
        np.savez(
            checkpoints / f"iter_{iteration:03d}.npz", observations=observations, labels=labels, state=json.dumps(state)
        )
        for path in checkpoints.glob("iter_*"):
            if path.stem != f"iter_{iteration:03d}":
                path.unlink()
    config = {
        "seed": seed,
        "method": (
            f"DAgger, expert torque labels, beta = 0.5^iteration per step, {iterations} iterations after BC"
            if dagger
            else "behaviour cloning on the expert's own rollouts (expert torque labels)"
        ),
        "hyperparams": {"net_arch": NET_ARCH, "optimizer": "Adam", "lr": 1e-3, "batch": 512, "epochs": sizes.epochs},
        "sizes": dataclasses.asdict(sizes),
        "counts": dataclasses.asdict(counts),
        "held_out_loss": curve[-1]["held_out_loss"],
        "budget": {
            "env_steps": counts.env_steps,
            "labels": len(labels),
            "wall_time_s": round(clock.wall(), 1),
            "cpu_time_s": round(clock.cpu(), 1),
        },
        "command": command,
        "git_commit": git_commit(),
    }
    save_agent(model, output, config, curve)
    return config


def results_markdown(
    rows: dict[str, list[dict[str, Any]]], configs: dict[str, list[dict[str, Any]]], command: str
) -> str:
    first = next(iter(rows.values()))[0]
    lines = [
        "# Imitation of the expert at the torque level, cycle phase observed",
        "",
        f"`{command}`; every seed loaded with `SB3Agent.load` (a `PhaseAgent`) and run on `Underactuated2R-v0`",
        f"by `evaluate_policy` on `random_suite({first['n']}, seed={first['seed']})` (10 s).",
        f"Median start error: {first['start_error_median']:.3g} rad.",
        "",
        "| policy | seed | "
        + " | ".join(f"{p:g} rad, {v:g} rad/s" for p, v in TOLERANCES)
        + " | median final error (rad) | held-out imitation loss | labels | env steps | CPU (s) |",
        "|---|---:|" + "---:|" * (len(TOLERANCES) + 5),
    ]
    for name, per_seed in rows.items():
        for row, config in zip(per_seed, configs[name], strict=True):
            cells = [f"{100 * t['success_rate']:.0f} %" for t in row["tolerances"]]
            budget = config["budget"]
            lines.append(
                f"| {name} | {config['seed']} | " + " | ".join(cells) + f" | {row['final_error_median']:.3g} "
                f"| {config['held_out_loss']:.3g} | {budget['labels']} | {budget['env_steps']} "
                f"| {budget['cpu_time_s']:.0f} |"
            )
    return "\n".join(lines)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--quick", action="store_true", help="smoke sizes, written under --output-root")
    parser.add_argument("--output-root", type=Path, default=MODELS, help="folder of bc_phase/ and dagger_phase/")
    parser.add_argument("--no-results", action="store_true", help="do not write benchmarks/results/imitation_torque.*")
    args = parser.parse_args(argv)
    if args.quick and args.output_root == MODELS:
        parser.error("--quick needs --output-root (the committed folders are the full run)")
    if any(not 0 <= seed < 30 for seed in args.seeds):
        parser.error("--seeds must lie in [0, 30)")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    torch.set_num_threads(1)
    sizes = Sizes.quick() if args.quick else Sizes()
    command = " ".join(["python baselines/imitation_torque.py", *(sys.argv[1:] if argv is None else argv)])
    names = {"bc_phase": False, "dagger_phase": True}
    rows: dict[str, list[dict[str, Any]]] = {name: [] for name in names}
    configs: dict[str, list[dict[str, Any]]] = {name: [] for name in names}
    for seed in args.seeds:
        for name, dagger in names.items():
            folder = args.output_root / name / f"seed{seed}"
            configs[name].append(run(folder, sizes, dagger, seed, command))
            rows[name].append(tolerance_table(folder, sizes.eval_tasks))
            success = ", ".join(f"{t['success_rate']:.2f}" for t in rows[name][-1]["tolerances"])
            print(f"{name} seed {seed}: success at {TOLERANCES} = {success}", flush=True)
    if not args.no_results:
        sys.path.insert(0, str(HERE.parent / "benchmarks"))
        from common import write_results  # benchmarks/common.py

        data = {"command": command, "evaluation": rows, "configs": configs}
        write_results("imitation_torque", results_markdown(rows, configs, command), data)
    return 0


if __name__ == "__main__":
    sys.exit(main())
