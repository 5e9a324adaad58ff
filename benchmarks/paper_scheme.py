"""The paper's steering scheme (printed and derived coefficients) on the paper's cases and a random suite.

Writes ``benchmarks/results/paper_scheme.md``, ``.csv`` and figures in the style of the
paper's Figs. 2-5. When ``underactuated2r.SteeringExpert`` exists, the reference expert is
scored on the same tasks and its row replaces the placeholder.

Usage: ``python benchmarks/paper_scheme.py [--n-random 100] [--seed 10000]``
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

import underactuated2r
from underactuated2r.control.paper_scheme import PaperSchemeController
from underactuated2r.envs.underactuated2r import Underactuated2REnv
from underactuated2r.evaluation import EvaluationResult, evaluate_policy
from underactuated2r.plotting import PANELS, plot_trajectory
from underactuated2r.tasks import paper_cases, random_suite

from common import RESULTS, machine_markdown, machine_record  # the script's own folder is on sys.path

EXPERT_PLACEHOLDER = "PLACEHOLDER: run `python benchmarks/paper_scheme.py --expert` to fill this row"


def provenance() -> list[str]:
    defaults = Underactuated2REnv()  # every policy below runs on the default env
    return [
        *machine_markdown(machine_record()).splitlines(),
        f"- underactuated2r {underactuated2r.__version__}; env defaults (dt {defaults.dt} s, {defaults.substeps} RK4 substeps, "
        f"torque limit {defaults.torque_limit} N m, 10 s)",
    ]


def cycle_trace(record: Any) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """|e2| and |dtheta2| at each cycle start and the cycle outcomes (paper-scheme diagnostics only)."""
    cycles = [c for c in record.diagnostics.get("cycles", []) if isinstance(c, dict) and "e2" in c and "state" in c]
    e2 = np.array([abs(c["e2"]) for c in cycles])
    dq2 = np.array([abs(c["state"][3]) for c in cycles])
    return e2, dq2, [str(c.get("status", "")) for c in cycles]


def summarize_suite(name: str, result: EvaluationResult) -> dict[str, Any]:
    s = result.summary
    statuses: dict[str, int] = {}
    e2_first, e2_last, dq2_after = [], [], []
    for r in result.records:
        e2, dq2, status = cycle_trace(r)
        for st in status:
            statuses[st] = statuses.get(st, 0) + 1
        if e2.size:
            e2_first.append(e2[0])
            e2_last.append(e2[-1])
        if dq2.size > 1:
            dq2_after.append(float(np.median(dq2[1:])))
    ratio = np.array(e2_last) / np.maximum(np.array(e2_first), 1e-12)
    return {
        "policy": name,
        **s,
        "cycle_status": ", ".join(f"{k}: {v}" for k, v in sorted(statuses.items())),
        "e2_first_median": float(np.median(e2_first)) if e2_first else math.nan,
        "e2_last_median": float(np.median(e2_last)) if e2_last else math.nan,
        "e2_grew_fraction": float(np.mean(ratio > 1)) if ratio.size else math.nan,
        "dtheta2_cycle_start_median": float(np.median(dq2_after)) if dq2_after else math.nan,
    }


def plot_case(record: Any, path: Path, title: str, window: float | None = None) -> None:
    # Figs. 2-4 show all four panels over the episode; Fig. 5 zooms on speeds and accelerations.
    panels = PANELS if window is None else ("speed", "acceleration")
    plot_trajectory(
        record.times, record.states, record.torques, record.task.target, path, title=title, window=window, panels=panels
    )


def expert_factory() -> Any:
    expert = getattr(underactuated2r, "SteeringExpert", None)
    if expert is None:
        raise SystemExit("--expert: underactuated2r.SteeringExpert is not available in this checkout")
    if not hasattr(expert, "from_env"):
        raise SystemExit("--expert: SteeringExpert has no from_env(env) constructor yet; add one to score it here")
    return lambda env: expert.from_env(env)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--n-random", type=int, default=100)
    parser.add_argument("--seed", type=int, default=10_000)
    parser.add_argument(
        "--expert", action="store_true", help="also score underactuated2r.SteeringExpert and fill its placeholder row"
    )
    args_list = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(args_list)
    if args.n_random < 1:
        parser.error("--n-random must be >= 1")
    RESULTS.mkdir(parents=True, exist_ok=True)
    suites = {
        "paper_cases": paper_cases(),
        f"random_{args.n_random}_seed{args.seed}": random_suite(args.n_random, args.seed),
    }
    policies: dict[str, Any] = {
        "paper scheme, printed coefficients": lambda env: PaperSchemeController.from_env(env, coefficients="printed"),
        "paper scheme, derived coefficients": lambda env: PaperSchemeController.from_env(env, coefficients="derived"),
    }
    expert = expert_factory() if args.expert else None
    if expert is not None:
        policies["reference expert (SteeringExpert)"] = expert
    summaries: list[dict[str, Any]] = []
    csv_rows: list[dict[str, Any]] = []
    paper_records: dict[str, Any] = {}
    started = time.perf_counter()
    for suite_name, tasks in suites.items():
        for policy_name, factory in policies.items():
            result = evaluate_policy(factory, tasks, keep_trajectories=suite_name == "paper_cases")
            summaries.append({"suite": suite_name, **summarize_suite(policy_name, result)})
            for record in result.records:
                e2, dq2, status = cycle_trace(record)
                csv_rows.append(
                    {
                        "suite": suite_name,
                        "policy": policy_name,
                        **record.as_row(),
                        "cycles_solved": sum(s == "solved" for s in status),
                        "cycles_no_real_solution": sum(s == "no_real_solution" for s in status),
                        "cycles_newton_failed": sum(s == "newton_failed" for s in status),
                        "abs_e2_per_cycle": " ".join(f"{v:.4g}" for v in e2),
                        "abs_dtheta2_per_cycle": " ".join(f"{v:.4g}" for v in dq2),
                    }
                )
            if suite_name == "paper_cases":
                paper_records[policy_name] = result.records
    elapsed = time.perf_counter() - started

    figures = []
    for i, record in enumerate(paper_records["paper scheme, printed coefficients"]):
        path = RESULTS / f"paper_scheme_fig{i + 2}_{record.task.name}.png"
        plot_case(record, path, f"Paper scheme (printed coefficients), {record.task.name}")
        figures.append(path.name)
    path = RESULTS / "paper_scheme_fig5_case1_first_2s.png"
    plot_case(paper_records["paper scheme, printed coefficients"][0], path, "Fig. 5 style: case 1, 0-2 s", window=2.0)
    figures.append(path.name)

    with open(RESULTS / "paper_scheme.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(csv_rows[0]))
        writer.writeheader()
        writer.writerows(csv_rows)

    lines = [
        "# The paper's steering scheme: closed-loop results",
        "",
        *provenance(),
        f"- wall time: {elapsed:.1f} s",
        "",
    ]
    lines += [
        "Success: both |e_i| <= 0.01 rad and |dtheta_i| <= 0.05 rad/s from some time to the end of the 10 s episode.",
        "Convergence time and final error as in `underactuated2r.metrics`. `|e2| first/last`: median over episodes of",
        "|theta2d - theta2| at the first and the last cycle start; `grew`: fraction of episodes where it grew;",
        "`|dtheta2| at cycle starts`: median over episodes of the median |dtheta2| at cycle starts 2..10.",
        "",
        "| suite | policy | n | success | t_conv median (s) | final error median (rad) | final error max (rad) | peak torque median (N m) | abs(e2) first | abs(e2) last | grew | abs(dtheta2) at cycle starts (rad/s) | cycle outcomes |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summaries:
        lines.append(
            f"| {s['suite']} | {s['policy']} | {int(s['n'])} | {s['success_rate']:.2f} | {s['convergence_time_median']:.3g} | "
            f"{s['final_error_median']:.3g} | {s['final_error_max']:.3g} | {s['peak_torque_median']:.3g} | "
            f"{s['e2_first_median']:.3g} | {s['e2_last_median']:.3g} | {s['e2_grew_fraction']:.2f} | "
            f"{s['dtheta2_cycle_start_median']:.3g} | {s['cycle_status']} |"
        )
    if expert is None:
        for suite_name in suites:
            lines.append(
                f"| {suite_name} | reference expert (SteeringExpert) | - | {EXPERT_PLACEHOLDER} | | | | | | | | | |"
            )
    lines += ["", "## Per paper case (printed coefficients)", ""]
    lines += [
        "| case | success | final error (rad) | abs(e2) at cycle starts | abs(dtheta2) at cycle starts (rad/s) |",
        "|---|---|---|---|---|",
    ]
    for record in paper_records["paper scheme, printed coefficients"]:
        e2, dq2, _ = cycle_trace(record)
        lines.append(
            f"| {record.task.name} | {record.metrics.success} | {record.metrics.final_error:.3g} | "
            f"{' '.join(f'{v:.3f}' for v in e2)} | {' '.join(f'{v:.3f}' for v in dq2)} |"
        )
    lines += ["", "## Figures (style of the paper's Figs. 2-5)", ""] + [f"- `{name}`" for name in figures]
    (RESULTS / "paper_scheme.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
