"""The physical limit: time-optimal rest-to-rest times, the expert's ratio to them, and an MPC baseline.

Usage::

    .venv/bin/python benchmarks/limit.py            # 3 paper cases + 30 random tasks; MPC on 3 + 10
    .venv/bin/python benchmarks/limit.py --quick    # 3 paper cases + 5 random tasks; MPC on 3 + 2
    .venv/bin/python benchmarks/limit.py --workers 2   # the episodes on 2 local processes (--executor ray: Ray)
    .venv/bin/python benchmarks/limit.py --baselines-only   # fill the cache of T*, MPC and RL rows, then stop

Writes ``benchmarks/results/limit.md``, ``limit.json`` and ``limit.csv`` (one row per
task). Default env (torque limit 5 N m, dt = 0.01 s, 8 RK4 substeps), plus a low-torque
block (1 and 0.5 N m) on the 3 paper cases and the first 3 random tasks. Evaluation seed 10_000.

T*, the MPC episodes and the RL agents do not depend on the expert, and T* takes most of
the run: their rows are cached in ``benchmarks/results/limit_cache.json``, each under a key
that hashes the task, the torque limit, the solver's settings and the source of the code
that computes it (``--recompute`` ignores the cache). A rerun after an expert change then
only redoes the expert. The time-optimal planner also starts from the expert's plan; that
start is one of ten and only the best local optimum is kept, so the expert's source is left
out of the T* key on purpose.
"""

from __future__ import annotations

import argparse
import csv
import functools
import glob
import hashlib
import json
import math
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

import underactuated2r  # noqa: F401  (registers the env)
from underactuated2r import SteeringExpert
from underactuated2r.control.mpc import MPCController
from underactuated2r.control.planner import PlannerConfig
from underactuated2r.control.trajopt import TimeOptimalPlanner, TrajoptConfig, replay
from underactuated2r.evaluation import evaluate_policy
from underactuated2r.evaluation.executors import (
    Executor,
    add_executor_arguments,
    describe_executor,
    executor_from_options,
)
from underactuated2r.tasks import EVALUATION_SEED, Task, paper_cases, random_suite

from common import RESULTS, write_results  # benchmarks/common.py: the script's own folder is on sys.path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "underactuated2r"
CACHE = RESULTS / "limit_cache.json"
#: Torque limits (N m) of the low-torque block, where the period must stretch rather than shrink.
LOW_TORQUES = (1.0, 0.5)
#: The low-torque block's tasks: the paper's cases and this many random tasks of the main suite.
LOW_RANDOM = 3
OBJECTIVES = ("time", "effort")
#: The planner's default torque margins: the plans of each objective keep the peak within this fraction of the limit.
TORQUE_MARGIN = PlannerConfig().time_torque_margin
EFFORT_TORQUE_MARGIN = PlannerConfig().torque_margin

#: The code each cached quantity depends on (package-relative globs).
TSTAR_SOURCES = ("control/trajopt/*.py", "control/tracking.py", "model/*.py", "envs/underactuated2r.py")
MPC_SOURCES = ("control/mpc.py", "control/trajopt/*.py", "control/base.py", "model/*.py", "envs/underactuated2r.py")
RL_SOURCES = ("evaluation/agents.py", "envs/*.py", "model/*.py")


def fmt(value: Any, digits: int = 3) -> str:
    if isinstance(value, float):
        if math.isnan(value):
            return "—"
        return f"{value:.{digits}g}" if abs(value) < 1e-2 and value != 0 else f"{value:.{digits}f}"
    return str(value)


def source_digest(patterns: Iterable[str], extra: Iterable[Path] = ()) -> str:
    """A digest of the files matching ``patterns`` under the package (and ``extra``), names and contents."""
    digest = hashlib.sha256()
    files = sorted({p for pattern in patterns for p in PACKAGE.glob(pattern)} | set(extra))
    for path in files:
        data = path.read_bytes()
        digest.update(f"{path.relative_to(ROOT)}:{len(data)}:".encode())
        digest.update(data)
    return digest.hexdigest()


