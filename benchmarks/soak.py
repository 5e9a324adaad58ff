"""Soak test: 10^6 env steps with random actions and autoreset; memory flat, values finite.

Usage::

    .venv/bin/python benchmarks/soak.py                  # 10^6 vector-env steps + 2x10^5 single-env steps
    .venv/bin/python benchmarks/soak.py --steps 100000   # shorter

Two segments:

1. the native vector env (``gym.make_vec(..., vectorization_mode="vector_entry_point")``,
   autoreset built in), ``--num-envs`` arms, random actions;
2. one ``gym.make`` env inside every perturbation wrapper at once (domain randomisation,
   a disturbance, lag, torque noise, action delay, measurement noise, observation delay),
   reset by hand on truncation, which exercises the generalised-torque kernel and the
   wrappers' queues.

Every observation, reward and state is checked to be finite. The resident set size
(``VmRSS`` of ``/proc/self/status``) is sampled throughout; the verdict compares the
last sample with the one after the first tenth of the run (warm-up: numba, caches).
Writes ``benchmarks/results/soak.md`` and ``soak.json``. Not part of CI.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import underactuated2r  # noqa: F401  (registers the env)
from underactuated2r import ENV_ID
from underactuated2r.envs.perturbations import apply_perturbations

from common import write_results

#: A leak of one float array per step would show as tens of MB over 10^6 steps; this is the allowed noise.
MAX_GROWTH_MB = 5.0


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def vector_segment(total_steps: int, num_envs: int, seed: int) -> dict[str, Any]:
    env = gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point")
    env.action_space.seed(seed)
    obs, info = env.reset(seed=seed)
    iterations = total_steps // num_envs
    every = max(1, iterations // 100)
    samples: list[tuple[int, float]] = []
    episodes, nonfinite, max_speed = 0, 0, 0.0
    started = time.perf_counter()
    for k in range(iterations):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        states = info["state"]
        finite = np.isfinite(obs).all() and np.isfinite(reward).all() and np.isfinite(states).all()
        nonfinite += 0 if finite else 1
        episodes += int(np.count_nonzero(terminated | truncated))
        max_speed = max(max_speed, float(np.max(np.abs(states[:, 2:]))))
        if k % every == 0 or k == iterations - 1:
            samples.append(((k + 1) * num_envs, rss_mb()))
    wall = time.perf_counter() - started
    env.close()
    return summary("vector env", iterations * num_envs, episodes, nonfinite, max_speed, samples, wall, num_envs)


def single_segment(total_steps: int, seed: int) -> dict[str, Any]:
    env = apply_perturbations(
        gym.make(ENV_ID),
        scales={"m2": (0.75, 1.25), "l1": (0.75, 1.25)},
        values={"b2": (0.0, 1e-3), "coulomb2": (0.0, 1e-3)},
        angle_sigma=1e-3,
        speed_sigma=1e-2,
        torque_sigma=0.05,
        time_constant=0.02,
        action_delay=2,
        observation_delay=1,
        disturbance={"joint": 2, "magnitude": (-0.05, 0.05), "start": (0.0, 9.0), "kind": "impulse"},
    )
    env.action_space.seed(seed)
    obs, info = env.reset(seed=seed)
    every = max(1, total_steps // 100)
    samples: list[tuple[int, float]] = []
    episodes, nonfinite, max_speed = 0, 0, 0.0
    started = time.perf_counter()
    for k in range(total_steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        finite = np.isfinite(obs).all() and np.isfinite(reward) and np.isfinite(info["state"]).all()
        nonfinite += 0 if finite else 1
        max_speed = max(max_speed, float(np.max(np.abs(info["state"][2:]))))
        if terminated or truncated:
            episodes += 1
            obs, info = env.reset()
        if k % every == 0 or k == total_steps - 1:
            samples.append((k + 1, rss_mb()))
    wall = time.perf_counter() - started
    env.close()
    return summary(
        "single env, all perturbation wrappers", total_steps, episodes, nonfinite, max_speed, samples, wall, 1
    )


def summary(
    name: str,
    steps: int,
    episodes: int,
    nonfinite: int,
    max_speed: float,
    samples: list[tuple[int, float]],
    wall: float,
    num_envs: int,
) -> dict[str, Any]:
    rss = np.array([s[1] for s in samples])
    warm = rss[max(1, len(rss) // 10)]
    growth = float(rss[-1] - warm)
    return {
        "segment": name,
        "num_envs": num_envs,
        "steps": steps,
        "episodes": episodes,
        "nonfinite_steps": nonfinite,
        "max_abs_speed": max_speed,
        "rss_start_mb": float(rss[0]),
        "rss_after_warmup_mb": float(warm),
        "rss_end_mb": float(rss[-1]),
        "rss_max_mb": float(rss.max()),
        "growth_after_warmup_mb": growth,
        "wall_s": wall,
        "steps_per_s": steps / wall,
        "passed": nonfinite == 0 and growth <= MAX_GROWTH_MB,
        "rss_samples": samples,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=1_000_000, help="vector-env steps (all envs together)")
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument("--single-steps", type=int, default=200_000, help="single-env steps")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    results = [vector_segment(args.steps, args.num_envs, args.seed), single_segment(args.single_steps, args.seed)]
    lines = [
        "# Soak test",
        "",
        "Random actions (seeded), autoreset, every observation, reward and state checked finite; RSS from "
        f"`/proc/self/status`, growth measured from the end of the first tenth (warm-up). Pass: no non-finite "
        f"value and growth ≤ {MAX_GROWTH_MB} MB.",
        "",
        "| segment | envs | steps | episodes | non-finite steps | max abs speed (rad/s) | RSS start / after warm-up / end / max (MB) | growth (MB) | steps/s | verdict |",
        "|---|---:|---:|---:|---:|---:|---|---:|---:|---|",
    ]
    for r in results:
        lines.append(
            f"| {r['segment']} | {r['num_envs']} | {r['steps']:,} | {r['episodes']:,} | {r['nonfinite_steps']} | "
            f"{r['max_abs_speed']:.1f} | {r['rss_start_mb']:.1f} / {r['rss_after_warmup_mb']:.1f} / "
            f"{r['rss_end_mb']:.1f} / {r['rss_max_mb']:.1f} | {r['growth_after_warmup_mb']:+.2f} | "
            f"{r['steps_per_s']:,.0f} | {'pass' if r['passed'] else 'FAIL'} |"
        )
    lines += ["", "The machine is shared (2 cores, other jobs running), so steps/s is only indicative."]
    md, _ = write_results("soak", "\n".join(lines), {"segments": results})
    print("\n".join(lines))
    print(f"wrote {md}")
    return 0 if all(r["passed"] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
