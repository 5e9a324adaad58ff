"""SB3 fine-tuning of a cycle-gradient agent: PPO on Underactuated2RCycle-v0 from the agent's own weights.

    python baselines/finetune_cycle.py --seeds 0 1 2 3 4     # apg_cycle/seed<k> -> apg_ppo_cycle/seed<k>
    python baselines/finetune_cycle.py --quick               # smoke sizes, into a scratch folder

The start is a ``baselines/models/apg_cycle/seed<k>`` agent (``baselines/cycle_gradient.py``),
loaded as the SB3 ``PPO`` it is, with its policy network, features extractor and action
parameterisation (``joint1_to_target``). PPO then trains it on the cycle env's own reward
(minus the cycle-end error, ``Underactuated2RCycleEnv``) with a small learning rate and
the agent's small action noise, so that it refines the policy rather than relearning it.
The value network starts untrained; ``value_warmup`` rollouts train it alone first.

Training tasks are the env's default distribution, reset with seeds below 10 000
(``--seed-offset``); the learning curve is ``cycle_gradient.dev_metrics`` on
``random_suite(200, seed=1000)``, before and after. The output folder is an ordinary
cycle-level agent folder (``level: cycle``) that ``SB3Agent.load`` loads.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cycle_gradient as cg  # baselines/cycle_gradient.py
import numpy as np
import torch
import yaml
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

from underactuated2r.envs.cycle import Underactuated2RCycleEnv
from underactuated2r.tasks import EVALUATION_SEED, random_suite

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "baselines" / "models"


@dataclass
class FineTuning:
    timesteps: int = 20_000  # cycles
    n_envs: int = 4
    n_steps: int = 64
    batch_size: int = 64
    n_epochs: int = 5
    learning_rate: float = 3e-5
    clip_range: float = 0.1
    gamma: float = 0.9
    gae_lambda: float = 0.9
    value_warmup: int = 10
    evaluate_every: int = 5_000
    dev_tasks: int = 200

    @classmethod
    def quick(cls) -> FineTuning:
        return cls(timesteps=128, n_envs=2, n_steps=16, batch_size=16, value_warmup=1, evaluate_every=64, dev_tasks=4)


def dev_row(
    model: PPO,
    cycle: cg.TorchCycle,
    dev: tuple[torch.Tensor, torch.Tensor],
    steps: int,
    before: dict[str, float],
    clock: float,
) -> dict[str, Any]:
    """One learning-curve row; env steps and wall time count the source agent's training too."""
    return {
        "env_steps": int(before["env_steps"] + steps * cycle.n),
        "fine_tuning_cycles": steps,
        **cg.dev_metrics(model, cycle, dev),
        "wall_time_s": round(before["wall_time_s"] + clock, 1),
    }


def finetune(source: Path, output: Path, ft: FineTuning, seed: int, command: str) -> dict[str, Any]:
    if not 0 <= seed < EVALUATION_SEED // 1000:
        raise ValueError(f"seed must lie in [0, {EVALUATION_SEED // 1000}), got {seed}")
    config = yaml.safe_load((source / "config.yml").read_text())
    env_kwargs = dict(config["env_kwargs"])
    venv = make_vec_env(Underactuated2RCycleEnv, n_envs=ft.n_envs, seed=1000 * seed, env_kwargs=env_kwargs)
    model = PPO.load(source / "model.zip", env=venv, device="cpu", seed=seed, custom_objects={
        "learning_rate": ft.learning_rate, "n_steps": ft.n_steps, "batch_size": ft.batch_size, "n_epochs": ft.n_epochs,
        "clip_range": ft.clip_range, "gamma": ft.gamma, "gae_lambda": ft.gae_lambda,
    })  # fmt: skip
    cycle = cg.TorchCycle(Underactuated2RCycleEnv(**env_kwargs))
    suite = random_suite(ft.dev_tasks, cg.DEV_SUITE_SEED)
    dev = tuple(
        torch.tensor(np.array(v), dtype=torch.float64)
        for v in ([t.initial_state for t in suite], [t.target for t in suite])
    )
    start_wall, start_cpu = time.perf_counter(), time.process_time()
    source_budget = config["budget"]
    curve = [dev_row(model, cycle, dev, 0, source_budget, 0.0)]
    actor = [
        *model.policy.mlp_extractor.policy_net.parameters(),
        *model.policy.action_net.parameters(),
        model.policy.log_std,
    ]
    rollout = ft.n_envs * ft.n_steps
    warmup = ft.value_warmup * rollout
    for p in actor:
        p.requires_grad_(False)
    model.learn(warmup, reset_num_timesteps=True)
    for p in actor:
        p.requires_grad_(True)
    done = warmup
    while done < warmup + ft.timesteps:
        chunk = min(ft.evaluate_every, warmup + ft.timesteps - done)
        model.learn(chunk, reset_num_timesteps=False)
        done = model.num_timesteps
        curve.append(dev_row(model, cycle, dev, done, source_budget, time.perf_counter() - start_wall))
        print(
            " ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in curve[-1].items()), flush=True
        )
    output.mkdir(parents=True, exist_ok=True)
    # A fresh optimizer keeps the folder small: Adam's moments would triple model.zip.
    model.policy.optimizer = model.policy.optimizer_class(
        model.policy.parameters(), lr=ft.learning_rate, **model.policy.optimizer_kwargs
    )
    model.save(output / "model.zip")
    with (output / "evaluations.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(curve[0]))
        writer.writeheader()
        writer.writerows(curve)
    wall, cpu = time.perf_counter() - start_wall, time.process_time() - start_cpu
    out = {
        "algo": "ppo",
        "level": "cycle",
        "env_id": config["env_id"],
        "env_kwargs": env_kwargs,
        "seed": seed,
        "method": f"PPO fine-tuning of {source.relative_to(ROOT) if source.is_relative_to(ROOT) else source}",
        "init_from": str(source.relative_to(ROOT) if source.is_relative_to(ROOT) else source),
        "hyperparams": asdict(ft),
        "budget": {
            "fine_tuning_cycles": int(done),
            "env_steps": int(source_budget["env_steps"] + done * cycle.n),
            "wall_time_s": round(source_budget["wall_time_s"] + wall, 1),
            "cpu_time_s": round(source_budget["cpu_time_s"] + cpu, 1),
            "fine_tuning_wall_time_s": round(wall, 1),
        },
        "dev_before": curve[0],
        "final_dev": curve[-1],
        "command": command,
        "git_commit": cg.git_commit(),
    }
    (output / "config.yml").write_text(yaml.safe_dump(out, sort_keys=False))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--source-root", type=Path, default=MODELS / "apg_cycle")
    parser.add_argument("--output-root", type=Path, default=None)
    parser.add_argument("--timesteps", type=int, default=None, help="fine-tuning cycles")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    ft = FineTuning.quick() if args.quick else FineTuning()
    if args.timesteps is not None:
        ft.timesteps = args.timesteps
    root = args.output_root or (Path("/tmp/apg_ppo_quick") if args.quick else MODELS / "apg_ppo_cycle")
    command = ("python baselines/finetune_cycle.py " + " ".join(sys.argv[1:] if argv is None else argv)).strip()
    for seed in args.seeds:
        out = finetune(args.source_root / f"seed{seed}", root / f"seed{seed}", ft, seed, command)
        print(f"seed {seed}: before {out['dev_before']}, after {out['final_dev']}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
