"""The expert on a bench rig's imperfections: the goal conditions of a real arm, each on fresh tasks.

Usage::

    .venv/bin/python benchmarks/rig.py              # 100 tasks per condition
    .venv/bin/python benchmarks/rig.py --tasks 20   # a quicker look
    .venv/bin/python benchmarks/rig.py --workers 2  # the episodes on 2 local processes (--executor ray: Ray)

Every condition runs the expert as a user would put it on hardware: built with the
nominal model (``params=ArmParameters()``), told the loop delay where one is known
(``delay_steps``), nothing else; the rows "not told" leave the delay to its
identification (``identify_delay``, the default). The plant is perturbed with the wrappers of
``underactuated2r.envs.perturbations`` (``EncoderQuantization``, ``ActionDelay``,
``realistic_rig``) and env kwargs (``b2``, ``coulomb2``). Success is the project's strict
tolerance (0.01 rad, 0.05 rad/s, held to the end of the 10 s episode) on
``random_suite(n, seed=10000)``; episode ``i`` is reset with seed ``10000 + i``.

Writes ``benchmarks/results/rig.md`` and ``rig.json``.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym

import underactuated2r  # noqa: F401  (registers the env)
from underactuated2r import ENV_ID, SteeringExpert
from underactuated2r.envs.perturbations import EncoderQuantization, apply_perturbations, realistic_rig
from underactuated2r.evaluation import evaluate_policy
from underactuated2r.evaluation.executors import add_executor_arguments, describe_executor, executor_from_options
from underactuated2r.model import ArmParameters
from underactuated2r.tasks import EVALUATION_SEED, Task, random_suite

from common import warm_up_planner, write_results  # benchmarks/common.py: the script's own folder is on sys.path

NOMINAL = ArmParameters()
FRICTION = {"b2": 1e-3, "coulomb2": 1e-3}


@dataclass(frozen=True)
class Condition:
    """One rig condition: how the env is perturbed, what the expert is told, and the goal (None: reported only)."""

    name: str
    wrap: Callable[[gym.Env], gym.Env]
    env_kwargs: dict[str, float]
    delay_steps: int = 0
    goal: float | None = None


def conditions() -> list[Condition]:
    out = [
        Condition("exact state", lambda env: env, {}, goal=0.99),
        Condition("encoder 4096 counts, differenced speeds", lambda env: EncoderQuantization(env, 4096), {}, goal=0.9),
        Condition(
            "encoder 4096 counts, true speeds",
            lambda env: EncoderQuantization(env, 4096, differenced_speeds=False),
            {},
        ),
        Condition("bearing friction b2 = coulomb2 = 1e-3, unknown", lambda env: env, FRICTION, goal=0.9),
    ]
    for steps in range(1, 6):
        out.append(
            Condition(
                f"action delay {steps} steps ({10 * steps} ms), told",
                lambda env, steps=steps: apply_perturbations(env, action_delay=steps),
                {},
                delay_steps=steps,
                goal=0.8 if steps == 3 else None,
            )
        )
    for steps in (3, 5):
        out.append(
            Condition(
                f"action delay {steps} steps ({10 * steps} ms), not told (identified)",
                lambda env, steps=steps: apply_perturbations(env, action_delay=steps),
                {},
            )
        )
    for scale in (0.95, 1.05):
        out.append(
            Condition(
                f"all: encoder, differenced speeds, friction, 30 ms delay told, m2 x {scale:g}",
                lambda env, scale=scale: realistic_rig(env, mass_scale=scale),
                {},
                delay_steps=3,
                goal=0.8,
            )
        )
    return out


def expert_factory(delay_steps: int) -> Callable[[gym.Env], SteeringExpert]:
    """The expert on the nominal model, told only the loop delay."""

    def make(env: gym.Env) -> SteeringExpert:
        return SteeringExpert.from_env(env, params=NOMINAL, delay_steps=delay_steps)

    return make


def env_factory(condition: Condition) -> Callable[[int, Task], gym.Env]:
    def make(index: int, task: Task) -> gym.Env:
        del index, task
        return condition.wrap(gym.make(ENV_ID, **condition.env_kwargs))

    return make


def fmt(value: float, spec: str) -> str:
    return "—" if value is None or (isinstance(value, float) and math.isnan(value)) else format(value, spec)


def markdown(rows: list[dict[str, Any]], n_tasks: int, executor: dict[str, Any], wall_s: float) -> str:
    lines = [
        "# The expert on a bench rig",
        "",
        f"`random_suite({n_tasks}, seed={EVALUATION_SEED})` per condition, 10 s episodes; success at 0.01 rad and",
        "0.05 rad/s held to the end. The expert has the nominal model and is told only the loop delay",
        f"(`delay_steps`). Executor: {executor['executor']} ({executor['workers']} workers); wall time"
        f" {wall_s / 60:.1f} min.",
        "",
        "| condition | success | goal | median convergence (s) | median final error (rad) | p90 final error (rad) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for row in rows:
        goal = row["goal"]
        if goal is None:
            verdict = "—"
        else:
            verdict = f"≥ {100 * goal:.0f} %" + (" ✓" if row["success_rate"] >= goal else " ✗")
        lines.append(
            f"| {row['condition']} | {100 * row['success_rate']:.0f} % | {verdict} "
            f"| {fmt(row['convergence_time_median'], '.2f')} | {fmt(row['final_error_median'], '.2e')} "
            f"| {fmt(row['final_error_p90'], '.2e')} |"
        )
    short = [r for r in rows if r["goal"] is not None and r["success_rate"] < r["goal"]]
    lines += ["", "Conditions short of their goal: " + (", ".join(
        f"{r['condition']} ({100 * (r['goal'] - r['success_rate']):.0f} points short)" for r in short
    ) if short else "none") + "."]  # fmt: skip
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=100, help="tasks per condition (default 100)")
    add_executor_arguments(parser)
    args = parser.parse_args(argv)
    if args.tasks < 1:
        parser.error("--tasks must be >= 1")
    executor = executor_from_options(args.executor, args.workers)
    warm_up_planner()
    tasks = random_suite(args.tasks, seed=EVALUATION_SEED)
    rows = []
    started = time.perf_counter()
    for condition in conditions():
        t0 = time.perf_counter()
        result = evaluate_policy(
            expert_factory(condition.delay_steps), tasks, env_factory=env_factory(condition), executor=executor
        )
        errors = sorted(r.metrics.final_error for r in result.records)
        row = {
            "condition": condition.name,
            "delay_steps": condition.delay_steps,
            "env_kwargs": condition.env_kwargs,
            "goal": condition.goal,
            **result.summary,
            "final_error_p90": float(errors[min(len(errors) - 1, int(0.9 * len(errors)))]),
            "wall_s": round(time.perf_counter() - t0, 1),
        }
        rows.append(row)
        print(f"{condition.name}: success {row['success_rate']:.2f} ({row['wall_s']:.0f} s)", flush=True)
    wall = time.perf_counter() - started
    described = describe_executor(executor)
    write_results(
        "rig",
        markdown(rows, args.tasks, described, wall),
        {"tasks": args.tasks, "seed": EVALUATION_SEED, "executor": described, "wall_s": wall, "rows": rows},
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
