"""Hyperparameter search of one torque-level row through rl_zoo3's Optuna, on development seeds only.

    python benchmarks/tuning.py                                   # SAC: 30 trials of 1e5 env steps
    python benchmarks/tuning.py --algo tqc --n-trials 25 --storage postgresql://USER:PASSWORD@HOST/optuna

The search is ``python -m rl_zoo3.train -optimize`` on ``baselines/hyperparams/<algo>.yml``:
rl_zoo3's SAC/TQC search space (discount, learning rate, batch size, update interval with
one gradient step per step of the vector env, Polyak rate, network size), a TPE sampler
and a median pruner. Keys the search space does not sample (``n_envs``, ``use_sde``,
``ent_coef``, ``buffer_size``, ``learning_starts``) keep the file's values. Each trial
trains for ``--n-timesteps`` and is evaluated ``--n-evaluations`` times on
``--eval-episodes`` deterministic episodes; its objective is the mean return of the last
evaluation. rl_zoo3 seeds the environments with ``--seed`` (a development seed, below
10 000) and leaves the trial's network initialisation unseeded.

Trial 0 is enqueued at the point of the search space nearest the committed file, so the
committed hyperparameters are scored by the same objective at the same budget. The
committed file's gradient-step ratio is outside the space (rl_zoo3 ties the gradient
steps to the update interval); the report names every such difference.

After the trials, the committed-file trial and the best trial are scored by the shared
metrics on the development suite ``random_suite(10, seed=1000)``: success at every
tolerance of ``baselines/compare.py`` and the median final error, from the best
checkpoint rl_zoo3 kept for each trial.

The study lives in ``--storage`` (default: an SQLite file in ``--workdir``). Rerunning the
same command resumes it: only the missing trials run. Several processes or machines join
one study by running the command with one shared database URL; rl_zoo3 counts the trials
running elsewhere, so the study ends at ``--n-trials`` in all. A trial whose process was
killed stays "running" in the database and counts; ``--fail-running`` marks such trials
failed first (only when no other worker is running), and new trials take their place.

Writes ``benchmarks/results/tuning_<algo>.md`` and ``tuning_<algo>.json``.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import optuna
import yaml

import underactuated2r  # noqa: F401  (registers the env)
from underactuated2r.evaluation import evaluate_policy
from underactuated2r.evaluation.agents import SB3Agent, algorithm_class
from underactuated2r.tasks import random_suite

from common import RESULTS, write_results  # benchmarks/common.py: the script's own folder is on sys.path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "baselines"))
from compare import TOLERANCES, episodes, success_key, tolerance_summary  # noqa: E402  (baselines/compare.py)

ENV_ID = "Underactuated2R-v0"
DEVELOPMENT_SUITE = {"n": 10, "seed": 1000}
#: rl_zoo3's network-size names (``hyperparams_opt.convert_offpolicy_params``).
NET_ARCHS = {"small": [64, 64], "medium": [256, 256], "big": [400, 300]}
SEARCHABLE = ("sac", "tqc")
COMMITTED_ATTRIBUTE = "nearest_to_committed_file"


def committed_hyperparameters(algo: str) -> dict[str, Any]:
    """The committed file's entry for the standard env."""
    path = ROOT / "baselines" / "hyperparams" / f"{algo}.yml"
    return yaml.safe_load(path.read_text())[ENV_ID]


