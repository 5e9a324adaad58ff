"""Train the whole agent matrix (algorithms x seeds), resumably: one run after another, or in parallel.

    python baselines/train_all.py                       # every row, seeds 0-4
    python baselines/train_all.py --algos ppo sac --seeds 0
    python baselines/train_all.py --executor ray        # one Ray task per (algorithm, seed)
    python baselines/train_all.py --workers 3           # three local runs at a time

A run whose ``config.yml`` already records its full budget is skipped; an interrupted run
resumes from its newest checkpoint. The order is seed-major (every algorithm's seed 0
first), so a partial matrix still covers every algorithm.

With ``--executor ray`` or ``--workers N`` every (algorithm, seed) is one task that runs
``baselines/train.py`` in a subprocess, its output appended to ``<run>/train.log``, and a
line is printed as each task completes. Each run has its own output folder and
checkpoints, so a task lost with its worker (Ray retries it) or with the whole matrix
resumes from its newest checkpoint; on a cluster the output folder must be one that every
node sees. Options that this script does not know (``--eval-freq``, ``--n-envs``,
``--conf-file``, ...) are passed on to every ``train.py``. With ``--max-wall-time S`` each
run checkpoints and stops after S seconds of training, so that no sitting exceeds a wall-time
limit; running the same command again continues every unfinished run.
"""

from __future__ import annotations

import argparse
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import yaml

from underactuated2r import _progress
from underactuated2r.evaluation.executors import add_executor_arguments, executor_from_options, map_tasks

HERE = Path(__file__).resolve().parent
MODELS = HERE / "models"
#: Each row of the matrix: its SB3 algorithm, trained from ``baselines/hyperparams/<row>.yml``.
ROWS = {
    "ppo": "ppo",
    "ppo_log": "ppo",
    "sac": "sac",
    "td3": "td3",
    "tqc": "tqc",
    "her": "her",
    "residual": "residual",
}
ALGOS = tuple(ROWS)


def budget(algo: str, timesteps: int | None = None) -> int:
    """Env steps of a full run of a row: ``timesteps`` when given, else its hyperparameter file's ``n_timesteps``."""
    if timesteps is not None:
        return int(timesteps)
    env_id = "Underactuated2RGoal-v0" if ROWS[algo] == "her" else "Underactuated2R-v0"
    return int(float(yaml.safe_load((HERE / "hyperparams" / f"{algo}.yml").read_text())[env_id]["n_timesteps"]))


def output_folder(algo: str, seed: int, root: Path = MODELS) -> Path:
    return root / algo / f"seed{seed}"


def done(algo: str, seed: int, root: Path = MODELS, timesteps: int | None = None) -> bool:
    config = output_folder(algo, seed, root) / "config.yml"
    if not config.is_file():
        return False
    return int(yaml.safe_load(config.read_text())["budget"]["env_steps"]) >= budget(algo, timesteps)


def command(algo: str, seed: int, root: Path, timesteps: int | None, extra: list[str]) -> list[str]:
    """The ``train.py`` command line of one run of a row."""
    cmd = [sys.executable, str(HERE / "train.py"), "--algo", ROWS[algo], "--seed", str(seed), "--no-progress"]
    if ROWS[algo] != algo:
        cmd += ["--conf-file", str(HERE / "hyperparams" / f"{algo}.yml")]
    if root != MODELS or ROWS[algo] != algo:
        cmd += ["--output", str(output_folder(algo, seed, root))]
    if timesteps is not None:
        cmd += ["--timesteps", str(timesteps)]
    return cmd + list(extra)


def train_one(common: dict[str, Any], index: int, run: tuple[str, int]) -> dict[str, Any]:
    """One (algorithm, seed) in a subprocess, its output appended to ``train.log``: one task of the matrix."""
    del index
    algo, seed = run
    root = Path(common["root"])
    output = output_folder(algo, seed, root)
    output.mkdir(parents=True, exist_ok=True)
    cmd = command(algo, seed, root, common["timesteps"], common["extra"])
    started = time.perf_counter()
    with (output / "train.log").open("a") as log:
        log.write("+ " + " ".join(cmd) + "\n")
        log.flush()
        returncode = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, check=False).returncode
    lines = (output / "train.log").read_text().splitlines()
    return {
        "algo": algo,
        "seed": seed,
        "returncode": returncode,
        "wall_s": time.perf_counter() - started,
        "host": socket.gethostname(),
        "last_line": lines[-1] if lines else "",
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algos", nargs="+", default=list(ALGOS), choices=ALGOS)
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--timesteps", type=int, default=None, help="budget of every run (default: its YAML file's)")
    parser.add_argument("--output-root", type=Path, default=MODELS, help="runs go to <root>/<algo>/seed<k>/")
    add_executor_arguments(parser)
    args, extra = parser.parse_known_args(argv)
    if args.timesteps is not None and args.timesteps < 1:
        parser.error("--timesteps must be >= 1")
    executor = executor_from_options(args.executor, args.workers)
    root = args.output_root.resolve()
    todo: list[tuple[str, int]] = []
    for seed in args.seeds:
        for algo in args.algos:
            if done(algo, seed, root, args.timesteps):
                print(f"{algo} seed {seed}: done, skipped", flush=True)
            else:
                todo.append((algo, seed))
    if executor is None:
        for algo, seed in todo:
            cmd = command(algo, seed, root, args.timesteps, extra)
            print("+", " ".join(cmd), flush=True)
            subprocess.run(cmd, check=True)
        return 0

    def report(index: int, result: dict[str, Any]) -> None:
        if result["returncode"] != 0:
            status = f"FAILED (exit {result['returncode']})"
        elif done(result["algo"], result["seed"], root, args.timesteps):
            status = "finished"
        else:
            status = "stopped before its budget, resumable"
        log = output_folder(result["algo"], result["seed"], root) / "train.log"
        _progress.notice(
            f"{result['algo']} seed {result['seed']}: {status} in {result['wall_s']:.0f} s on {result['host']}"
            f" ({log}: {result['last_line']})"
        )

    if __name__ != "__main__":  # imported, e.g. by a test: workers cannot import this script by its name
        import cloudpickle

        cloudpickle.register_pickle_by_value(sys.modules[__name__])
    common = {"root": str(root), "timesteps": args.timesteps, "extra": extra}
    results = map_tasks(train_one, common, todo, executor, progress=True, desc="runs", unit="run", on_result=report)
    failed = [f"{r['algo']} seed {r['seed']}" for r in results if r["returncode"] != 0]
    if failed:
        print(f"failed: {', '.join(failed)}; rerun to resume them from their newest checkpoints", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