def cache_key(kind: str, task: Task, torque_limit: float, settings: str, code: str) -> str:
    text = json.dumps(
        {
            "kind": kind,
            "initial_state": [float(v) for v in task.initial_state],
            "target": [float(v) for v in task.target],
            "torque_limit": float(torque_limit),
            "settings": settings,
            "code": code,
        },
        sort_keys=True,
    )
    return hashlib.sha256(text.encode()).hexdigest()[:24]


class ResultCache:
    """Rows keyed by ``cache_key``, saved after every new entry so that an interrupted run keeps its work."""

    def __init__(self, path: Path, enabled: bool) -> None:
        self.path, self.enabled = path, enabled
        self.entries: dict[str, Any] = {}
        if enabled and path.exists():
            try:
                self.entries = json.loads(path.read_text())["entries"]
            except (OSError, ValueError, KeyError):
                self.entries = {}
        self.hits = self.misses = 0

    def get(self, key: str, compute: Callable[[], Any]) -> Any:
        if self.enabled and key in self.entries:
            self.hits += 1
            return self.entries[key]
        self.misses += 1
        value = compute()
        self.entries[key] = value
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps({"entries": self.entries}, indent=1, sort_keys=True, default=float) + "\n")
        tmp.replace(self.path)
        return value


def tstar_row(task: Task, torque_limit: float) -> dict[str, Any]:
    """The time-optimal solve of one task and the replay of its rounded profile in the env."""
    r = TimeOptimalPlanner(torque_limit=torque_limit).solve(task.initial_state, task.target)
    row: dict[str, Any] = {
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
        env_kwargs = {"torque_limit": torque_limit}
        for fb in ("none", "theta1", "tvlqr"):
            rep = replay(r.replay, task, feedback=fb, env_kwargs=env_kwargs)
            row[f"replay_{fb}_error"] = rep.final_error
            row[f"replay_{fb}_speed"] = rep.final_speed
            row[f"replay_{fb}_success"] = rep.success
        row["replay_convergence_time"] = replay(r.replay, task, env_kwargs=env_kwargs).convergence_time
    return row


def best_rl_agent(tasks: list, cache: ResultCache, executor: Executor = None) -> tuple[str, dict[int, float]] | None:
    """The best saved agent (highest success, then lowest median convergence time) or None."""
    paths = sorted(glob.glob(str(ROOT / "baselines/models/*/seed*/model.zip")))
    if not paths:
        return None
    from underactuated2r.evaluation.agents import SB3Agent

    best = None
    code = source_digest(RL_SOURCES)
    for path in paths:
        folder = Path(path).parent
        agent_digest = source_digest((), sorted(p for p in folder.iterdir() if p.is_file()))
        names = ",".join(t.name for t in tasks)
        key = hashlib.sha256(f"rl;{names};{agent_digest};{code}".encode()).hexdigest()[:24]

        def evaluate(path: str = path) -> dict[str, Any]:
            agent = SB3Agent.load(path)
            result = evaluate_policy(agent, tasks, agent.env_kwargs, env_id=agent.env_id, executor=executor)
            s = result.summary
            return {
                "success_rate": s["success_rate"],
                "convergence_time_median": s["convergence_time_median"],
                "times": [r.metrics.convergence_time for r in result.records],
            }

        entry = cache.get(key, evaluate)
        key_ = (
            -entry["success_rate"],
            entry["convergence_time_median"] if entry["success_rate"] > 0 else math.inf,
        )
        times = dict(enumerate(float(t) for t in entry["times"]))
        if best is None or key_ < best[0]:
            best = (key_, path, times)
    assert best is not None
    return best[1], best[2]


def expert_columns(tasks: list[Task], torque_limit: float, executor: Executor) -> list[dict[str, Any]]:
    """The expert with each objective on ``tasks``: time, success, error, peak torque and effort per task."""
    columns: list[dict[str, Any]] = [{} for _ in tasks]
    for objective in OBJECTIVES:
        prefix = "expert" if objective == "time" else "expert_effort"
        factory = functools.partial(SteeringExpert.from_env, objective=objective)
        result = evaluate_policy(factory, tasks, {"torque_limit": torque_limit}, executor=executor)
        for column, rec in zip(columns, result.records, strict=True):
            m = rec.metrics
            periods = [c["period"] for c in rec.diagnostics.get("cycles", []) if c.get("success")]
            column.update(
                {
                    f"{prefix}_convergence_time": m.convergence_time,
                    f"{prefix}_success": m.success,
                    f"{prefix}_final_error": m.final_error,
                    f"{prefix}_peak_torque": m.peak_torque,
                    f"{prefix}_effort": m.effort,
                    f"{prefix}_first_period": periods[0] if periods else math.nan,
                    f"{prefix}_cycles": len(periods),
                }
            )
    return columns


def miss_note(rows: list[dict[str, Any]], rand: list[int], low_rows: list[dict[str, Any]]) -> list[str]:
    """Why the ratio stays above the goal: the measured parts of the gap."""

    def median_of(source: list[dict[str, Any]], fn: Callable[[dict[str, Any]], float]) -> float:
        values = np.array([fn(r) for r in source], dtype=np.float64)
        values = values[np.isfinite(values)]
        return float(np.median(values)) if values.size else math.nan

    suites = [("random suite", [rows[i] for i in rand]), ("low-torque block", low_rows)]
    lines = ["Where the gap comes from (medians):", ""]
    for name, source in suites:
        period = median_of(source, lambda r: r["expert_first_period"] / r["T_star"])
        inside = median_of(source, lambda r: r["expert_convergence_time"] / r["expert_first_period"])
        one_cycle = np.mean([r["expert_cycles"] == 1 for r in source])
        lines.append(
            f"- {name}: the first cycle's period is {fmt(period, 3)} × T\\*; convergence comes at "
            f"{fmt(inside, 3)} × that period; {100 * one_cycle:.0f} % of the tasks converge in one cycle."
        )
    lines += [
        "",
        f"The period includes the torque margin: plans keep their peak within {TORQUE_MARGIN:g} × the limit, "
        f"which leaves room for the tracking loop and costs a factor 1/√{TORQUE_MARGIN:g} = "
        f"{1 / math.sqrt(TORQUE_MARGIN):.3f} in T. The rest is the input family. T\\*'s torque is free per "
        "interval and can stay at the limit. The expert's θ̈1 is a degree-9 polynomial with u(0) = u(T) = 0, "
        "so its torque starts and ends at zero and only touches the margin at a few peaks. The minimax descent "
        "finds a local optimum of the peak over that family.",
    ]
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="5 random tasks, MPC on 3 + 2")
    parser.add_argument("--n-random", type=int, default=None)
    parser.add_argument("--n-mpc-random", type=int, default=None)
    parser.add_argument("--recompute", action="store_true", help="ignore the cache of T*, MPC and RL rows")
    parser.add_argument(
        "--baselines-only", action="store_true", help="fill the cache (T*, MPC, RL) and stop before the expert"
    )
    add_executor_arguments(parser)
    args = parser.parse_args()
    executor = executor_from_options(args.executor, args.workers)
    n_random = args.n_random or (5 if args.quick else 30)
    n_mpc = args.n_mpc_random if args.n_mpc_random is not None else (2 if args.quick else 10)
    tasks = paper_cases() + random_suite(n_random, EVALUATION_SEED)
    low_tasks = paper_cases() + random_suite(LOW_RANDOM, EVALUATION_SEED)
    cache = ResultCache(CACHE, enabled=not args.recompute)
    started = time.perf_counter()

    # ---- time-optimal lower bound (cached)
    tstar_code = source_digest(TSTAR_SOURCES)
    tstar_settings = repr(TrajoptConfig())

    def tstar(task: Task, torque_limit: float) -> dict[str, Any]:
        key = cache_key("tstar", task, torque_limit, tstar_settings, tstar_code)
        return dict(cache.get(key, lambda: tstar_row(task, torque_limit)))

    def base_row(task: Task, torque_limit: float) -> dict[str, Any]:
        row: dict[str, Any] = {
            "task": task.name,
            "torque_limit": torque_limit,
            "theta1_0": task.initial_state[0],
            "theta2_0": task.initial_state[1],
            "theta1_d": task.target[0],
            "theta2_d": task.target[1],
        }
        row.update(tstar(task, torque_limit))
        return row

    rows: list[dict[str, Any]] = []
    for i, task in enumerate(tasks):
        rows.append(base_row(task, 5.0))
        r = rows[-1]
        print(f"[{i + 1}/{len(tasks)}] {task.name}: T* = {r['T_star']:.3f} s ({r['ipopt_status']})", flush=True)
    low_rows: list[dict[str, Any]] = []
    for limit in LOW_TORQUES:
        for task in low_tasks:
            low_rows.append(base_row(task, limit))
            r = low_rows[-1]
            print(f"[{limit:g} N m] {task.name}: T* = {r['T_star']:.3f} s ({r['ipopt_status']})", flush=True)

    # ---- MPC on a subset (it is slow; cached)
    mpc_idx = list(range(3)) + list(range(3, 3 + min(n_mpc, n_random)))
    mpc_code = source_digest(MPC_SOURCES)

    def mpc_episode(task: Task) -> dict[str, Any]:
        rec = evaluate_policy(MPCController.from_env, [task]).records[0]
        d = rec.diagnostics
        return {
            "convergence_time": rec.metrics.convergence_time,
            "success": rec.metrics.success,
            "final_error": rec.metrics.final_error,
            "solve_times": [float(t) for t in d["solve_times"]],
            "initial_plan_time": float(d["initial_plan_time"]),
            "statuses": dict(d["statuses"]),
            "failures": d["failures"],
        }

    all_solves: list[float] = []
    first_plans: list[float] = []
    statuses: dict[str, int] = {}
    for i in mpc_idx:
        key = cache_key("mpc", tasks[i], 5.0, "MPCController.from_env", mpc_code)
        e = cache.get(key, functools.partial(mpc_episode, tasks[i]))
        st = np.asarray(e["solve_times"], dtype=np.float64)
        all_solves.extend(st.tolist())
        first_plans.append(e["initial_plan_time"])
        for k, v in e["statuses"].items():
            statuses[k] = statuses.get(k, 0) + v
        rows[i].update(
            mpc_convergence_time=e["convergence_time"],
            mpc_success=e["success"],
            mpc_final_error=e["final_error"],
            mpc_ratio=e["convergence_time"] / rows[i]["T_star"],
            mpc_solves=st.size,
            mpc_solve_median=float(np.median(st)) if st.size else math.nan,
            mpc_solve_p95=float(np.percentile(st, 95)) if st.size else math.nan,
            mpc_failures=e["failures"],
            mpc_initial_plan_time=e["initial_plan_time"],
        )
    print("mpc done", flush=True)

    rl = best_rl_agent(tasks, cache, executor)
    if rl is not None:
        for i, t in rl[1].items():
            rows[i]["rl_convergence_time"] = t
            rows[i]["rl_ratio"] = t / rows[i]["T_star"]
    if args.baselines_only:
        print(f"cache filled: {cache.hits} hits, {cache.misses} computed ({CACHE})")
        return
    baseline_wall = time.perf_counter() - started

    # ---- the expert on the same tasks, both objectives
    expert_started = time.perf_counter()
    for block, limit in [(rows, 5.0)] + [([r for r in low_rows if r["torque_limit"] == t], t) for t in LOW_TORQUES]:
        block_tasks = tasks if block is rows else low_tasks
        for row, column in zip(block, expert_columns(block_tasks, limit, executor), strict=True):
            row.update(column)
            for prefix in ("expert", "expert_effort"):
                row[f"{prefix}_ratio"] = row[f"{prefix}_convergence_time"] / row["T_star"]
    expert_wall = time.perf_counter() - expert_started
    print("expert done", flush=True)
    wall = time.perf_counter() - started

    # ---- write
    all_rows = rows + low_rows
    fields: list[str] = []
    for row in all_rows:
        fields += [k for k in row if k not in fields]
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(RESULTS / "limit.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields, restval="")
        writer.writeheader()
        writer.writerows(all_rows)

    def col(name: str, idx: list[int] | None = None, source: list[dict[str, Any]] | None = None) -> np.ndarray:
        base = rows if source is None else source
        sel = base if idx is None else [base[i] for i in idx]
        return np.array([float(r.get(name, math.nan)) for r in sel], dtype=np.float64)

    def med(values: np.ndarray) -> float:
        v = values[np.isfinite(values)]
        return float(np.median(v)) if v.size else math.nan

    paper, rand = [0, 1, 2], list(range(3, len(rows)))
    low_blocks = [[r for r in low_rows if r["torque_limit"] == t] for t in LOW_TORQUES]
    goal = 1.25
    md = ["# The physical limit: time-optimal rest-to-rest maneuvers, the expert and an MPC", ""]
    md += [
        f"Default env (torque limit 5 N m, dt = 0.01 s, 8 RK4 substeps). Tasks: the paper's 3 cases and "
        f"`random_suite({n_random}, seed={EVALUATION_SEED})`; the MPC runs on the 3 cases and the first "
        f"{len(mpc_idx) - 3} random tasks. Low-torque block: the 3 cases and the first {LOW_RANDOM} random "
        f"tasks at {' and '.join(f'{t:g}' for t in LOW_TORQUES)} N m. Wall time {wall:.0f} s, of which the "
        f"expert {expert_wall:.0f} s; T\\*, MPC and RL rows from `limit_cache.json` ({cache.hits} cached, "
        f"{cache.misses} computed in {baseline_wall:.0f} s).",
        "",
        "**T\\*** is the fastest rest-to-rest maneuver found under the torque limit: CasADi multiple shooting on the "
        "env's discretisation (torque held per interval, RK4), free final time, IPOPT, from "
        f"{rows[0]['starts']} initialisations (the expert's plan stretched to the limit, a straight line, random "
        "torque profiles), then refined on intervals ≤ one env step. It is the best local optimum found, not a "
        "certified global bound. **T_replay** rounds it up to whole env steps (a fixed-time re-solve with one "
        "interval per env step) and is executed in the env. **Ratio** = convergence time (shared metric) / T\\*. "
        'The expert runs with `objective="time"` (the default: each cycle\'s period is the shortest whole number '
        f"of control steps whose planned peak torque fits {TORQUE_MARGIN:g} × the limit) and with "
        f'`objective="effort"` (a period of at least 1 s and the least-effort plan inside {EFFORT_TORQUE_MARGIN:g} '
        "× the limit, the previous behaviour).",
        "",
        "## Summary",
        "",
        "| quantity | paper cases (3) | random suite |",
        "|---|---|---|",
        f"| IPOPT converged (best start) | {sum(bool(r['ipopt_converged']) for r in rows[:3])}/3 | "
        f"{sum(bool(r['ipopt_converged']) for r in rows[3:])}/{n_random} |",
        f"| T\\* median (s) | {fmt(med(col('T_star', paper)))} | {fmt(med(col('T_star', rand)))} |",
        f"| T\\* range (s) | {fmt(np.nanmin(col('T_star', paper)))}–{fmt(np.nanmax(col('T_star', paper)))} | "
        f"{fmt(np.nanmin(col('T_star', rand)))}–{fmt(np.nanmax(col('T_star', rand)))} |",
        f"| replay convergence time median (s) | {fmt(med(col('replay_convergence_time', paper)))} | "
        f"{fmt(med(col('replay_convergence_time', rand)))} |",
        f"| open-loop replay final error max (rad) | {fmt(np.nanmax(col('replay_none_error', paper)))} | "
        f"{fmt(np.nanmax(col('replay_none_error', rand)))} |",
    ]
    for prefix, label in (("expert", "expert, objective time"), ("expert_effort", "expert, objective effort")):
        md += [
            f"| {label}: success | {sum(bool(r[f'{prefix}_success']) for r in rows[:3])}/3 | "
            f"{sum(bool(r[f'{prefix}_success']) for r in rows[3:])}/{n_random} |",
            f"| {label}: convergence time median (s) | {fmt(med(col(f'{prefix}_convergence_time', paper)))} | "
            f"{fmt(med(col(f'{prefix}_convergence_time', rand)))} |",
            f"| **{label}: ratio median** (goal ≤ {goal}) | **{fmt(med(col(f'{prefix}_ratio', paper)), 2)}** | "
            f"**{fmt(med(col(f'{prefix}_ratio', rand)), 2)}** |",
            f"| {label}: peak torque median (N m) | {fmt(med(col(f'{prefix}_peak_torque', paper)), 2)} | "
            f"{fmt(med(col(f'{prefix}_peak_torque', rand)), 2)} |",
            f"| {label}: effort median (N² m² s) | {fmt(med(col(f'{prefix}_effort', paper)), 2)} | "
            f"{fmt(med(col(f'{prefix}_effort', rand)), 2)} |",
            f"| {label}: final error median (rad) | {fmt(med(col(f'{prefix}_final_error', paper)))} | "
            f"{fmt(med(col(f'{prefix}_final_error', rand)))} |",
        ]
    md += [
        f"| MPC success | {sum(bool(rows[i].get('mpc_success')) for i in mpc_idx[:3])}/3 | "
        f"{sum(bool(rows[i].get('mpc_success')) for i in mpc_idx[3:])}/{len(mpc_idx) - 3} |",
        f"| MPC convergence time median (s) | {fmt(med(col('mpc_convergence_time', paper)))} | "
        f"{fmt(med(col('mpc_convergence_time', mpc_idx[3:])))} |",
        f"| MPC ratio median | {fmt(med(col('mpc_ratio', paper)), 2)} | {fmt(med(col('mpc_ratio', mpc_idx[3:])), 2)} |",
        f"| MPC final error median (rad) | {fmt(med(col('mpc_final_error', paper)))} | "
        f"{fmt(med(col('mpc_final_error', mpc_idx[3:])))} |",
    ]
    if rl is None:
        md.append("| best RL agent convergence time | not available yet | not available yet |")
    else:
        md.append(
            f"| best RL agent (`{Path(rl[0]).parent.parent.name}/{Path(rl[0]).parent.name}`) convergence time "
            f"median (s), successes | {fmt(med(col('rl_convergence_time', paper)))}, "
            f"{int(np.isfinite(col('rl_convergence_time', paper)).sum())}/3 | "
            f"{fmt(med(col('rl_convergence_time', rand)))}, {int(np.isfinite(col('rl_convergence_time', rand)).sum())}"
            f"/{n_random} |"
        )
    md += [
        "",
        "## Low-torque block",
        "",
        "| torque limit (N m) | tasks | T\\* median (s) | expert (time) success | **expert (time) ratio median** | "
        "ratio range | expert (effort) success | expert (effort) ratio median | peak τ median time / effort (N m) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for limit, block in zip(LOW_TORQUES, low_blocks, strict=True):
        ratios = col("expert_ratio", source=block)
        md.append(
            f"| {limit:g} | {len(block)} | {fmt(med(col('T_star', source=block)))} | "
            f"{sum(bool(r['expert_success']) for r in block)}/{len(block)} | **{fmt(med(ratios), 2)}** | "
            f"{fmt(np.nanmin(ratios), 2)}–{fmt(np.nanmax(ratios), 2)} | "
            f"{sum(bool(r['expert_effort_success']) for r in block)}/{len(block)} | "
            f"{fmt(med(col('expert_effort_ratio', source=block)), 2)} | "
            f"{fmt(med(col('expert_peak_torque', source=block)), 2)} / "
            f"{fmt(med(col('expert_effort_peak_torque', source=block)), 2)} |"
        )
    low_all = col("expert_ratio", source=low_rows)
    verdicts = [("random suite", med(col("expert_ratio", rand)))] + [
        (f"{t:g} N m block", med(col("expert_ratio", source=b))) for t, b in zip(LOW_TORQUES, low_blocks, strict=True)
    ]
    verdicts.append(("low-torque block (both limits)", med(low_all)))
    md += ["", "## Against the goal (median ratio ≤ 1.25)", ""]
    for name, value in verdicts:
        if value <= goal:
            md.append(f"- {name}: median ratio {fmt(value, 3)}, within the goal.")
        else:
            md.append(
                f"- {name}: median ratio {fmt(value, 3)}, **misses the goal by {fmt(value - goal, 2)}** "
                f"({100 * (value / goal - 1):.0f} % over)."
            )
    if any(value > goal for _, value in verdicts):
        md += ["", *miss_note(rows, rand, low_rows)]
    solves = np.asarray(all_solves)
    md += [
        "",
        "## Solver cost",
        "",
        f"- Time-optimal planner per task (5 N m): wall median {fmt(med(col('solve_time')), 2)} s (max "
        f"{fmt(np.nanmax(col('solve_time')), 2)} s, NLP construction included); IPOPT alone median "
        f"{fmt(med(col('ipopt_time')), 2)} s over all starts, refinements and the rounded re-solve.",
        f"- MPC per-step solve ({solves.size} solves, horizon 1 s = 50 intervals of 2 env steps, re-plan every 4 "
        f"steps): median {1e3 * np.median(solves):.0f} ms, p95 {1e3 * np.percentile(solves, 95):.0f} ms, max "
        f"{1e3 * np.max(solves):.0f} ms. The control step is 10 ms and a re-plan is due every 40 ms, so the MPC is "
        "not real time on this machine. The episode's seeding plan (coarse time-optimal multi-start) took median "
        f"{fmt(med(np.asarray(first_plans)), 2)} s. Steps held inside the hold band (|e| ≤ 1e-3 rad, "
        "|θ̇| ≤ 1e-2 rad/s) are not solved. Cached rows keep the solve times of the run that computed them.",
        f"- MPC IPOPT statuses: {', '.join(f'{k} {v}' for k, v in sorted(statuses.items()))}.",
        "",
        "## Per task",
        "",
        "| task | τ limit (N m) | T\\* (s) | IPOPT | best start | T_replay (s) | replay error open loop / θ1 loop / "
        "TVLQR (rad) | solve (s) | expert period (s) | expert t (s) | **expert ratio** | expert peak τ (N m) "
        "| effort-objective t (s) / ratio | MPC t (s) | MPC error (rad) | MPC solve median/p95 (ms) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in all_rows:
        mpc_cells = (
            f"{fmt(r['mpc_convergence_time'], 2)} | {fmt(r['mpc_final_error'])} | "
            f"{1e3 * r['mpc_solve_median']:.0f}/{1e3 * r['mpc_solve_p95']:.0f}"
            if "mpc_success" in r
            else "— | — | —"
        )
        md.append(
            f"| {r['task']} | {r['torque_limit']:g} | {fmt(r['T_star'])} | {r['ipopt_status']} "
            f"({r['starts_converged']}/{r['starts']} starts) "
            f"| {r['best_init']} | {fmt(r['T_replay'], 2)} | {fmt(r.get('replay_none_error', math.nan), 2)} / "
            f"{fmt(r.get('replay_theta1_error', math.nan), 2)} / {fmt(r.get('replay_tvlqr_error', math.nan), 2)} "
            f"| {fmt(r['solve_time'], 2)} | {fmt(r['expert_first_period'], 2)} "
            f"| {fmt(r['expert_convergence_time'], 2)} | **{fmt(r['expert_ratio'], 2)}** "
            f"| {fmt(r['expert_peak_torque'], 2)} "
            f"| {fmt(r['expert_effort_convergence_time'], 2)} / {fmt(r['expert_effort_ratio'], 2)} | {mpc_cells} |"
        )
    md += [
        "",
        "Replay errors are max |wrapped error| at t = T_replay. The open-loop profile differs from the plan only by "
        "the float32 action; the θ1 loop is a computed-torque PD on joint 1 (20 rad/s), the TVLQR loop the "
        "expert's `tracking.tvlqr_gains` along the plan. Convergence times use the shared metric (first time after "
        "which the state stays inside |e| ≤ 0.01 rad, |θ̇| ≤ 0.05 rad/s to the end of the 10 s episode). "
        "The expert period is that of its first cycle; peak τ and effort (∫τ² dt) are over the whole episode.",
    ]
    data = {
        "rows": all_rows,
        "mpc_solve_times": all_solves,
        "mpc_statuses": statuses,
        "wall_s": wall,
        "expert_wall_s": expert_wall,
        "cache": {"hits": cache.hits, "computed": cache.misses, "file": CACHE.name},
    }
    data["executor"] = describe_executor(executor)
    md_path, _ = write_results("limit", "\n".join(md), data)
    print(md_path.read_text())


if __name__ == "__main__":
    main()
