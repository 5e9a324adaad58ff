"""Per-cycle planning cost of the reference expert, one thread against all threads, in one run.

    python benchmarks/planner.py [--n-random 100] [--rounds 2]

The expert runs the random evaluation suite (``random_suite(n, seed=10000)``, exact model)
once per thread setting and round, alternating, in the same process. Plans are
bit-identical for any thread count, so every setting times exactly the same cycles; the
table gives median, p95 and max plan time per cycle, the solver's per-cycle success rate,
and the speed-up of the split batches (targets: median <= 20 ms, p95 <= 200 ms).
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

import underactuated2r  # noqa: F401  (registers the env)
from underactuated2r import SteeringExpert, model
from underactuated2r.evaluation import evaluate_policy
from underactuated2r.model import ArmParameters
from underactuated2r.tasks import EVALUATION_SEED, random_suite

from common import batch_threads, warm_up_planner, write_results


def plan_times(n_random: int) -> tuple[np.ndarray, np.ndarray, list[Any]]:
    """Seconds per planned cycle, per-cycle success, and each task's final error (to check the settings agree)."""
    result = evaluate_policy(
        lambda env: SteeringExpert.from_env(env, params=ArmParameters()), random_suite(n_random, EVALUATION_SEED)
    )
    cycles = [c for rec in result.records for c in rec.diagnostics.get("cycles", [])]
    times = np.array([c["solve_time"] for c in cycles])
    success = np.array([c["success"] for c in cycles], dtype=bool)
    finals = [rec.metrics.final_error for rec in result.records]
    return times, success, finals


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-random", type=int, default=100)
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    settings = sorted({1, model.worker_threads()})
    warm_up_planner()

    times: dict[int, list[np.ndarray]] = {k: [] for k in settings}
    success: dict[int, np.ndarray] = {}
    finals: dict[int, list[Any]] = {}
    for _ in range(args.rounds):
        for threads in settings:
            with batch_threads(threads):
                t, s, f = plan_times(args.n_random)
            times[threads].append(t)
            success[threads], finals[threads] = s, f
            print(f"{threads} thread(s): median {np.median(t) * 1e3:.1f} ms over {t.size} cycles", flush=True)
    identical = all(finals[k] == finals[settings[0]] for k in settings)

    rows = []
    for threads in settings:
        per_cycle = np.median(np.stack(times[threads]), axis=0) * 1e3  # median over rounds, per cycle
        rows.append(
            {
                "threads": threads,
                "cycles": int(per_cycle.size),
                "median_ms": float(np.median(per_cycle)),
                "p95_ms": float(np.percentile(per_cycle, 95)),
                "max_ms": float(np.max(per_cycle)),
                "solver_success": float(success[threads].mean()),
            }
        )
    base = rows[0]
    lines = [
        "# Planner cost per cycle (reference expert, exact model)",
        "",
        f"Random suite of {args.n_random} tasks (seed {EVALUATION_SEED}), {args.rounds} rounds per setting, "
        "alternating in one process; per cycle, the median over rounds. "
        "Targets: median <= 20 ms, p95 <= 200 ms per cycle.",
        "",
        "| threads | cycles | median (ms) | p95 (ms) | max (ms) | solver success per cycle | speed-up of the median |",
        "|---:|---:|---:|---:|---:|---:|---:|",
    ]
    lines += [
        f"| {r['threads']} | {r['cycles']} | {r['median_ms']:.1f} | {r['p95_ms']:.1f} | {r['max_ms']:.1f} | "
        f"{r['solver_success']:.3f} | {base['median_ms'] / r['median_ms']:.2f} |"
        for r in rows
    ]
    best = rows[-1]
    met = best["median_ms"] <= 20.0 and best["p95_ms"] <= 200.0
    lines += [
        "",
        f"Final errors identical across thread settings: {'yes' if identical else 'NO'}. "
        f"Targets met with {best['threads']} thread(s): {'yes' if met else 'NO'}.",
    ]
    md, _ = write_results("planner", "\n".join(lines), {"rows": rows, "identical": identical})
    print(md.read_text())


if __name__ == "__main__":
    main()
