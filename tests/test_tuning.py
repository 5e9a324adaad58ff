"""``benchmarks/tuning.py``: rl_zoo3's Optuna search with the committed file as trial 0, resumable.

The committed file's point must be what rl_zoo3's own sampler turns back into the
committed hyperparameters (checked by rl_zoo3's conversion, in a child process), and a
rerun of a finished study must run no trial. The trials are tiny: this checks the
plumbing, not the tuning.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest

REASON = 'rl_zoo3 comes with the "rl" extra'
# Only look rl_zoo3 up: importing it patches gymnasium's TimeLimit process-wide.
if importlib.util.find_spec("rl_zoo3") is None:
    pytest.skip(REASON, allow_module_level=True)
optuna = pytest.importorskip("optuna", reason=REASON)

TINY = ["--n-trials", "2", "--n-timesteps", "2000", "--n-evaluations", "1", "--eval-episodes", "1"]


def test_rl_zoo3_turns_the_enqueued_point_back_into_the_committed_file(tuning_benchmark: ModuleType) -> None:
    committed = tuning_benchmark.committed_hyperparameters("sac")
    point, changed = tuning_benchmark.nearest_search_point(committed)
    script = (
        "import json, sys; from rl_zoo3.hyperparams_opt import convert_offpolicy_params; "
        "print(json.dumps(convert_offpolicy_params(json.loads(sys.argv[1]))))"
    )
    done = subprocess.run(
        [sys.executable, "-c", script, json.dumps(point)], capture_output=True, text=True, check=True, timeout=300
    )
    converted = json.loads(done.stdout.strip().splitlines()[-1])
    assert converted["gamma"] == pytest.approx(committed["gamma"], abs=1e-12)
    for key in ("batch_size", "learning_rate", "tau", "train_freq"):
        assert converted[key] == committed[key], key
    assert converted["policy_kwargs"]["net_arch"] == [256, 256]
    # What the search space cannot express is named, not silently changed.
    assert converted["gradient_steps"] != committed["gradient_steps"]
    assert any("gradient_steps" in change for change in changed)
    assert any("log_std_init" in change for change in changed)


def test_a_net_arch_outside_the_search_space_is_a_clear_error(tuning_benchmark: ModuleType) -> None:
    committed = tuning_benchmark.committed_hyperparameters("sac")
    with pytest.raises(ValueError, match="net_arch"):
        tuning_benchmark.nearest_search_point({**committed, "policy_kwargs": "dict(net_arch=[32, 32, 32])"})
    with pytest.raises(ValueError, match="batch_size"):
        tuning_benchmark.nearest_search_point({**committed, "batch_size": 300})


def test_the_study_runs_its_trials_once_and_a_rerun_resumes_it(tuning_benchmark: ModuleType, tmp_path: Path) -> None:
    results = tmp_path / "results"
    args = [*TINY, "--n-startup-trials", "1", "--workdir", str(tmp_path / "study"), "--results-dir", str(results)]
    tuning_benchmark.main(args)
    storage = f"sqlite:///{tmp_path / 'study' / 'sac-underactuated2r.db'}"
    study = optuna.load_study(study_name="sac-underactuated2r", storage=storage)
    first = [(t.number, t.datetime_start) for t in study.trials]
    assert len(first) == 2
    committed = [t for t in study.trials if t.user_attrs.get(tuning_benchmark.COMMITTED_ATTRIBUTE)]
    assert [t.number for t in committed] == [0]
    assert committed[0].user_attrs["batch_size"] == 256  # set by rl_zoo3's sampler from the enqueued point

    tuning_benchmark.main(args)
    study = optuna.load_study(study_name="sac-underactuated2r", storage=storage)
    assert [(t.number, t.datetime_start) for t in study.trials] == first

    report = json.loads((results / "tuning_sac.json").read_text())
    assert [row["number"] for row in report["trials"]] == [0, 1]
    assert report["seed"] < 10_000
    assert len(report["development_scores"]) >= 1
    for score in report["development_scores"].values():
        assert 0.0 <= score["success_rate_0.01rad"] <= 1.0
        assert score["final_error_median"] > 0.0


def test_a_killed_workers_running_trial_is_failed_only_on_request(tuning_benchmark: ModuleType, tmp_path: Path) -> None:
    study = optuna.create_study(storage=f"sqlite:///{tmp_path / 'study.db'}", study_name="s", direction="maximize")
    study.tell(study.ask(), 1.0)
    left_running = study.ask()  # a worker that died mid-trial
    assert tuning_benchmark.fail_running_trials(study) == [left_running.number]
    states = [t.state for t in study.get_trials()]
    assert states == [optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.FAIL]
    assert tuning_benchmark.fail_running_trials(study) == []
