"""Speed-up of an evaluation fanned out: serial against 2 local processes and a 2-CPU local Ray, in one run.

    python benchmarks/scaling.py                 # the expert on random_suite(100), the SAC agent on 20
    python benchmarks/scaling.py --tasks 40 --agent-tasks 0 --workers 4

Two workloads: the expert (``SteeringExpert.from_env``) on ``random_suite(100,
seed=10000)``, short episodes once it holds the target, and the committed SAC agent
(``baselines/models/sac/seed0``, passed as its folder) on ``random_suite(20,
seed=10000)``, full 10 s episodes of network inference; the agent needs the ``rl``
extra. Each executor runs the same ``evaluate_policy`` call twice: the first call includes its
start-up (spawning the worker processes, starting Ray and its workers, loading the
package there), the second is warm, as every later call of a benchmark that makes many
(the robustness sweep makes one per grid point and controller). Every parallel run's
records are checked against the serial ones, field by field. The machine is shared with
other jobs, so the numbers depend on its load at the time; the serial reference runs in
the same run for that reason.

Writes ``benchmarks/results/scaling.md`` and ``scaling.json``.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

import underactuated2r  # noqa: F401  (registers the env)
from underactuated2r import SteeringExpert
from underactuated2r.evaluation import EvaluationResult, evaluate_policy, random_suite
from underactuated2r.evaluation.executors import Executor, connect_ray, describe_executor
from underactuated2r.evaluation.harness import without_wall_clock

from common import warm_up_planner, write_results  # benchmarks/common.py: the script's own folder is on sys.path

ROOT = Path(__file__).resolve().parents[1]
AGENT = ROOT / "baselines" / "models" / "sac" / "seed0"


def same_records(a: EvaluationResult, b: EvaluationResult) -> bool:
    """Task, metrics and diagnostics equal (NaN equal to NaN), wall-clock timings aside."""
    try:
        assert [r.task for r in a.records] == [r.task for r in b.records]
        for x, y in zip(a.records, b.records, strict=True):
            np.testing.assert_equal(x.metrics.as_dict(), y.metrics.as_dict())
            np.testing.assert_equal(without_wall_clock(x.diagnostics), without_wall_clock(y.diagnostics))
    except AssertionError:
        return False
    return True


def timed(executor: Executor, policy: Any, tasks: list, reference: EvaluationResult | None) -> dict[str, Any]:
    """Two calls on ``executor``: the first with its start-up, the second warm."""
    walls = []
    result = None
    for _ in range(2):
        started = time.perf_counter()
        result = evaluate_policy(policy, tasks, executor=executor)
        walls.append(time.perf_counter() - started)
    assert result is not None
    return {
        **describe_executor(executor),
        "first_call_s": walls[0],
        "warm_call_s": walls[1],
        "equal_to_serial": True if reference is None else same_records(result, reference),
        "success_rate": result.summary["success_rate"],
        "result": result,
    }


def workload(name: str, policy: Any, tasks: list, workers: int, ray: bool) -> list[dict[str, Any]]:
    """Serial, then ``workers`` local processes, then Ray: one row each, speed-ups against serial warm."""
    runs = [timed(None, policy, tasks, None)]
    serial = runs[0]["result"]
    runs.append(timed(workers, policy, tasks, serial))
    if ray:
        started = time.perf_counter()
        connect_ray(num_cpus=workers)
        ray_start = time.perf_counter() - started
        runs.append(timed("ray", policy, tasks, serial))
        runs[-1]["first_call_s"] += ray_start  # starting the local cluster is part of its first call
    base = runs[0]["warm_call_s"]
    for run in runs:
        run["workload"] = name
        run["speedup_warm"] = base / run["warm_call_s"]
        run["speedup_first"] = base / run["first_call_s"]
    return runs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", type=int, default=100, help="the expert's random_suite(n, seed=10000)")
    parser.add_argument("--agent-tasks", type=int, default=20, help="the SAC agent's suite size (0: skip it)")
    parser.add_argument("--workers", type=int, default=2, help="local processes, and CPUs of the local Ray")
    parser.add_argument("--no-ray", action="store_true", help="skip Ray (when the distributed extra is missing)")
    args = parser.parse_args(argv)
    if args.tasks < 1 or args.agent_tasks < 0 or args.workers < 1:
        parser.error("--tasks and --workers must be >= 1, --agent-tasks >= 0")
    warm_up_planner()
    ray = not args.no_ray
    runs = workload("expert", SteeringExpert.from_env, random_suite(args.tasks, seed=10_000), args.workers, ray)
    has_agent = args.agent_tasks and AGENT.is_dir() and importlib.util.find_spec("stable_baselines3") is not None
    if has_agent:
        suite = random_suite(args.agent_tasks, seed=10_000)
        runs += workload("SAC agent", str(AGENT), suite, args.workers, ray)

    names = {"serial": "serial (this process)", "processes": f"{args.workers} local processes"}
    lines = [
        "# Scaling: one evaluation, serial against 2 workers",
        "",
        f"`evaluate_policy(policy, random_suite(n, seed=10000), executor=...)`: the expert "
        f"(`SteeringExpert.from_env`, n = {args.tasks}; short episodes once it holds the target)"
        + (
            f" and the committed SAC agent (`baselines/models/sac/seed0` as its folder, n = {args.agent_tasks}; "
            "10 s of network inference per episode)"
            if has_agent
            else ""
        )
        + ". Each executor runs the call twice: the first includes its start-up (spawning the worker processes, "
        "starting the local Ray cluster, loading the package and the agent there), the second is warm. "
        "Speed-up = serial warm wall time / this wall time. The records of every run are compared with the "
        "serial ones.",
        "",
        "| workload | executor | workers | first call (s) | warm call (s) | speed-up, warm | speed-up, first call "
        "| records equal to serial | success rate |",
        "|---|---|---:|---:|---:|---:|---:|---|---:|",
    ]
    for run in runs:
        name = names.get(run["executor"]) or f"Ray, local cluster ({run['workers']} CPUs)"
        lines.append(
            f"| {run['workload']} | {name} | {run['workers']} | {run['first_call_s']:.1f} | {run['warm_call_s']:.1f} "
            f"| {run['speedup_warm']:.2f}x | {run['speedup_first']:.2f}x "
            f"| {'yes' if run['equal_to_serial'] else 'NO'} | {run['success_rate']:.2f} |"
        )
    lines += [
        "",
        f"The ideal speed-up is {args.workers}x. The machine is shared with other jobs (its cores are below), so "
        "the workers compete with them for the CPUs; on an idle machine the warm speed-up comes closer to it.",
    ]
    data = {
        "workloads": {"expert": args.tasks, "SAC agent": args.agent_tasks if has_agent else 0},
        "runs": [{k: v for k, v in run.items() if k != "result"} for run in runs],
        "all_equal_to_serial": all(run["equal_to_serial"] for run in runs),
    }
    md_path, _ = write_results("scaling", "\n".join(lines), data)
    print(md_path.read_text())
    return 0 if data["all_equal_to_serial"] and all(math.isfinite(r["warm_call_s"]) for r in runs) else 1


if __name__ == "__main__":
    raise SystemExit(main())
