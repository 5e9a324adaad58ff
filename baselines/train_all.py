"""Train the whole agent matrix (algorithms x seeds), one run after another, resumably.

    python baselines/train_all.py                       # every algorithm, seeds 0 1 2
    python baselines/train_all.py --algos ppo sac --seeds 0

A run whose ``config.yml`` already records its full budget is skipped; an interrupted run
resumes from its newest checkpoint. The order is seed-major (every algorithm's seed 0
first), so a partial matrix still covers every algorithm.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import yaml

HERE = Path(__file__).resolve().parent
ALGOS = ("ppo", "sac", "td3", "tqc", "her", "residual")


def budget(algo: str) -> int:
    env_id = "Underactuated2RGoal-v0" if algo == "her" else "Underactuated2R-v0"
    return int(float(yaml.safe_load((HERE / "hyperparams" / f"{algo}.yml").read_text())[env_id]["n_timesteps"]))


def done(algo: str, seed: int) -> bool:
    config = HERE / "models" / algo / f"seed{seed}" / "config.yml"
    if not config.is_file():
        return False
    return int(yaml.safe_load(config.read_text())["budget"]["env_steps"]) >= budget(algo)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algos", nargs="+", default=list(ALGOS), choices=ALGOS)
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    args = parser.parse_args()
    for seed in args.seeds:
        for algo in args.algos:
            if done(algo, seed):
                print(f"{algo} seed {seed}: done, skipped", flush=True)
                continue
            cmd = [sys.executable, str(HERE / "train.py"), "--algo", algo, "--seed", str(seed), "--no-progress"]
            print("+", " ".join(cmd), flush=True)
            subprocess.run(cmd, check=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
