"""The physical limit: time-optimal rest-to-rest times, the expert's ratio to them, and an MPC baseline.

Usage::

    .venv/bin/python benchmarks/limit.py            # 3 paper cases + 30 random tasks; MPC on 3 + 10
    .venv/bin/python benchmarks/limit.py --quick    # 3 paper cases + 5 random tasks; MPC on 3 + 2
    .venv/bin/python benchmarks/limit.py --workers 2   # the episodes on 2 local processes (--executor ray: Ray)

Writes ``benchmarks/results/limit.md``, ``limit.json`` and ``limit.csv`` (one row per
task). Default env (torque limit 5 N m, dt = 0.01 s, 8 RK4 substeps). Evaluation seed 10_000.
"""

from __future__ import annotations

import argparse
import csv
import glob
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

import underactuated2r  # noqa: F401  (registers the env)
from underactuated2r import SteeringExpert
from underactuated2r.control.mpc import MPCController
from underactuated2r.control.trajopt import TimeOptimalPlanner, replay
from underactuated2r.evaluation import evaluate_policy
from underactuated2r.evaluation.executors import (
    Executor,
    add_executor_arguments,
    describe_executor,
    executor_from_options,
)
from underactuated2r.tasks import EVALUATION_SEED, paper_cases, random_suite

from common import RESULTS, write_results  # benchmarks/common.py: the script's own folder is on sys.path


def fmt(value: Any, digits: int = 3) -> str:
    if isinstance(value, float):
        if math.isnan(value):
            return "—"
        return f"{value:.{digits}g}" if abs(value) < 1e-2 and value != 0 else f"{value:.{digits}f}"
    return str(value)


