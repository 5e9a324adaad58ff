"""Benchmark of the reference expert.

Usage::

    .venv/bin/python benchmarks/expert.py            # full size: 200 random, 100 mismatch tasks
    .venv/bin/python benchmarks/expert.py --quick    # 20 and 10 tasks
    .venv/bin/python benchmarks/expert.py --workers 2   # the episodes on 2 local processes (--executor ray: Ray)

Writes to ``benchmarks/results/``: ``expert.md`` (summary), ``expert.csv`` (paper cases and
random suite), ``expert_mismatch.csv`` (identification on and off), ``planner.csv`` (one row
per planned cycle) and ``expert_case{1,2,3}.png``. Evaluation seeds are >= 10_000.
"""

from __future__ import annotations

import argparse
import csv
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import underactuated2r  # noqa: F401  (registers the env)
from underactuated2r import ENV_ID, SteeringExpert, model
from underactuated2r.control.planner import PlannerConfig
from underactuated2r.evaluation import EvaluationResult, evaluate_policy
from underactuated2r.evaluation.executors import add_executor_arguments, describe_executor, executor_from_options
from underactuated2r.model import ArmParameters
from underactuated2r.plotting import plot_trajectory
from underactuated2r.tasks import EVALUATION_SEED, Task, paper_cases, random_suite

from common import (  # benchmarks/common.py: the script's own folder is on sys.path
    csv_header,
    machine_record,
    warm_up_planner,
    write_results,
)

RESULTS = Path(__file__).resolve().parent / "results"
MISMATCH_FIELDS = ("m2", "l1", "lc2", "I2")


def mismatch_factory(seed: int) -> Callable[[int, Task], gym.Env]:
    """Plant ``i``: m2, l1, lc2, I2 each scaled by U[0.9, 1.1] drawn from ``default_rng(seed + i)``."""

    def make(i: int, task: Task) -> gym.Env:
        factors = np.random.default_rng(seed + i).uniform(0.9, 1.1, len(MISMATCH_FIELDS))
        plant = ArmParameters().scaled(**dict(zip(MISMATCH_FIELDS, factors, strict=True)))
        return gym.make(ENV_ID, params=plant)

    return make


def expert_factory(**kwargs: Any) -> Callable[[gym.Env], SteeringExpert]:
    # The expert keeps the nominal model even when the plant differs.
    return lambda env: SteeringExpert.from_env(env, params=ArmParameters(), **kwargs)


def cycle_rows(result: EvaluationResult, suite: str) -> list[dict[str, Any]]:
    rows = []
    for rec in result.records:
        for j, c in enumerate(rec.diagnostics.get("cycles", [])):
            rows.append({"suite": suite, "task": rec.task.name, "cycle": j, **c})
    return rows


def write_csv(path: Path, rows: list[dict[str, Any]], meta: dict[str, Any]) -> None:
    keys: list[str] = []
    for row in rows:
        keys += [k for k in row if k not in keys]
    with open(path, "w", newline="") as f:
        f.write(csv_header(meta))
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)


def plot_case(record: Any, path: Path, title: str) -> None:
    plot_trajectory(record.times, record.states, record.torques, record.task.target, path, title=title)