def nearest_search_point(hyperparams: dict[str, Any]) -> tuple[dict[str, Any], list[str]]:
    """rl_zoo3's SAC/TQC search parameters closest to ``hyperparams``, and what they change.

    Raises:
        ValueError: a committed network size or batch size the search space cannot express.
    """
    policy_kwargs = hyperparams.get("policy_kwargs", "dict()")
    if isinstance(policy_kwargs, str):
        policy_kwargs = eval(policy_kwargs, {"dict": dict})  # rl_zoo3 reads this field the same way
    net_arch = list(policy_kwargs.get("net_arch", [256, 256]))
    names = [name for name, layers in NET_ARCHS.items() if layers == net_arch]
    if not names:
        raise ValueError(f"policy_kwargs.net_arch must be one of {list(NET_ARCHS.values())}, got {net_arch}")
    batch_size_pow = math.log2(int(hyperparams["batch_size"]))
    if not batch_size_pow.is_integer() or not 2 <= batch_size_pow <= 11:
        raise ValueError(f"batch_size must be a power of two in [4, 2048], got {hyperparams['batch_size']}")
    train_freq = int(hyperparams.get("train_freq", 1))
    point = {
        "one_minus_gamma": 1.0 - float(hyperparams["gamma"]),
        "batch_size_pow": int(batch_size_pow),
        "learning_rate": float(hyperparams["learning_rate"]),
        "train_freq": train_freq,
        "tau": float(hyperparams["tau"]),
        "net_arch": names[0],
    }
    changed = []
    if int(hyperparams.get("gradient_steps", 1)) != train_freq:
        changed.append(
            f"gradient_steps {hyperparams.get('gradient_steps', 1)} -> {train_freq} (the search ties it to train_freq)"
        )
    dropped = sorted(set(policy_kwargs) - {"net_arch"})
    if dropped:
        changed.append(f"policy_kwargs {', '.join(dropped)} dropped (the search sets policy_kwargs to net_arch only)")
    return point, changed


def finished(study: optuna.Study) -> list[optuna.trial.FrozenTrial]:
    done = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    return [t for t in study.get_trials(deepcopy=False) if t.state in done]


def enqueue_committed_point(study: optuna.Study, point: dict[str, Any]) -> None:
    """Queue the committed file's point unless a finished, waiting or running trial already holds it."""
    keep = (
        optuna.trial.TrialState.COMPLETE,
        optuna.trial.TrialState.PRUNED,
        optuna.trial.TrialState.WAITING,
        optuna.trial.TrialState.RUNNING,
    )
    if not any(t.user_attrs.get(COMMITTED_ATTRIBUTE) for t in study.get_trials(deepcopy=False) if t.state in keep):
        study.enqueue_trial(point, user_attrs={COMMITTED_ATTRIBUTE: True})


def fail_running_trials(study: optuna.Study) -> list[int]:
    """Mark the study's running trials failed (left by killed workers); their numbers."""
    stale = [t.number for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,))]
    for number in stale:
        study.tell(number, state=optuna.trial.TrialState.FAIL)
    return stale


def run_trials(args: argparse.Namespace, storage: str) -> None:
    """Trials of the shared study until it holds ``--n-trials``, through rl_zoo3 in a child process."""
    command = [
        sys.executable, "-m", "rl_zoo3.train", "--algo", args.algo, "--env", ENV_ID,
        "--gym-packages", "underactuated2r", "--conf-file", str(ROOT / "baselines" / "hyperparams" / f"{args.algo}.yml"),
        "-optimize", "--max-total-trials", str(args.n_trials), "--n-jobs", "1", "--n-timesteps", str(int(args.n_timesteps)),
        "--n-evaluations", str(args.n_evaluations), "--eval-episodes", str(args.eval_episodes), "--n-eval-envs", "1",
        "--sampler", "tpe", "--pruner", "median", "--n-startup-trials", str(args.n_startup_trials),
        "--storage", storage, "--study-name", args.study_name, "--seed", str(args.seed), "--device", "cpu",
        "--no-optim-plots", "--optimization-log-path", str(args.workdir / "trials"), "-f", str(args.workdir / "logs"),
    ]  # fmt: skip
    subprocess.run(command, check=True, cwd=args.workdir, env={**os.environ, "OMP_NUM_THREADS": "1"})


