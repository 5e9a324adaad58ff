"""Latency of every ``predict`` call of the reference expert, real-time against synchronous planning, in one run.

Usage::

    .venv/bin/python benchmarks/latency.py                  # 100 random, 50 mismatch, 30 trade-off tasks
    .venv/bin/python benchmarks/latency.py --quick          # 10, 5 and 5 tasks

Every episode runs in this process, one ``predict`` per control step, and each call is
timed twice: wall time (what a control loop waits for, preemption by other processes
included) and the calling thread's CPU time (the work itself). The two modes run the same
tasks interleaved, task by task, so a change in the machine's load hits both. The
real-time expert's trajectory does not depend on timing, so its success and convergence
figures are those of any machine; only the latencies are this machine's.

Sections: (a) latency per call on the random evaluation suite (``random_suite(n, seed=10000)``,
exact model); (b) the same episodes' success, convergence and final errors; (c) the paper
cases; (d) the mismatch suite of ``benchmarks/expert.py`` (plants with m2, l1, lc2, I2
scaled by U[0.9, 1.1]) with the plan made ahead refined at the cycle start or tracked as
made (``refine_iterations=0``, TVLQR only), and what the one-cycle lag of the ``H``
estimate costs; (e) the planning budget per call against the first cycle's delay.
Writes ``benchmarks/results/latency.md`` and ``latency.json``.
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from expert import mismatch_factory  # benchmarks/expert.py: the mismatch suite's plants

import underactuated2r  # noqa: F401  (registers the env)
from underactuated2r import ENV_ID, SteeringExpert
from underactuated2r.evaluation import summarize
from underactuated2r.metrics import EpisodeMetrics, episode_metrics
from underactuated2r.model import ArmParameters
from underactuated2r.tasks import EVALUATION_SEED, Task, paper_cases, random_suite

from common import warm_up_planner, write_results

EnvFactory = Callable[[int, Task], gym.Env]


def nominal_env(i: int, task: Task) -> gym.Env:
    return gym.make(ENV_ID)


def run_episode(
    env: gym.Env, task: Task, seed: int, settings: dict[str, Any]
) -> tuple[EpisodeMetrics, np.ndarray, np.ndarray, dict[str, Any]]:
    """One episode as the evaluation harness runs it; returns metrics, wall and CPU seconds per call, diagnostics.

    ``diagnostics["work_per_call"]`` is the planning work charged to each call (real-time only).
    """
    expert = SteeringExpert.from_env(env, params=ArmParameters(), **settings)
    obs, info = env.reset(seed=seed, options=task.options())
    expert.reset()
    times, states, torques = [info["time"]], [info["state"]], []
    wall, cpu, work = [], [], []
    episode_start = np.array([True])
    while True:
        w0, c0 = time.perf_counter(), time.thread_time()
        action, _ = expert.predict(obs, episode_start=episode_start)
        cpu.append(time.thread_time() - c0)
        wall.append(time.perf_counter() - w0)
        work.append(expert.diagnostics["step_work"])
        episode_start = np.array([False])
        obs, _, terminated, truncated, info = env.step(action)
        times.append(info["time"])
        states.append(info["state"])
        torques.append(info["torque"])
        if terminated or truncated:
            break
    base = env.unwrapped
    metrics = episode_metrics(
        np.asarray(times), np.asarray(states), task.target, np.asarray(torques), base.dt, base.pos_tol, base.vel_tol
    )
    env.close()
    return metrics, np.asarray(wall), np.asarray(cpu), {**expert.diagnostics, "work_per_call": np.asarray(work)}


def run_suite(
    tasks: list[Task], configs: dict[str, dict[str, Any]], env_factory: EnvFactory, seed: int
) -> dict[str, dict[str, Any]]:
    """Every config on every task, interleaved task by task."""
    out: dict[str, dict[str, Any]] = {
        name: {"metrics": [], "wall": [], "cpu": [], "diagnostics": []} for name in configs
    }
    for i, task in enumerate(tasks):
        for name, settings in configs.items():
            metrics, wall, cpu, diagnostics = run_episode(env_factory(i, task), task, seed + i, settings)
            out[name]["metrics"].append(metrics)
            out[name]["wall"].append(wall)
            out[name]["cpu"].append(cpu)
            out[name]["diagnostics"].append(diagnostics)
    return out


def latency(samples: list[np.ndarray]) -> dict[str, float]:
    ms = np.concatenate(samples) * 1e3
    return {
        "calls": float(ms.size),
        "median_ms": float(np.median(ms)),
        "p99_ms": float(np.percentile(ms, 99)),
        "p999_ms": float(np.percentile(ms, 99.9)),
        "max_ms": float(np.max(ms)),
        "over_5ms": float(np.sum(ms > 5.0)),
        "over_10ms": float(np.sum(ms > 10.0)),
    }


def planning_calls(res: dict[str, Any]) -> str:
    """Latency of the calls that did planning work, as one sentence."""
    masks = [d["work_per_call"] > 0 for d in res["diagnostics"]]
    if not sum(int(m.sum()) for m in masks):
        return "no call did planning work"
    w = latency([x[m] for x, m in zip(res["wall"], masks, strict=True)])
    c = latency([x[m] for x, m in zip(res["cpu"], masks, strict=True)])
    return (
        f"{int(c['calls'])} calls did planning work: cpu median {c['median_ms']:.2f} ms, p99 {c['p99_ms']:.2f},"
        f" max {c['max_ms']:.1f}; wall median {w['median_ms']:.2f} ms, p99 {w['p99_ms']:.2f}, max {w['max_ms']:.1f}"
    )


def cycle_stats(diagnostics: list[dict[str, Any]], dt: float) -> dict[str, float]:
    cycles = [c for d in diagnostics for c in d["cycles"]]
    firsts = [d["cycles"][0]["start_time"] for d in diagnostics if d["cycles"]]
    ahead = [c for c in cycles if c.get("planned_ahead")]
    lag = [abs(c["H_used"] / c["H_requested"] - 1.0) for c in ahead if c.get("H_requested")]
    return {
        "cycles_per_episode": len(cycles) / max(1, len(diagnostics)),
        "first_start_median_s": float(np.median(firsts)) if firsts else math.nan,
        "first_start_max_s": float(np.max(firsts)) if firsts else math.nan,
        "planned_ahead": float(len(ahead)),
        "refined": float(sum(1 for c in cycles if c.get("refined"))),
        "refine_failures": float(sum(d.get("refine_failures", 0) for d in diagnostics)),
        "plans_discarded": float(sum(d.get("plans_discarded", 0) for d in diagnostics)),
        "planner_failures": float(sum(d.get("planner_failures", 0) for d in diagnostics)),
        "H_change_ahead_median": float(np.median(lag)) if lag else math.nan,
        "H_change_ahead_max": float(np.max(lag)) if lag else math.nan,
        "max_step_work_ms": max((d.get("max_step_work", 0.0) for d in diagnostics), default=0.0) / 1e6,
    }


def fmt(value: float, spec: str = ".3g") -> str:
    return "nan" if value is None or (isinstance(value, float) and math.isnan(value)) else format(value, spec)


def latency_rows(results: dict[str, dict[str, Any]], labels: dict[str, str]) -> list[str]:
    rows = []
    for name, res in results.items():
        for clock in ("wall", "cpu"):
            s = latency(res[clock])
            rows.append(
                f"| {labels[name]} | {clock} | {int(s['calls'])} | {s['median_ms']:.3f} | {s['p99_ms']:.2f} |"
                f" {s['p999_ms']:.2f} | {s['max_ms']:.1f} | {int(s['over_5ms'])} | {int(s['over_10ms'])} |"
            )
    return rows


def outcome_rows(results: dict[str, dict[str, Any]], labels: dict[str, str], dt: float) -> list[str]:
    rows = []
    for name, res in results.items():
        s = summarize(res["metrics"])
        c = cycle_stats(res["diagnostics"], dt)
        rows.append(
            f"| {labels[name]} | {int(s['n'])} | {s['success_rate']:.3f} | {fmt(s['convergence_time_median'])} |"
            f" {fmt(s['convergence_time_p90'])} | {fmt(s['final_error_median'])} | {fmt(s['final_error_max'])} |"
            f" {c['cycles_per_episode']:.2f} | {fmt(c['first_start_median_s'], '.2f')} |"
        )
    return rows


def searches(diagnostics: dict[str, Any], dt: float) -> tuple[int, float]:
    """An episode's failed plan searches, and the control time they took (0 for a synchronous search)."""
    failed = [c for c in diagnostics["cycles"] if not c.get("success", True)]
    return len(failed), sum((c.get("plan_steps") or 0) for c in failed) * dt


