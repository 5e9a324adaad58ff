"""Native vector env against ``SyncVectorEnv`` of the single env, at N = 1, 64, 1024, 8192.

Env-steps per second = N x vector steps per second, with pre-drawn random actions, in
the same process and the same run. The native env is ``gym.make_vec(...,
vectorization_mode="vector_entry_point")``; the reference is ``vectorization_mode="sync"``.

    python benchmarks/vector_throughput.py [--sizes 1 64 1024 8192] [--seconds 2] [--profile-n 1024]

It also breaks one native step at ``--profile-n`` into its parts (the RK4 kernel with one
thread and split over all, the observation kernel, the info dict, and the rest of
``step``), in ns per arm-step, from mid-episode states, so a missed target comes with the
profile that explains it.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import underactuated2r  # noqa: F401  (registers the env)
from underactuated2r import model

from common import batch_threads, write_results  # benchmarks/common.py: the script's own folder is on sys.path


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


def ns_per_arm(call: Callable[[], object], n: int, seconds: float = 0.5) -> float:
    call()
    calls, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds or calls < 3:
        call()
        calls += 1
    return elapsed / calls / n * 1e9


def profile(n: int) -> dict[str, float]:
    """Where one native step's time goes at ``N = n``, in ns per arm-step."""
    env = gym.make_vec("Underactuated2R-v0", num_envs=n, vectorization_mode="vector_entry_point").unwrapped
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (n, 1)).astype(np.float32)
    for _ in range(300):  # profile mid-episode states (fast links), not the reset states
        env.step(actions)
    t = env.template
    states, torques, out = env.states.copy(), actions[:, 0] * t.torque_limit, np.empty_like(env.states)

    def kernel() -> None:
        model.step_batch_into(env._coefficients, states, torques, t.dt, t.substeps, out)

    _, errors = env._observe()
    mask, clipped = np.ones(n, dtype=bool), np.zeros(n, dtype=bool)
    with batch_threads(1):
        serial = ns_per_arm(kernel, n)
    parts = {
        "step (total)": ns_per_arm(lambda: env.step(actions), n),
        "RK4 kernel, split over threads": ns_per_arm(kernel, n),
        "RK4 kernel, one thread": serial,
        "observation kernel": ns_per_arm(env._observe, n),
        "info dict": ns_per_arm(lambda: env._infos(errors, clipped, mask), n),
    }
    parts["rest of step (actions, reward, flags)"] = (
        parts["step (total)"]
        - parts["RK4 kernel, split over threads"]
        - parts["observation kernel"]
        - parts["info dict"]
    )
    env.close()
    return parts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 1024, 8192])
    parser.add_argument("--seconds", type=float, default=2.0)
    parser.add_argument("--profile-n", type=int, default=1024)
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
        "Targets: native at N = 1024 >= 1,000,000 env-steps/s and >= 50x SyncVectorEnv at the same N.",
        "",
        "| N | native (env-steps/s) | SyncVectorEnv (env-steps/s) | native / sync |",
        "|---:|---:|---:|---:|",
    ]
    lines += [f"| {r['num_envs']} | {r['native']:,.0f} | {r['sync']:,.0f} | {r['ratio']:.1f} |" for r in rows]
    at_1024 = next((r for r in rows if r["num_envs"] == 1024), None)
    if at_1024 is not None:
        ok = at_1024["native"] >= 1e6 and at_1024["ratio"] >= 50
        lines += ["", f"Targets met at N = 1024: {'yes' if ok else 'NO'}."]
    parts = profile(args.profile_n)
    lines += [
        "",
        f"## Profile of one native step at N = {args.profile_n} ({model.worker_threads()} threads available)",
        "",
        "| part | ns per arm-step |",
        "|---|---:|",
    ]
    lines += [f"| {k} | {v:.0f} |" for k, v in parts.items()]
    lines += [
        "",
        "The RK4 kernel runs 8 substeps of 4 right-hand sides per arm, stage by stage over blocks of "
        f"{model._kernels._BLOCK} arms (vectorised); libm gives sin and cos of q2 once per step and the angle-addition "
        "series the rest.",
    ]
    if at_1024 is not None:
        lines[-1] += (
            f" 50x SyncVectorEnv at N = 1024 needs the whole step under about {1e9 / (50 * at_1024['sync']):.0f} ns per arm-step."
        )
    md, _ = write_results("vector_throughput", "\n".join(lines), {"rows": rows, "profile_ns_per_arm_step": parts})
    print(md.read_text())


if __name__ == "__main__":
    main()