def best_rl_agent(tasks: list, executor: Executor = None) -> tuple[str, dict[int, float]] | None:
    """The best saved agent (highest success, then lowest median convergence time) or None."""
    paths = sorted(glob.glob(str(Path(__file__).resolve().parents[1] / "baselines/models/*/seed*/model.zip")))
    if not paths:
        return None
    from underactuated2r.evaluation.agents import SB3Agent

    best = None
    for path in paths:
        agent = SB3Agent.load(path)
        result = evaluate_policy(agent, tasks, agent.env_kwargs, env_id=agent.env_id, executor=executor)
        s = result.summary
        key = (-s["success_rate"], s["convergence_time_median"] if s["success_rate"] > 0 else math.inf)
        times = {i: r.metrics.convergence_time for i, r in enumerate(result.records)}
        if best is None or key < best[0]:
            best = (key, path, times)
    assert best is not None
    return best[1], best[2]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="5 random tasks, MPC on 3 + 2")
    parser.add_argument("--n-random", type=int, default=None)
    parser.add_argument("--n-mpc-random", type=int, default=None)
    add_executor_arguments(parser)
    args = parser.parse_args()
    executor = executor_from_options(args.executor, args.workers)
    n_random = args.n_random or (5 if args.quick else 30)
    n_mpc = args.n_mpc_random if args.n_mpc_random is not None else (2 if args.quick else 10)
    tasks = paper_cases() + random_suite(n_random, EVALUATION_SEED)
    started = time.perf_counter()

    # ---- time-optimal lower bound
    planner = TimeOptimalPlanner()
    rows: list[dict[str, Any]] = []
    for i, task in enumerate(tasks):
        r = planner.solve(task.initial_state, task.target)
        row: dict[str, Any] = {
            "task": task.name,
            "theta1_0": task.initial_state[0],
            "theta2_0": task.initial_state[1],
            "theta1_d": task.target[0],
            "theta2_d": task.target[1],
            "T_star": r.T_star,
            "T_coarse": r.coarse_T,
            "T_replay": r.T_replay,
            "ipopt_status": r.status,
            "ipopt_converged": r.converged,
            "starts_converged": sum(s.converged for s in r.starts),
            "starts": len(r.starts),
            "best_init": r.best_init,
            "expert_start_T": next((s.T for s in r.starts if s.init == "expert" and s.converged), math.nan),
            "replay_status": r.replay.status if r.replay is not None else "none",
            "peak_torque": r.free.peak_torque if r.free is not None else math.nan,
            "solve_time": r.solve_time,
            "ipopt_time": r.ipopt_time,
        }
        if r.replay is not None and r.replay.converged:
            for fb in ("none", "theta1", "tvlqr"):
                rep = replay(r.replay, task, feedback=fb)
                row[f"replay_{fb}_error"] = rep.final_error
                row[f"replay_{fb}_speed"] = rep.final_speed
                row[f"replay_{fb}_success"] = rep.success
            row["replay_convergence_time"] = replay(r.replay, task).convergence_time
        rows.append(row)
        print(f"[{i + 1}/{len(tasks)}] {task.name}: T* = {r.T_star:.3f} s ({r.status}), replay {r.T_replay:.2f} s")

    # ---- the expert on the same tasks
    expert = evaluate_policy(SteeringExpert.from_env, tasks, executor=executor)
    for row, rec in zip(rows, expert.records, strict=True):
        row["expert_convergence_time"] = rec.metrics.convergence_time
        row["expert_success"] = rec.metrics.success
        row["expert_final_error"] = rec.metrics.final_error
        row["expert_ratio"] = rec.metrics.convergence_time / row["T_star"]
    print("expert done")

    # ---- MPC on a subset (it is slow)
    mpc_idx = list(range(3)) + list(range(3, 3 + min(n_mpc, n_random)))
    mpc = evaluate_policy(MPCController.from_env, [tasks[i] for i in mpc_idx], executor=executor)
    all_solves: list[float] = []
    first_plans: list[float] = []
    statuses: dict[str, int] = {}
    for i, rec in zip(mpc_idx, mpc.records, strict=True):
        d = rec.diagnostics
        st = np.asarray(d["solve_times"])
        all_solves.extend(st.tolist())
        first_plans.append(d["initial_plan_time"])
        for k, v in d["statuses"].items():
            statuses[k] = statuses.get(k, 0) + v
        rows[i].update(
            mpc_convergence_time=rec.metrics.convergence_time,
            mpc_success=rec.metrics.success,
            mpc_final_error=rec.metrics.final_error,
            mpc_ratio=rec.metrics.convergence_time / rows[i]["T_star"],
            mpc_solves=st.size,
            mpc_solve_median=float(np.median(st)) if st.size else math.nan,
            mpc_solve_p95=float(np.percentile(st, 95)) if st.size else math.nan,
            mpc_failures=d["failures"],
            mpc_initial_plan_time=d["initial_plan_time"],
        )
    print("mpc done")

    rl = best_rl_agent(tasks, executor)
    if rl is not None:
        for i, t in rl[1].items():
            rows[i]["rl_convergence_time"] = t
            rows[i]["rl_ratio"] = t / rows[i]["T_star"]
    wall = time.perf_counter() - started

    # ---- write
    fields: list[str] = []
    for row in rows:
        fields += [k for k in row if k not in fields]
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(RESULTS / "limit.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields, restval="")
        writer.writeheader()
        writer.writerows(rows)

    def col(name: str, idx: list[int] | None = None) -> np.ndarray:
        sel = rows if idx is None else [rows[i] for i in idx]
        return np.array([float(r.get(name, math.nan)) for r in sel], dtype=np.float64)

    def med(values: np.ndarray) -> float:
        v = values[np.isfinite(values)]
        return float(np.median(v)) if v.size else math.nan

    rand = list(range(3, len(rows)))
    md = ["# The physical limit: time-optimal rest-to-rest maneuvers, the expert and an MPC", ""]
    md += [
        f"Default env (torque limit 5 N m, dt = 0.01 s, 8 RK4 substeps). Tasks: the paper's 3 cases and "
        f"`random_suite({n_random}, seed={EVALUATION_SEED})`; the MPC runs on the 3 cases and the first "
        f"{len(mpc_idx) - 3} random tasks. Wall time {wall:.0f} s.",
        "",
        "**T\\*** is the fastest rest-to-rest maneuver found under |τ| ≤ 5 N m: CasADi multiple shooting on the "
        "env's discretisation (torque held per interval, RK4), free final time, IPOPT, from "
        f"{rows[0]['starts']} initialisations (the expert's plan stretched to the limit, a straight line, random "
        "torque profiles), then refined on intervals ≤ one env step. It is the best local optimum found, not a "
        "certified global bound. **T_replay** rounds it up to whole env steps (a fixed-time re-solve with one "
        "interval per env step) and is executed in the env. **Ratio** = convergence time (shared metric) / T\\*.",
        "",
        "## Summary",
        "",
        "| quantity | paper cases (3) | random suite |",
        "|---|---|---|",
        f"| IPOPT converged (best start) | {sum(bool(r['ipopt_converged']) for r in rows[:3])}/3 | "
        f"{sum(bool(r['ipopt_converged']) for r in rows[3:])}/{n_random} |",
        f"| T\\* median (s) | {fmt(med(col('T_star', [0, 1, 2])))} | {fmt(med(col('T_star', rand)))} |",
        f"| T\\* range (s) | {fmt(np.nanmin(col('T_star', [0, 1, 2])))}–{fmt(np.nanmax(col('T_star', [0, 1, 2])))} | "
        f"{fmt(np.nanmin(col('T_star', rand)))}–{fmt(np.nanmax(col('T_star', rand)))} |",
        f"| replay convergence time median (s) | {fmt(med(col('replay_convergence_time', [0, 1, 2])))} | "
        f"{fmt(med(col('replay_convergence_time', rand)))} |",
        f"| open-loop replay final error max (rad) | {fmt(np.nanmax(col('replay_none_error', [0, 1, 2])))} | "
        f"{fmt(np.nanmax(col('replay_none_error', rand)))} |",
        f"| expert success | {sum(bool(r['expert_success']) for r in rows[:3])}/3 | "
        f"{sum(bool(r['expert_success']) for r in rows[3:])}/{n_random} |",
        f"| expert convergence time median (s) | {fmt(med(col('expert_convergence_time', [0, 1, 2])))} | "
        f"{fmt(med(col('expert_convergence_time', rand)))} |",
        f"| **expert ratio median** (goal ≤ 1.5) | **{fmt(med(col('expert_ratio', [0, 1, 2])), 2)}** | "
        f"**{fmt(med(col('expert_ratio', rand)), 2)}** |",
        f"| MPC success | {sum(bool(rows[i].get('mpc_success')) for i in mpc_idx[:3])}/3 | "
        f"{sum(bool(rows[i].get('mpc_success')) for i in mpc_idx[3:])}/{len(mpc_idx) - 3} |",
        f"| MPC convergence time median (s) | {fmt(med(col('mpc_convergence_time', [0, 1, 2])))} | "
        f"{fmt(med(col('mpc_convergence_time', mpc_idx[3:])))} |",
        f"| MPC ratio median | {fmt(med(col('mpc_ratio', [0, 1, 2])), 2)} | {fmt(med(col('mpc_ratio', mpc_idx[3:])), 2)} |",
        f"| MPC final error median (rad) | {fmt(med(col('mpc_final_error', [0, 1, 2])))} | "
        f"{fmt(med(col('mpc_final_error', mpc_idx[3:])))} |",
    ]
    if rl is None:
        md.append("| best RL agent convergence time | not available yet | not available yet |")
    else:
        md.append(
            f"| best RL agent (`{Path(rl[0]).parent.parent.name}/{Path(rl[0]).parent.name}`) convergence time "
            f"median (s), successes | {fmt(med(col('rl_convergence_time', [0, 1, 2])))}, "
            f"{int(np.isfinite(col('rl_convergence_time', [0, 1, 2])).sum())}/3 | "
            f"{fmt(med(col('rl_convergence_time', rand)))}, {int(np.isfinite(col('rl_convergence_time', rand)).sum())}"
            f"/{n_random} |"
        )
    solves = np.asarray(all_solves)
    md += [
        "",
        "## Solver cost",
        "",
        f"- Time-optimal planner per task: wall median {fmt(med(col('solve_time')), 2)} s (max "
        f"{fmt(np.nanmax(col('solve_time')), 2)} s, NLP construction included); IPOPT alone median "
        f"{fmt(med(col('ipopt_time')), 2)} s over all starts, refinements and the rounded re-solve.",
        f"- MPC per-step solve ({solves.size} solves, horizon 1 s = 50 intervals of 2 env steps, re-plan every 4 "
        f"steps): median {1e3 * np.median(solves):.0f} ms, p95 {1e3 * np.percentile(solves, 95):.0f} ms, max "
        f"{1e3 * np.max(solves):.0f} ms. The control step is 10 ms and a re-plan is due every 40 ms, so the MPC is "
        "not real time on this machine. The episode's seeding plan (coarse time-optimal multi-start) took median "
        f"{fmt(med(np.asarray(first_plans)), 2)} s. Steps held inside the hold band (|e| ≤ 1e-3 rad, "
        "|θ̇| ≤ 1e-2 rad/s) are not solved.",
        f"- MPC IPOPT statuses: {', '.join(f'{k} {v}' for k, v in sorted(statuses.items()))}.",
        "",
        "## Per task",
        "",
        "| task | T\\* (s) | IPOPT | best start | T_replay (s) | replay error open loop / θ1 loop / TVLQR (rad) "
        "| peak τ (N m) | solve (s) | expert t (s) | expert ratio | MPC t (s) | MPC error (rad) | MPC solve median/p95 (ms) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        mpc_cells = (
            f"{fmt(r['mpc_convergence_time'], 2)} | {fmt(r['mpc_final_error'])} | "
            f"{1e3 * r['mpc_solve_median']:.0f}/{1e3 * r['mpc_solve_p95']:.0f}"
            if "mpc_success" in r
            else "— | — | —"
        )
        md.append(
            f"| {r['task']} | {fmt(r['T_star'])} | {r['ipopt_status']} ({r['starts_converged']}/{r['starts']} starts) "
            f"| {r['best_init']} | {fmt(r['T_replay'], 2)} | {fmt(r.get('replay_none_error', math.nan), 2)} / "
            f"{fmt(r.get('replay_theta1_error', math.nan), 2)} / {fmt(r.get('replay_tvlqr_error', math.nan), 2)} "
            f"| {fmt(r['peak_torque'], 2)} | {fmt(r['solve_time'], 2)} | {fmt(r['expert_convergence_time'], 2)} "
            f"| {fmt(r['expert_ratio'], 2)} | {mpc_cells} |"
        )
    md += [
        "",
        "Replay errors are max |wrapped error| at t = T_replay. The open-loop profile differs from the plan only by "
        "the float32 action; the θ1 loop is a computed-torque PD on joint 1 (20 rad/s), the TVLQR loop the "
        "expert's `tracking.tvlqr_gains` along the plan. Convergence times use the shared metric (first time after "
        "which the state stays inside |e| ≤ 0.01 rad, |θ̇| ≤ 0.05 rad/s to the end of the 10 s episode).",
    ]
    data = {"rows": rows, "mpc_solve_times": all_solves, "mpc_statuses": statuses, "wall_s": wall}
    data["executor"] = describe_executor(executor)
    md_path, _ = write_results("limit", "\n".join(md), data)
    print(md_path.read_text())


if __name__ == "__main__":
    main()