def missed_rows(tasks: list[Task], results: dict[str, dict[str, Any]], dt: float) -> list[str]:
    """The tasks the real-time expert misses, beside the synchronous expert's run of the same task."""
    rows = []
    for task, sync_m, sync_d, rt_m, rt_d in zip(
        tasks, results["sync"]["metrics"], results["sync"]["diagnostics"],
        results["realtime"]["metrics"], results["realtime"]["diagnostics"], strict=True,
    ):  # fmt: skip
        if rt_m.success:
            continue
        sync_failed, _ = searches(sync_d, dt)
        rt_failed, rt_time = searches(rt_d, dt)
        rows.append(
            f"| {task.name} | {float(task.target[1]):+.2f} | {sync_failed}, {fmt(sync_m.convergence_time, '.2f')} |"
            f" {rt_failed}, {rt_time:.2f} | {fmt(rt_m.final_error, '.3g')} |"
        )
    if not rows:
        return ["The real-time expert converges on every task."]
    return [
        "Tasks the real-time expert misses. Beside each: both experts' failed plan searches (no plan inside the"
        " torque limit; the expert brakes and retries) and the control time the real-time expert's took. A"
        " synchronous search takes no control time; a real-time one takes the control steps it is spread over.",
        "",
        "| task | target theta2 (rad) | synchronous: failed searches, conv. time (s) | real-time: failed searches,"
        " control time on them (s) | real-time final error (rad) |",
        "|---|---:|---|---|---:|",
        *rows,
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="10 random, 5 mismatch and 5 trade-off tasks")
    parser.add_argument("--n", type=int, default=100, help="random evaluation tasks for (a), (b)")
    parser.add_argument("--n-mismatch", type=int, default=50, help="mismatch tasks for (d)")
    parser.add_argument("--n-trade-off", type=int, default=30, help="random tasks for (e), plus the paper cases")
    parser.add_argument("--budgets", type=float, nargs="+", default=[1.5, 2.5, 3.5, 5.0])
    args = parser.parse_args()
    if args.quick:
        args.n, args.n_mismatch, args.n_trade_off = 10, 5, 5
    started = time.perf_counter()
    load_before = os.getloadavg()
    warm_up_planner()
    SteeringExpert()  # loads the real-time path's kernels, as any real-time expert's construction does
    # As a real-time loop should after its setup: a full collection of everything loaded takes tens of ms.
    gc.collect()
    gc.freeze()

    default = SteeringExpert(library=None, realtime=True)
    defaults = {
        "planning_budget": default.planning_budget,
        "refine_iterations": default.refine_iterations,
        "refine_tolerance": default.refine_tolerance,
        "max_catch_ups": default.max_catch_ups,
        "planning_lead_s": default.lead_steps * default.dt,
    }
    dt = default.dt
    both = {"sync": {"realtime": False}, "realtime": {"realtime": True}}
    labels = {"sync": "synchronous (`realtime=False`)", "realtime": "real-time (`realtime=True`)"}

    suite = random_suite(args.n, EVALUATION_SEED)
    random_results = run_suite(suite, both, nominal_env, EVALUATION_SEED)
    print("random suite done", flush=True)
    paper = run_suite(paper_cases(), both, nominal_env, EVALUATION_SEED)

    mismatch_configs = {**both, "tvlqr": {"realtime": True, "refine_iterations": 0}}
    mismatch_labels = {**labels, "tvlqr": "real-time, no refinement (`refine_iterations=0`: TVLQR only)"}
    mismatch_tasks = random_suite(args.n_mismatch, EVALUATION_SEED + 1)
    mismatch = run_suite(mismatch_tasks, mismatch_configs, mismatch_factory(EVALUATION_SEED + 2), EVALUATION_SEED)
    print("mismatch suite done", flush=True)

    trade_tasks = paper_cases() + random_suite(args.n_trade_off, EVALUATION_SEED)
    trade_configs = {"sync": {"realtime": False}}
    trade_configs.update({f"budget {b:g}": {"realtime": True, "planning_budget": b} for b in args.budgets})
    trade = run_suite(trade_tasks, trade_configs, nominal_env, EVALUATION_SEED)
    load_after = os.getloadavg()
    elapsed = time.perf_counter() - started

    header = "| expert | clock | calls | median (ms) | p99 (ms) | p99.9 (ms) | max (ms) | > 5 ms | > 10 ms |"
    rule = "|---|---|---|---|---|---|---|---|---|"
    outcome_header = (
        "| expert | n | success | conv. time median (s) | conv. time p90 (s) | final error median (rad)"
        " | final error max (rad) | cycles per episode | first cycle starts (median, s) |"
    )
    outcome_rule = "|---|---|---|---|---|---|---|---|---|"
    rt_cycles = cycle_stats(random_results["realtime"]["diagnostics"], dt)
    mis_stats = {name: cycle_stats(res["diagnostics"], dt) for name, res in mismatch.items()}
    lines = [
        "# Latency of `SteeringExpert.predict`: real-time against synchronous planning",
        "",
        f"- wall time {elapsed:.0f} s; load average (1, 5, 15 min) {load_before[0]:.2f}, {load_before[1]:.2f},"
        f" {load_before[2]:.2f} at the start and {load_after[0]:.2f}, {load_after[1]:.2f}, {load_after[2]:.2f}"
        " at the end (other processes shared the 2 cores: wall-time tails include their preemption)",
        f"- real-time defaults: {', '.join(f'{k} = {v:g}' for k, v in defaults.items())}",
        "- one `predict` per 10 ms control step, timed around the call; `wall` is `time.perf_counter`, `cpu` the"
        " calling thread's `time.thread_time`",
        "- targets: no call over 10 ms, p99 <= 5 ms",
        "- `gc.freeze()` after the setup, as a real-time loop should: a full garbage collection of the loaded"
        " packages takes tens of milliseconds wherever it lands",
        "",
        f"## (a) Latency per call, random suite (`random_suite({args.n}, seed={EVALUATION_SEED})`, exact model)",
        "",
        header,
        rule,
        *latency_rows(random_results, labels),
        "",
        f"Real-time: {planning_calls(random_results['realtime'])}. The most planning work charged to one call:"
        f" {rt_cycles['max_step_work_ms']:.2f} estimated ms (budget {defaults['planning_budget']:g}).",
        "",
        "## (b) The same episodes",
        "",
        outcome_header,
        outcome_rule,
        *outcome_rows(random_results, labels, dt),
        "",
        f"Real-time: {int(rt_cycles['planned_ahead'])} cycles planned ahead, {int(rt_cycles['refined'])} refined"
        f" at their start, {int(rt_cycles['refine_failures'])} refinements short of the tolerance,"
        f" {int(rt_cycles['plans_discarded'])} plans discarded, {int(rt_cycles['planner_failures'])} failed plans.",
        "",
        *missed_rows(suite, random_results, dt),
        "",
        "## (c) Paper cases",
        "",
        outcome_header,
        outcome_rule,
        *outcome_rows(paper, labels, dt),
        "",
        "| case | synchronous: conv. time (s) | final error | real-time: conv. time (s) | final error |",
        "|---|---|---|---|---|",
    ]
    for task, ms, mr in zip(paper_cases(), paper["sync"]["metrics"], paper["realtime"]["metrics"], strict=True):
        lines.append(
            f"| {task.name} | {fmt(ms.convergence_time, '.2f')} | {fmt(ms.final_error, '.2e')} |"
            f" {fmt(mr.convergence_time, '.2f')} | {fmt(mr.final_error, '.2e')} |"
        )
    lines += [
        "",
        f"## (d) Mismatch suite (`random_suite({args.n_mismatch}, seed={EVALUATION_SEED + 1})`, plants of"
        f" `benchmarks/expert.py`, seed {EVALUATION_SEED + 2}), identification on",
        "",
        outcome_header,
        outcome_rule,
        *outcome_rows(mismatch, mismatch_labels, dt),
        "",
        "| expert | cycles planned ahead | refined at the start | refinements short | plans discarded"
        " | failed plans | H change, request to start (median, max) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, c in mis_stats.items():
        lines.append(
            f"| {mismatch_labels[name]} | {int(c['planned_ahead'])} | {int(c['refined'])} | {int(c['refine_failures'])}"
            f" | {int(c['plans_discarded'])} | {int(c['planner_failures'])} |"
            f" {fmt(c['H_change_ahead_median'])}, {fmt(c['H_change_ahead_max'])} |"
        )
    lines += [
        "",
        *missed_rows(mismatch_tasks, mismatch, dt),
        "",
        "Latency on the mismatch suite:",
        "",
        header,
        rule,
        *latency_rows(mismatch, mismatch_labels),
        "",
        f"Real-time: {planning_calls(mismatch['realtime'])}.",
        "",
        f"## (e) Planning budget per call against the first cycle's delay (paper cases + `random_suite({args.n_trade_off},"
        f" seed={EVALUATION_SEED})`)",
        "",
        "| expert | success | conv. time median (s) | first cycle starts (median, max, s) | planning calls"
        " | their cpu median (ms) | their cpu p99 (ms) | their wall p99 (ms) | all calls: wall max (ms) | cpu max (ms) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, res in trade.items():
        s = summarize(res["metrics"])
        c = cycle_stats(res["diagnostics"], dt)
        w, u = latency(res["wall"]), latency(res["cpu"])
        planning = [d["work_per_call"] > 0 for d in res["diagnostics"]]
        pw = [x[m] for x, m in zip(res["wall"], planning, strict=True)]
        pc = [x[m] for x, m in zip(res["cpu"], planning, strict=True)]
        if sum(int(m.sum()) for m in planning):
            pwl, pcl = latency(pw), latency(pc)
            calls = f"{int(pcl['calls'])} | {pcl['median_ms']:.2f} | {pcl['p99_ms']:.2f} | {pwl['p99_ms']:.2f}"
        else:
            calls = "0 | - | - | -"
        lines.append(
            f"| {name} | {s['success_rate']:.3f} | {fmt(s['convergence_time_median'])} |"
            f" {fmt(c['first_start_median_s'], '.2f')}, {fmt(c['first_start_max_s'], '.2f')} | {calls} |"
            f" {w['max_ms']:.1f} | {u['max_ms']:.1f} |"
        )
    data = {
        "defaults": defaults,
        "load_average": {"start": load_before, "end": load_after},
        "random": {
            name: {
                "latency_wall": latency(r["wall"]),
                "latency_cpu": latency(r["cpu"]),
                "summary": summarize(r["metrics"]),
                "cycles": cycle_stats(r["diagnostics"], dt),
            }
            for name, r in random_results.items()
        },
        "paper": {name: [m.as_dict() for m in r["metrics"]] for name, r in paper.items()},
        "mismatch": {
            name: {
                "latency_wall": latency(r["wall"]),
                "latency_cpu": latency(r["cpu"]),
                "summary": summarize(r["metrics"]),
                "cycles": mis_stats[name],
            }
            for name, r in mismatch.items()
        },
        "trade_off": {
            name: {
                "latency_wall": latency(r["wall"]),
                "latency_cpu": latency(r["cpu"]),
                "summary": summarize(r["metrics"]),
                "cycles": cycle_stats(r["diagnostics"], dt),
            }
            for name, r in trade.items()
        },
        "tasks": {"random": args.n, "mismatch": args.n_mismatch, "trade_off": args.n_trade_off + 3},
        "wall_s": elapsed,
    }
    md_path, _ = write_results("latency", "\n".join(lines), data)
    print(md_path.read_text())


if __name__ == "__main__":
    main()