def development_score(algo: str, trial: optuna.trial.FrozenTrial, workdir: Path) -> dict[str, float] | None:
    """Success per tolerance and median final error of the trial's best checkpoint on the development suite."""
    checkpoint = workdir / "trials" / f"trial_{trial.number}" / "best_model.zip"
    if not checkpoint.exists():
        return None
    agent = SB3Agent(algorithm_class(algo).load(checkpoint, device="cpu"))
    tasks = random_suite(DEVELOPMENT_SUITE["n"], DEVELOPMENT_SUITE["seed"])
    result = evaluate_policy(agent, tasks, seed=DEVELOPMENT_SUITE["seed"], keep_trajectories=True)
    per_episode = episodes(result)
    return {**tolerance_summary(per_episode), "final_error_median": float(np.median(per_episode["final_error"]))}


def trial_row(trial: optuna.trial.FrozenTrial) -> dict[str, Any]:
    duration = trial.duration.total_seconds() if trial.duration is not None else math.nan
    return {
        "number": trial.number,
        "state": trial.state.name,
        "objective": trial.value if trial.value is not None else math.nan,
        "intermediate": {str(k): v for k, v in sorted(trial.intermediate_values.items())},
        "params": dict(trial.params),
        "committed_file": bool(trial.user_attrs.get(COMMITTED_ATTRIBUTE)),
        "wall_time_s": duration,
    }


def format_params(params: dict[str, Any]) -> str:
    shown = []
    for key, value in params.items():
        if key == "one_minus_gamma":
            shown.append(f"gamma {1 - value:.4f}")
        elif key == "batch_size_pow":
            shown.append(f"batch {2**value}")
        elif isinstance(value, float):
            shown.append(f"{key} {value:.3g}")
        else:
            shown.append(f"{key} {value}")
    return ", ".join(shown)


