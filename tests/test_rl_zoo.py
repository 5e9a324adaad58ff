"""rl_zoo3 works end to end from the ``rl`` extra: Optuna tuning into a shared SQL study, training and enjoy.

Several machines join one study by passing the same ``--storage`` URL and ``--study-name``;
here two trials go into a sqlite file, and the study read back from that file must hold
both, finished, with a value each. The runs are tiny (a few thousand env steps): this
checks the plumbing, not the tuning.
"""

from __future__ import annotations

import importlib.util
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

REASON = 'rl_zoo3 comes with the "rl" extra'
# Only look rl_zoo3 up: importing it patches gymnasium's TimeLimit process-wide (it adds
# info["TimeLimit.truncated"]), which would change every later test's env. It runs in subprocesses.
if importlib.util.find_spec("rl_zoo3") is None:
    pytest.skip(REASON, allow_module_level=True)
optuna = pytest.importorskip("optuna", reason=REASON)

ROOT = Path(__file__).resolve().parents[1]
PPO_HYPERPARAMETERS = ROOT / "baselines" / "hyperparams" / "ppo.yml"
COMMON = ["--algo", "ppo", "--env", "Underactuated2R-v0", "--gym-packages", "underactuated2r", "-f", "logs"]


def zoo(tmp_path: Path, module: str, *args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "MPLBACKEND": "Agg", "OMP_NUM_THREADS": "1"}
    done = subprocess.run(
        [sys.executable, "-m", module, *COMMON, *args], cwd=tmp_path, env=env, capture_output=True, text=True,
        timeout=900,
    )  # fmt: skip
    assert done.returncode == 0, f"{module} failed:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    return done


def test_optimize_writes_two_trials_to_a_shared_sqlite_study_and_its_report(tmp_path: Path) -> None:
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    zoo(
        tmp_path, "rl_zoo3.train", "--conf-file", str(PPO_HYPERPARAMETERS), "-optimize", "--n-trials", "2",
        "--n-timesteps", "2000", "--n-evaluations", "1", "--eval-episodes", "1", "--n-eval-envs", "1",
        "--storage", storage, "--study-name", "shared", "--sampler", "random", "--pruner", "none",
        "--n-jobs", "1", "--seed", "0", "--no-optim-plots",
    )  # fmt: skip
    study = optuna.load_study(study_name="shared", storage=storage)
    finished = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert len(finished) == 2
    assert all(t.value is not None and math.isfinite(t.value) for t in finished)
    assert list((tmp_path / "logs" / "ppo").glob("report_*.csv")), "the optimisation report was not written"


def test_train_then_enjoy(tmp_path: Path) -> None:
    zoo(
        tmp_path, "rl_zoo3.train", "--conf-file", str(PPO_HYPERPARAMETERS), "--n-timesteps", "512", "--seed", "0",
        "--eval-freq", "-1", "--hyperparams", "n_envs:1", "n_steps:256", "batch_size:64",
    )  # fmt: skip
    saved = list((tmp_path / "logs" / "ppo").glob("Underactuated2R-v0_*/Underactuated2R-v0.zip"))
    assert len(saved) == 1
    zoo(tmp_path, "rl_zoo3.enjoy", "--exp-id", "0", "-n", "50", "--no-render", "--deterministic")
