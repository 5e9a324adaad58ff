"""The expert's planning model at 4 and at 8 RK4 substeps per control step, on the env's 8.

    python benchmarks/planning_substeps.py [--n-random 40] [--no-progress]

The expert plans on its model's discrete flow (RK4, torque held over each control step)
and tracks the plan with a TVLQR on the same flow. The env integrates with 8 substeps;
this script measures what planning with 4 (cheaper) instead of 8 (the env's own flow)
costs or gains: success rate, convergence time, final error and plan time per cycle, on
the paper's three cases plus ``random_suite(n, seed=10000)``, exact model.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

import underactuated2r  # noqa: F401  (registers the env)
from underactuated2r import SteeringExpert
from underactuated2r.evaluation import EvaluationResult, evaluate_policy
from underactuated2r.tasks import EVALUATION_SEED, paper_cases, random_suite

from common import warm_up_planner, write_results

SETTINGS = (4, 8)


def run(substeps: int, n_random: int, progress: bool) -> tuple[EvaluationResult, EvaluationResult]:
    """The paper cases and the random suite with the expert planning at ``substeps``."""

    def expert(env: Any) -> SteeringExpert:
        return SteeringExpert.from_env(env, substeps=substeps)

    paper = evaluate_policy(expert, paper_cases(), progress=progress)
    suite = evaluate_policy(expert, random_suite(n_random, EVALUATION_SEED), progress=progress)
    return paper, suite


def row(substeps: int, paper: EvaluationResult, suite: EvaluationResult) -> dict[str, Any]:
    records = paper.records + suite.records
    summary = EvaluationResult(records).summary
    cycles = [c for rec in records for c in rec.diagnostics.get("cycles", [])]
    times = np.array([c["solve_time"] for c in cycles]) * 1e3
    return {
        "substeps": substeps,
        "episodes": len(records),
        "paper_success": [bool(r.metrics.success) for r in paper.records],
        "success_rate": summary["success_rate"],
        "convergence_time_median": summary["convergence_time_median"],
        "final_error_median": summary["final_error_median"],
        "cycles": int(times.size),
        "plan_ms_median": float(np.median(times)),
        "plan_ms_p95": float(np.percentile(times, 95)),
        "planner_failures": int(sum(rec.diagnostics.get("planner_failures", 0) for rec in records)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-random", type=int, default=40)
    parser.add_argument("--no-progress", dest="progress", action="store_false")
    args = parser.parse_args()
    warm_up_planner()
    rows = []
    for substeps in SETTINGS:
        rows.append(row(substeps, *run(substeps, args.n_random, args.progress)))
        r = rows[-1]
        print(
            f"substeps {substeps}: success {r['success_rate']:.3f}, median plan {r['plan_ms_median']:.1f} ms",
            flush=True,
        )
    lines = [
        "# Planning substeps: the expert's planning model at 4 and 8 RK4 substeps (env: 8)",
        "",
        f"The paper's 3 cases plus a random suite of {args.n_random} tasks (seed {EVALUATION_SEED}), exact model, "
        "one 10 s episode each. Convergence time over successes; plan time per planned cycle.",
        "",
        "| planning substeps | episodes | paper cases solved | success rate | median convergence (s) | "
        "median final error (rad) | cycles | median plan (ms) | p95 plan (ms) | planner failures |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    lines += [
        f"| {r['substeps']} | {r['episodes']} | {sum(r['paper_success'])}/{len(r['paper_success'])} | "
        f"{r['success_rate']:.3f} | {r['convergence_time_median']:.2f} | {r['final_error_median']:.2e} | "
        f"{r['cycles']} | {r['plan_ms_median']:.1f} | {r['plan_ms_p95']:.1f} | {r['planner_failures']} |"
        for r in rows
    ]
    md, _ = write_results("planning_substeps", "\n".join(lines), {"rows": rows})
    print(md.read_text())


if __name__ == "__main__":
    main()
