"""SB3 training throughput on Underactuated2R-v0 against Pendulum-v1 with the same network.

The env should not be the bottleneck of training: PPO and SAC with identical networks
and settings learn on both envs in the same process, interleaved, and the table quotes
env-steps per second of ``model.learn`` and their ratio. PPO also runs on the native
vector env through the SB3 adapter.

    python benchmarks/training_overhead.py [--ppo-steps 32768] [--sac-steps 3000] [--rounds 2]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.env_util import make_vec_env

import underactuated2r  # noqa: F401  (registers the env)
from underactuated2r.envs.sb3 import make_sb3_vec_env

from common import write_results

NET = {"net_arch": [64, 64]}


def ppo_rate(venv_factory, steps: int) -> float:
    model = PPO(
        "MlpPolicy",
        venv_factory(),
        n_steps=256,
        batch_size=256,
        n_epochs=4,
        policy_kwargs=dict(NET),
        seed=0,
        device="cpu",
    )
    start = time.perf_counter()
    model.learn(total_timesteps=steps)
    return model.num_timesteps / (time.perf_counter() - start)


def sac_rate(env_id: str, steps: int) -> float:
    venv = make_vec_env(env_id, n_envs=1, seed=0)
    model = SAC("MlpPolicy", venv, learning_starts=500, batch_size=256, policy_kwargs=dict(NET), seed=0, device="cpu")
    start = time.perf_counter()
    model.learn(total_timesteps=steps)
    return model.num_timesteps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ppo-steps", type=int, default=32768)
    parser.add_argument("--sac-steps", type=int, default=3000)
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(1)
    runs = {
        "PPO, Underactuated2R-v0 (DummyVecEnv x8)": lambda: ppo_rate(
            lambda: make_vec_env("Underactuated2R-v0", n_envs=8, seed=0), args.ppo_steps
        ),
        "PPO, Pendulum-v1 (DummyVecEnv x8)": lambda: ppo_rate(
            lambda: make_vec_env("Pendulum-v1", n_envs=8, seed=0), args.ppo_steps
        ),
        "PPO, Underactuated2R-v0 (native vector env x8)": lambda: ppo_rate(
            lambda: make_sb3_vec_env(8, seed=0), args.ppo_steps
        ),
        "SAC, Underactuated2R-v0": lambda: sac_rate("Underactuated2R-v0", args.sac_steps),
        "SAC, Pendulum-v1": lambda: sac_rate("Pendulum-v1", args.sac_steps),
    }
    rates: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(args.rounds):
        for name, run in runs.items():
            rates[name].append(run())
            print(f"{name}: {rates[name][-1]:,.0f} steps/s", flush=True)
    med = {k: float(np.median(v)) for k, v in rates.items()}
    ppo_ratio = med["PPO, Underactuated2R-v0 (DummyVecEnv x8)"] / med["PPO, Pendulum-v1 (DummyVecEnv x8)"]
    sac_ratio = med["SAC, Underactuated2R-v0"] / med["SAC, Pendulum-v1"]
    lines = [
        "# SB3 training throughput (env-steps/s of `model.learn`, same network [64, 64], 1 torch thread)",
        "",
        "Target: PPO on Underactuated2R-v0 >= 0.9x its rate on Pendulum-v1.",
        "",
        "| run | env-steps/s (median) | rounds |",
        "|---|---:|---:|",
    ]
    lines += [f"| {k} | {v:,.0f} | {len(rates[k])} |" for k, v in med.items()]
    lines += [
        "",
        f"PPO ratio Underactuated2R / Pendulum (same vec env type): {ppo_ratio:.2f} "
        f"({'target met' if ppo_ratio >= 0.9 else 'target MISSED'}); SAC ratio: {sac_ratio:.2f}.",
    ]
    md, _ = write_results("training_overhead", "\n".join(lines), {"rates": rates, "medians": med})
    print(md.read_text())


if __name__ == "__main__":
    main()
