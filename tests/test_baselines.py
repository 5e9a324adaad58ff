"""Smoke tests of the RL training pipeline: every algorithm trains a few hundred steps."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

yaml = pytest.importorskip("yaml", reason='the RL baselines need the "rl" extra (pyyaml, stable-baselines3)')
pytest.importorskip("stable_baselines3", reason='the RL baselines need the "rl" extra (pyyaml, stable-baselines3)')
pytest.importorskip("sb3_contrib", reason='the RL baselines need the "rl" extra (pyyaml, stable-baselines3)')

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "baselines"))
sys.path.insert(0, str(ROOT / "benchmarks"))

import train  # baselines/train.py, a script

from underactuated2r.evaluation import evaluate_policy, paper_cases
from underactuated2r.evaluation.agents import SB3Agent


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3", "tqc", "her", "residual"])
def test_each_algorithm_trains_saves_and_loads(algo: str, tmp_path: Path) -> None:
    out = tmp_path / algo
    argv = ["--algo", algo, "--seed", "0", "--timesteps", "300", "--n-envs", "2", "--eval-freq", "150"]
    argv += ["--eval-tasks", "1", "--checkpoint-freq", "150", "--output", str(out), "--no-progress"]
    assert train.main(argv) == 0
    config = yaml.safe_load((out / "config.yml").read_text())
    assert config["algo"] == algo and config["budget"]["env_steps"] >= 300
    curve = (out / "evaluations.csv").read_text().splitlines()
    assert curve[0].startswith("timesteps,") and len(curve) >= 3
    agent = SB3Agent.load(out)
    record = evaluate_policy(agent, paper_cases()[:1], env_id=agent.env_id, max_steps=50).records[0]
    assert np.isfinite(record.metrics.final_error)


def test_training_resumes_from_the_latest_checkpoint(tmp_path: Path) -> None:
    argv = ["--algo", "sac", "--timesteps", "200", "--eval-freq", "1000", "--eval-tasks", "1"]
    argv += ["--checkpoint-freq", "100", "--output", str(tmp_path), "--no-progress"]
    assert train.main(argv) == 0
    argv[argv.index("200")] = "400"
    assert train.main(argv) == 0
    config = yaml.safe_load((tmp_path / "config.yml").read_text())
    assert config["budget"]["env_steps"] == 400
    assert (tmp_path / "checkpoints" / "rl_model_replay_buffer_400_steps.pkl").is_file()


def test_rl_zoo3_entry_point_trains(tmp_path: Path) -> None:
    # Only look rl_zoo3 up: importing it would patch gymnasium's TimeLimit for the rest of the session.
    if importlib.util.find_spec("rl_zoo3") is None:
        pytest.skip("rl_zoo3 is not installed")
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "sac", "--env", "Underactuated2R-v0"]
    cmd += ["--gym-packages", "underactuated2r", "--conf-file", str(ROOT / "baselines/hyperparams/sac.yml")]
    cmd += ["-n", "200", "--log-folder", str(tmp_path), "--eval-freq", "-1", "--seed", "0"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    assert list(tmp_path.glob("sac/Underactuated2R-v0_*/Underactuated2R-v0.zip"))


def test_bad_arguments_are_rejected() -> None:
    with pytest.raises(SystemExit):
        train.parse_args(["--algo", "a2c"])
    with pytest.raises(SystemExit):
        train.parse_args(["--algo", "ppo", "--timesteps", "0"])
    with pytest.raises(ValueError, match="no SB3 model"):
        SB3Agent.load("/nonexistent/agent")


def test_comparison_table_has_the_expected_columns(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import csv

    import compare  # baselines/compare.py

    import common  # benchmarks/common.py

    models = tmp_path / "models"
    argv = ["--algo", "ppo", "--timesteps", "128", "--n-envs", "2", "--eval-freq", "1000", "--eval-tasks", "1"]
    assert train.main([*argv, "--output", str(models / "ppo" / "seed0"), "--no-progress"]) == 0
    monkeypatch.setattr(compare, "MODELS", models)
    monkeypatch.setattr(compare, "RESULTS", tmp_path / "results")
    monkeypatch.setattr(common, "RESULTS", tmp_path / "results")
    assert compare.main(["--quick", "--name", "table"]) == 0
    with (tmp_path / "results" / "table.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert set(compare.COLUMNS) == set(rows[0])
    assert {r["policy"] for r in rows} >= {"expert", "ppo"}
    assert {r["suite"] for r in rows} == {"paper", "random100"}
    text = (tmp_path / "results" / "table.md").read_text()
    assert "| policy | suite | seeds | success |" in text and "## Machine" in text
