"""Native vector env against ``SyncVectorEnv`` of the single env, at N = 1, 64, 1024, 8192.

Env-steps per second = N x vector steps per second, with pre-drawn random actions, in
the same process and the same run. The native env is ``gym.make_vec(...,
vectorization_mode="vector_entry_point")``; the reference is ``vectorization_mode="sync"``.

    python benchmarks/vector_throughput.py [--sizes 1 64 1024 8192] [--seconds 2]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import underactuated2r  # noqa: F401  (registers the env)

from common import write_results  # benchmarks/common.py: the script's own folder is on sys.path


def env_steps_per_second(env: gym.vector.VectorEnv, seconds: float, seed: int = 0) -> float:
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (16, env.num_envs, 1)).astype(np.float32)
    env.step(actions[0])  # warm-up (numba dispatch, first allocations)
    steps, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds or steps < 3:
        env.step(actions[steps % 16])
        steps += 1
    return steps * env.num_envs / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 1024, 8192])
    parser.add_argument("--seconds", type=float, default=2.0)
    args = parser.parse_args()
    rows = []
    for n in args.sizes:
        native = gym.make_vec("Underactuated2R-v0", num_envs=n, vectorization_mode="vector_entry_point")
        sync = gym.make_vec("Underactuated2R-v0", num_envs=n, vectorization_mode="sync")
        rate_native = env_steps_per_second(native, args.seconds)
        rate_sync = env_steps_per_second(sync, args.seconds)
        rows.append({"num_envs": n, "native": rate_native, "sync": rate_sync, "ratio": rate_native / rate_sync})
        print(rows[-1], flush=True)
        native.close()
        sync.close()
    lines = [
        "# Vector env throughput (env-steps/s)",
        "",
        "Targets (issue 6): native at N = 1024 >= 1,000,000 env-steps/s and >= 50x SyncVectorEnv at the same N.",
        "",
        "| N | native (env-steps/s) | SyncVectorEnv (env-steps/s) | native / sync |",
        "|---:|---:|---:|---:|",
    ]
    lines += [f"| {r['num_envs']} | {r['native']:,.0f} | {r['sync']:,.0f} | {r['ratio']:.1f} |" for r in rows]
    at_1024 = next((r for r in rows if r["num_envs"] == 1024), None)
    if at_1024 is not None:
        ok = at_1024["native"] >= 1e6 and at_1024["ratio"] >= 50
        lines += ["", f"Targets met at N = 1024: {'yes' if ok else 'NO'}."]
    md, _ = write_results("vector_throughput", "\n".join(lines), {"rows": rows})
    print(md.read_text())


if __name__ == "__main__":
    main()
