"""Single-env step rate of Underactuated2R-v0 against Gymnasium's classic-control envs.

All envs are built with ``gym.make`` in the same process and measured with
``gymnasium.utils.performance.benchmark_step`` (random actions from ``action_space.sample``,
auto-reset), interleaved over several rounds; the table quotes medians and ratios from
the same run. A second measurement runs the same code with ``NUMBA_DISABLE_JIT=1`` in a
subprocess, to show what compiling the physics kernels buys.

    python benchmarks/env_throughput.py [--duration 2] [--rounds 3]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import timeit

import gymnasium as gym
import numpy as np
from gymnasium.utils.performance import benchmark_step

import underactuated2r  # noqa: F401  (registers the env)

from common import write_results  # benchmarks/common.py: the script's own folder is on sys.path

ENVS = ("Underactuated2R-v0", "Acrobot-v1", "Pendulum-v1", "CartPole-v1")


def step_only_rate(env_id: str, n: int = 20000) -> float:
    """Steps/s of ``env.step`` alone with a fixed action (no sampling, no resets)."""
    env = gym.make(env_id)
    env.reset(seed=0)
    action = env.action_space.sample()
    env.step(action)
    seconds = timeit.timeit(lambda: env.step(action), number=n)
    return n / seconds


def measure(duration: float, rounds: int) -> dict[str, list[float]]:
    rates: dict[str, list[float]] = {name: [] for name in ENVS}
    for _ in range(rounds):
        for name in ENVS:
            rates[name].append(benchmark_step(gym.make(name), target_duration=duration, seed=0))
    return rates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=2.0, help="seconds per measurement")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds")
    parser.add_argument("--json-only", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    rates = measure(args.duration, args.rounds)
    medians = {k: float(np.median(v)) for k, v in rates.items()}
    if args.json_only:  # the NUMBA_DISABLE_JIT child: report and stop
        print(json.dumps(medians))
        return
    step_only = {name: step_only_rate(name) for name in ENVS[:2]}
    child = subprocess.run(
        [sys.executable, __file__, "--duration", str(min(args.duration, 1.0)), "--rounds", "1", "--json-only"],
        env={**os.environ, "NUMBA_DISABLE_JIT": "1"},
        capture_output=True,
        text=True,
        check=True,
    )
    interpreted = json.loads(child.stdout.strip().splitlines()[-1])
    ours = medians["Underactuated2R-v0"]
    lines = [
        "# Env step throughput (single env, `gym.make`, `benchmark_step`)",
        "",
        "Target: Underactuated2R-v0 >= 2x Acrobot-v1 at the default `substeps` (8).",
        "",
        "| env | steps/s (median) | rounds | ratio Underactuated2R / env |",
        "|---|---:|---:|---:|",
    ]
    for name in ENVS:
        lines.append(f"| {name} | {medians[name]:,.0f} | {len(rates[name])} | {ours / medians[name]:.2f} |")
    lines += [
        "",
        f"`env.step` alone with a fixed action: Underactuated2R-v0 {step_only['Underactuated2R-v0']:,.0f} steps/s, "
        f"Acrobot-v1 {step_only['Acrobot-v1']:,.0f} steps/s "
        f"(ratio {step_only['Underactuated2R-v0'] / step_only['Acrobot-v1']:.2f}).",
        "",
        f"Same code with `NUMBA_DISABLE_JIT=1` (kernels interpreted by Python): "
        f"Underactuated2R-v0 {interpreted['Underactuated2R-v0']:,.0f} steps/s, Acrobot-v1 "
        f"{interpreted['Acrobot-v1']:,.0f} steps/s: numba speeds the env up "
        f"{ours / interpreted['Underactuated2R-v0']:.1f}x.",
        "",
        f"Target met: {'yes' if ours >= 2 * medians['Acrobot-v1'] else 'NO'} "
        f"({ours / medians['Acrobot-v1']:.2f}x Acrobot-v1).",
    ]
    data = {"rates": rates, "medians": medians, "step_only": step_only, "numba_disabled": interpreted}
    md, _ = write_results("env_throughput", "\n".join(lines), data)
    print(md.read_text())


if __name__ == "__main__":
    main()