def markdown(
    args: argparse.Namespace, rows: list[dict[str, Any]], failed: list[int], changed: list[str], scores: dict[str, Any]
) -> str:
    lines = [
        f"# Hyperparameter search: `{args.algo}` on {ENV_ID}",
        "",
        f"rl_zoo3 `-optimize` on `baselines/hyperparams/{args.algo}.yml`: {len(rows)} trials of "
        f"{args.n_timesteps:.0e} env steps, TPE sampler ({args.n_startup_trials} random start-up trials), median "
        f"pruner, {args.n_evaluations} evaluations of {args.eval_episodes} deterministic episodes per trial, "
        f"environments seeded with {args.seed}. Objective: the mean return of the last evaluation (higher is better).",
        "",
        "Finished trials first, best first, then the pruned ones (a pruned trial's value is its return when it "
        "was stopped, at fewer env steps)."
        + (
            f" Failed and left out (a killed worker or an error): trial {', '.join(map(str, failed))}."
            if failed
            else ""
        ),
        "",
        "Trial marked * is the search-space point nearest the committed file"
        + (f" ({'; '.join(changed)})." if changed else "."),
        "",
        "| trial | state | objective | evaluations | wall (s) | parameters |",
        "|---:|---|---:|---|---:|---|",
    ]
    for row in sorted(rows, key=lambda r: (r["state"] != "COMPLETE", -np.nan_to_num(r["objective"], nan=-np.inf))):
        marks = "*" if row["committed_file"] else ""
        evaluations = ", ".join(f"{v:.0f}" for v in row["intermediate"].values())
        lines.append(
            f"| {row['number']}{marks} | {row['state'].lower()} | {row['objective']:.1f} | {evaluations} | "
            f"{row['wall_time_s']:.0f} | {format_params(row['params'])} |"
        )
    steps = sum(len(row["intermediate"]) for row in rows) * args.n_timesteps / args.n_evaluations
    wall = sum(np.nan_to_num(row["wall_time_s"]) for row in rows)
    lines += [
        "",
        f"The search trained {steps:,.0f} env steps in all (to each trial's last evaluation), in {wall / 60:.0f} min "
        "of trial wall time.",
        "",
        f"## On the development suite, `random_suite({DEVELOPMENT_SUITE['n']}, seed={DEVELOPMENT_SUITE['seed']})`",
        "",
        "Each trial's best checkpoint, scored by the shared metrics.",
        "",
        "| trial | " + " | ".join(f"success at {p:g} rad" for p, _ in TOLERANCES) + " | median final error (rad) |",
        "|---|" + "---:|" * (len(TOLERANCES) + 1),
    ]
    for label, score in scores.items():
        if score is None:
            lines.append(f"| {label} | " + " | ".join("—" for _ in range(len(TOLERANCES) + 1)) + " |")
            continue
        cells = [f"{score[success_key(p)]:.0%}" for p, _ in TOLERANCES]
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {score['final_error_median']:.3f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", choices=SEARCHABLE, default="sac")
    parser.add_argument("--n-trials", type=int, default=30, help="trials in the study, the committed point included")
    parser.add_argument("--n-timesteps", type=float, default=1e5, help="env steps per trial")
    parser.add_argument("--n-evaluations", type=int, default=4)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--n-startup-trials", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0, help="environment seed of the trials (below 10 000)")
    parser.add_argument("--workdir", type=Path, default=ROOT / "tmp" / "tuning")
    parser.add_argument("--storage", default=None, help="SQLAlchemy URL (default: sqlite in --workdir)")
    parser.add_argument("--study-name", default=None, help="default: <algo>-underactuated2r")
    parser.add_argument("--results-dir", type=Path, default=RESULTS, help="where the report goes")
    parser.add_argument("--fail-running", action="store_true", help="mark running trials failed first (killed workers)")
    args = parser.parse_args(argv)
    if not 0 <= args.seed < 10_000:
        parser.error(f"--seed must be in [0, 10000) (evaluation seeds start at 10000), got {args.seed}")
    if args.n_trials < 1:
        parser.error(f"--n-trials must be >= 1, got {args.n_trials}")
    args.workdir = args.workdir.resolve()
    args.workdir.mkdir(parents=True, exist_ok=True)
    args.study_name = args.study_name or f"{args.algo}-underactuated2r"
    storage = args.storage or f"sqlite:///{args.workdir / (args.study_name + '.db')}"

    point, changed = nearest_search_point(committed_hyperparameters(args.algo))
    study = optuna.create_study(storage=storage, study_name=args.study_name, direction="maximize", load_if_exists=True)
    if args.fail_running:
        for number in fail_running_trials(study):
            print(f"trial {number} was running: marked failed")
    enqueue_committed_point(study, point)
    started = time.perf_counter()
    if len(finished(study)) < args.n_trials:
        run_trials(args, storage)
    study = optuna.load_study(study_name=args.study_name, storage=storage)
    trials = finished(study)
    rows = [trial_row(t) for t in trials]
    failed_numbers = [t.number for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.FAIL,))]

    complete = [t for t in trials if t.state == optuna.trial.TrialState.COMPLETE]
    committed = [t for t in trials if t.user_attrs.get(COMMITTED_ATTRIBUTE)]
    best = max(complete, key=lambda t: t.value) if complete else None
    labels: dict[int, list[str]] = {}
    for label, trial in (("committed file*", committed[0] if committed else None), ("best", best)):
        if trial is not None:
            labels.setdefault(trial.number, []).append(label)
    by_number = {t.number: t for t in trials}
    scores: dict[str, Any] = {
        f"{' and '.join(names)} (trial {number})": development_score(args.algo, by_number[number], args.workdir)
        for number, names in labels.items()
    }
    data = {
        "algo": args.algo,
        "study_name": args.study_name,
        "n_timesteps": args.n_timesteps,
        "n_evaluations": args.n_evaluations,
        "eval_episodes": args.eval_episodes,
        "seed": args.seed,
        "committed_point": point,
        "committed_point_changes": changed,
        "best_trial": best.number if best is not None else None,
        "trials": rows,
        "failed_trials": failed_numbers,
        "development_suite": DEVELOPMENT_SUITE,
        "development_scores": scores,
        "this_call_wall_time_s": time.perf_counter() - started,
    }
    report = markdown(args, rows, failed_numbers, changed, scores)
    md_path, _ = write_results(f"tuning_{args.algo}", report, data, args.results_dir)
    print(f"wrote {md_path}")


if __name__ == "__main__":
    main()