def fmt(v: float, spec: str = ".3g") -> str:
    return "nan" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="small run: 20 random and 10 mismatch tasks")
    parser.add_argument("--n-random", type=int, default=200)
    parser.add_argument("--n-mismatch", type=int, default=100)
    parser.add_argument("--out", type=Path, default=RESULTS)
    add_executor_arguments(parser)
    args = parser.parse_args()
    executor = executor_from_options(args.executor, args.workers)
    n_random, n_mismatch = (20, 10) if args.quick else (args.n_random, args.n_mismatch)
    args.out.mkdir(parents=True, exist_ok=True)
    meta = machine_record()
    started = time.perf_counter()
    progress = True

    warm_up_planner()

    # (a) paper cases, exact model, with trajectories; eta = 0.5 for comparison.
    paper = evaluate_policy(expert_factory(), paper_cases(), keep_trajectories=True, executor=executor)
    paper_eta = evaluate_policy(expert_factory(eta=0.5), paper_cases(), executor=executor)
    for i, rec in enumerate(paper.records, start=1):
        plot_case(rec, args.out / f"expert_case{i}.png", f"SteeringExpert, paper case {i}: {rec.task.name}")

    # (b) random suite, exact model.
    suite = random_suite(n_random, EVALUATION_SEED)
    exact = evaluate_policy(expert_factory(), suite, progress=progress, executor=executor)

    # (c) mismatch, identification on / off, same plants.
    mis_tasks = random_suite(n_mismatch, EVALUATION_SEED + 1)
    plants = mismatch_factory(EVALUATION_SEED + 2)
    mis_on = evaluate_policy(
        expert_factory(identify=True), mis_tasks, env_factory=plants, progress=progress, executor=executor
    )
    mis_off = evaluate_policy(
        expert_factory(identify=False), mis_tasks, env_factory=plants, progress=progress, executor=executor
    )

    # Files.
    rows = [{"suite": "paper", **r} for r in paper.rows()] + [{"suite": "random", **r} for r in exact.rows()]
    write_csv(args.out / "expert.csv", rows, meta)
    mrows = []
    for label, res in (("identify_on", mis_on), ("identify_off", mis_off)):
        for i, (row, rec) in enumerate(zip(res.rows(), res.records, strict=True)):
            factors = np.random.default_rng(EVALUATION_SEED + 2 + i).uniform(0.9, 1.1, len(MISMATCH_FIELDS))
            row.update({f"factor_{k}": v for k, v in zip(MISMATCH_FIELDS, factors, strict=True)})
            row["H_estimate"] = rec.diagnostics.get("H_estimate", math.nan)
            mrows.append({"suite": label, **row})
    write_csv(args.out / "expert_mismatch.csv", mrows, meta)
    cycles = (
        cycle_rows(paper, "paper")
        + cycle_rows(exact, "random")
        + cycle_rows(mis_on, "identify_on")
        + cycle_rows(mis_off, "identify_off")
    )
    write_csv(args.out / "planner.csv", cycles, meta)

    solve = np.array([c["solve_time"] for c in cycles]) * 1e3
    solved = np.array([c["success"] for c in cycles], dtype=bool)
    via = np.array([c["via"] for c in cycles], dtype=bool)
    clipped = sum(r.diagnostics.get("clipped_steps", 0) for res in (paper, exact, mis_on, mis_off) for r in res.records)
    elapsed = time.perf_counter() - started
    ran_on = describe_executor(executor)
    where = (
        f"one process; batch kernels split over up to {model.worker_threads()} threads"
        if executor is None
        else f"{ran_on['workers']} worker processes ({ran_on['executor']}), one batch thread each"
    )

    def summary_line(name: str, res: EvaluationResult) -> str:
        s = res.summary
        return (
            f"| {name} | {int(s['n'])} | {s['success_rate']:.3f} | {fmt(s['convergence_time_median'])} | "
            f"{fmt(s['convergence_time_p90'])} | {fmt(s['final_error_median'])} | {fmt(s['final_error_max'])} | "
            f"{fmt(s['peak_torque_median'])} |"
        )

    lines = [
        "# SteeringExpert benchmark",
        "",
        f"- wall time: {elapsed:.0f} s (machine and git commit at the end); executor: {ran_on['executor']}"
        f" ({ran_on['workers']} worker{'s' if ran_on['workers'] != 1 else ''})",
        "- env defaults: dt = 0.01 s, 8 RK4 substeps, torque limit 5 N m, 10 s episodes; expert defaults "
        "(objective time: each cycle at the shortest period whose peak torque fits "
        f"{PlannerConfig().time_torque_margin:g} x the limit; eta = 0, {PlannerConfig().n_basis} Legendre terms).",
        "",
        "## (a) Paper cases (exact model)",
        "",
        "| case | success | convergence time (s) | final error (rad) | final speed (rad/s) | peak torque (N m) |"
        " cycles | eta = 0.5: convergence time (s) | eta = 0.5: final error |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for rec, rec_eta in zip(paper.records, paper_eta.records, strict=True):
        m, me = rec.metrics, rec_eta.metrics
        lines.append(
            f"| {rec.task.name} | {m.success} | {fmt(m.convergence_time, '.2f')} | {fmt(m.final_error, '.2e')} | "
            f"{fmt(m.final_speed, '.2e')} | {fmt(m.peak_torque, '.2f')} | {len(rec.diagnostics['cycles'])} | "
            f"{fmt(me.convergence_time)} | {fmt(me.final_error)} |"
        )
    lines += [
        "",
        "Plots: `expert_case1.png`, `expert_case2.png`, `expert_case3.png`.",
        "",
        "## (b), (c) Suites",
        "",
        "| suite | n | success | conv. time median (s) | conv. time p90 (s) | final error median | final error max"
        " | peak torque median |",
        "|---|---|---|---|---|---|---|---|",
        summary_line(f"random, exact model (seed {EVALUATION_SEED})", exact),
        summary_line(f"mismatch ±10 % m2 l1 lc2 I2, identification on (seed {EVALUATION_SEED + 1})", mis_on),
        summary_line("same plants, identification off", mis_off),
        "",
        "## (d) Planning cost per cycle (all suites above)",
        "",
        f"- cycles planned: {solve.size}; solver success per cycle: {solved.mean():.3f} "
        f"(of which via an intermediate target: {via.mean():.3f})",
        f"- planning time: median {np.median(solve):.1f} ms, p95 {np.percentile(solve, 95):.1f} ms, "
        f"max {np.max(solve):.1f} ms ({where}; see the machine record below)",
        f"- control steps with the torque clipped: {clipped}",
        "",
        "Convergence time is the shared metric: the first time after which the state stays inside "
        "|e| <= 0.01 rad, |dtheta| <= 0.05 rad/s until the episode ends. A correction cycle leaves the "
        "tolerance while it runs, so every extra cycle adds its period to the convergence time.",
    ]
    summaries = {"paper": paper.summary, "random": exact.summary, "mismatch_on": mis_on.summary}
    summaries["mismatch_off"] = mis_off.summary
    data = {"summaries": summaries, "paper": paper.rows(), "executor": ran_on, "wall_s": elapsed}
    md_path, _ = write_results("expert", "\n".join(lines), data, args.out)
    print(md_path.read_text())


if __name__ == "__main__":
    main()
