"""Smoke tests of the RL training pipeline: every algorithm trains a few hundred steps."""

from __future__ import annotations

import importlib.util
import itertools
import json
import re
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
from underactuated2r.tasks import random_suite


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3", "tqc", "her", "residual"])
def test_each_algorithm_trains_saves_and_loads(algo: str, tmp_path: Path) -> None:
    out = tmp_path / algo
    argv = ["--algo", algo, "--seed", "0", "--timesteps", "300", "--n-envs", "2", "--eval-freq", "150"]
    argv += ["--eval-tasks", "1", "--checkpoint-freq", "150", "--output", str(out), "--no-progress"]
    assert train.main(argv) == 0
    config = yaml.safe_load((out / "config.yml").read_text())
    assert config["algo"] == algo and config["budget"]["env_steps"] >= 300
    assert re.fullmatch(r"[0-9a-f]{40}", config["git_commit"])
    if algo == "her":  # sparse reward with a tolerance curriculum, which starts at 0.35 rad
        assert config["env_kwargs"] == {"reward_type": "sparse"}
        assert config["curriculum"]["final_pos_tol"] == pytest.approx(0.35)
    curve = (out / "evaluations.csv").read_text().splitlines()
    assert curve[0].startswith("timesteps,") and len(curve) >= 3
    agent = SB3Agent.load(out)
    record = evaluate_policy(agent, paper_cases()[:1], env_id=agent.env_id, max_steps=50).records[0]
    assert np.isfinite(record.metrics.final_error)


def test_training_resumes_from_the_latest_checkpoint(tmp_path: Path) -> None:
    argv = ["--algo", "sac", "--timesteps", "200", "--n-envs", "1", "--eval-freq", "1000", "--eval-tasks", "1"]
    argv += ["--checkpoint-freq", "100", "--output", str(tmp_path), "--no-progress"]
    assert train.main(argv) == 0
    argv[argv.index("200")] = "400"
    assert train.main(argv) == 0
    config = yaml.safe_load((tmp_path / "config.yml").read_text())
    assert config["budget"]["env_steps"] == 400
    assert (tmp_path / "checkpoints" / "rl_model_replay_buffer_400_steps.pkl").is_file()


def test_a_run_stopped_by_its_wall_time_limit_resumes_with_its_budget_continued(tmp_path: Path) -> None:
    argv = ["--algo", "sac", "--timesteps", "200", "--n-envs", "1", "--eval-freq", "100", "--eval-tasks", "1"]
    argv += ["--checkpoint-freq", "100", "--output", str(tmp_path), "--no-progress"]
    assert train.main([*argv, "--max-wall-time", "1e-9"]) == 0
    assert not (tmp_path / "model.zip").exists() and not (tmp_path / "config.yml").exists()
    steps, path = train.latest_checkpoint(tmp_path / "checkpoints")[::-1]
    assert 1 <= steps < 200
    assert path.with_name(f"rl_model_replay_buffer_{steps}_steps.pkl").is_file()
    stopped = yaml.safe_load(path.with_name(f"rl_model_clock_{steps}_steps.yml").read_text())
    assert stopped["env_steps"] == steps and stopped["wall_time_s"] > 0 and stopped["cpu_time_s"] > 0

    assert train.main(argv) == 0  # the same command, without the limit, resumes and finishes
    config = yaml.safe_load((tmp_path / "config.yml").read_text())
    assert config["budget"]["env_steps"] == 200
    assert config["budget"]["wall_time_s"] > stopped["wall_time_s"]
    assert config["budget"]["cpu_time_s"] > stopped["cpu_time_s"]
    newest = train.latest_checkpoint(tmp_path / "checkpoints")[1]
    assert newest > steps
    assert sorted(p.name for p in (tmp_path / "checkpoints").iterdir()) == [
        f"rl_model_{newest}_steps.zip", f"rl_model_clock_{newest}_steps.yml", f"rl_model_replay_buffer_{newest}_steps.pkl"
    ]  # the stopped checkpoint was replaced by the newest  # fmt: skip
    with pytest.raises(SystemExit):
        train.parse_args(["--algo", "sac", "--max-wall-time", "0"])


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

    data = json.loads((tmp_path / "results" / "table.json").read_text())
    loose_to_strict = [pos for pos, _ in compare.TOLERANCES]
    assert loose_to_strict == sorted(loose_to_strict, reverse=True)
    for row in [*data["rows"], *compare.aggregate(data["rows"])]:
        rates = [row[compare.success_key(pos)] for pos in loose_to_strict]
        assert all(a >= b for a, b in itertools.pairwise(rates)), (row["policy"], rates)
    for row in data["rows"]:
        # The strictest tolerance is the env's: the harness's own success rate.
        assert row[compare.success_key(0.01)] == row["success_rate"]
        assert len(row["episodes"]["final_error"]) == row["n"]
    agent_rows = [r for r in data["rows"] if r["policy"] == "ppo"]
    config = yaml.safe_load((models / "ppo" / "seed0" / "config.yml").read_text())
    assert all(r["cpu_time_s"] == config["budget"]["cpu_time_s"] > 0 for r in agent_rows)
    assert {(e["policy"], e["suite"]) for e in data["iqm"]} == {(r["policy"], r["suite"]) for r in data["rows"]}
    for entry in data["iqm"]:
        low, high = entry["final_error_iqm_ci"]
        assert low <= entry["final_error_iqm"] <= high
    reduction = {(e["policy"], e["suite"]): e for e in data["error_reduction"]}
    assert set(reduction) == {(r["policy"], r["suite"]) for r in data["rows"]}
    # Paper case 1 converges within the smoke run's first second.
    assert reduction["expert", "paper"]["within_a_tenth"] == 1.0
    compare.plot_learning_curves(tmp_path / "curves.png")
    assert (tmp_path / "curves.png").stat().st_size > 0

    # --only rescores the named rows and keeps every other row, episodes included, from the JSON.
    kept_before = [r for r in data["rows"] if r["policy"] != "expert"]
    data["rows"] = [{**r, "scored_at": "0" * 40} if r["policy"] != "expert" else r for r in data["rows"]]
    (tmp_path / "results" / "table.json").write_text(json.dumps(data))
    assert compare.main(["--quick", "--name", "table", "--only", "expert"]) == 0
    again = json.loads((tmp_path / "results" / "table.json").read_text())
    assert [r for r in again["rows"] if r["policy"] != "expert"] == [{**r, "scored_at": "0" * 40} for r in kept_before]
    expert_rows = [r for r in again["rows"] if r["policy"] == "expert"]
    assert len(expert_rows) == 2 and all(r["scored_at"] != "0" * 40 for r in expert_rows)
    assert "## Commits the rows were scored at" in (tmp_path / "results" / "table.md").read_text()
    with pytest.raises(SystemExit):
        compare.main(["--quick", "--name", "table", "--only", "no_such_policy"])
    with pytest.raises(SystemExit):
        compare.main(["--quick", "--name", "missing", "--only", "expert"])


class ZeroTorque:
    """Applies no torque: an arm at rest in the horizontal plane stays where it starts."""

    def reset(self) -> None:
        pass

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.zeros(1, dtype=np.float32), state


def test_tolerance_outcomes_of_an_arm_left_at_rest() -> None:
    import compare  # baselines/compare.py

    from underactuated2r.tasks import Task

    # 0.03 rad off on both joints, at rest: inside 0.35, 0.1 and 0.05 rad from the first sample, never inside 0.01.
    near = Task(initial_state=(0.47, 0.83, 0.0, 0.0), target=(0.5, 0.8), name="near")
    exact = Task(initial_state=(0.5, 0.8, 0.0, 0.0), target=(0.5, 0.8), name="exact")
    row = compare.score("zero", "zero", "", ZeroTorque(), "Underactuated2R-v0", {}, "rest", [near, exact], 20)
    assert row["episodes"]["final_error"] == pytest.approx([0.03, 0.0], abs=1e-9)
    for pos_tol in (0.35, 0.1, 0.05):
        assert row["episodes"][f"success_{pos_tol:g}rad"] == [1.0, 1.0]
        assert row["episodes"][f"convergence_time_{pos_tol:g}rad"] == [0.0, 0.0]
        assert row[compare.success_key(pos_tol)] == 1.0
    assert row["episodes"]["success_0.01rad"] == [0.0, 1.0]
    assert row[compare.success_key(0.01)] == 0.5 == row["success_rate"]
    assert row["env_steps"] == row["wall_time_s"] == row["cpu_time_s"] == ""


def test_the_error_ratio_is_one_for_an_arm_left_where_it_starts_and_follows_the_suite_order() -> None:
    import compare  # baselines/compare.py

    tasks = compare.suite_tasks("random100")[:3]
    left = compare.score("zero", "zero", "", ZeroTorque(), "Underactuated2R-v0", {}, "random100", tasks, 20)
    # The same final errors stored in reverse order: they no longer belong to their tasks.
    shuffled = {**left, "policy": "shuffled", "episodes": {"final_error": left["episodes"]["final_error"][::-1]}}
    halved = {**left, "policy": "halved", "episodes": {"final_error": [e / 2 for e in left["episodes"]["final_error"]]}}
    by_policy = {entry["policy"]: entry for entry in compare.error_reduction([left, shuffled, halved])}
    assert by_policy["zero"]["ratio_median"] == pytest.approx(1.0, abs=1e-9)
    assert by_policy["zero"]["closer"] == 0.0 and by_policy["zero"]["episodes"] == 3
    assert by_policy["shuffled"]["ratio_p90"] != pytest.approx(1.0, abs=1e-3)
    assert by_policy["halved"]["ratio_median"] == pytest.approx(0.5, abs=1e-9)
    assert by_policy["halved"]["closer"] == 1.0 and by_policy["halved"]["within_a_tenth"] == 0.0
    with pytest.raises(ValueError, match="suite must be"):
        compare.suite_tasks("random10")


def test_iqm_and_its_bootstrap_interval() -> None:
    import compare  # baselines/compare.py

    scores = np.array([[0.0, 1.0], [2.0, 3.0], [4.0, 5.0], [6.0, 100.0]])  # (episodes, seeds)
    ordered = np.sort(scores.ravel())
    quarter = ordered.size // 4
    direct = ordered[quarter : ordered.size - quarter].mean()
    point, low, high = compare.iqm_with_intervals(scores, reps=500, seed=0)
    assert point[0] == pytest.approx(direct)
    assert low[0] <= direct <= high[0] and low[0] < high[0]
    again = compare.iqm_with_intervals(scores, reps=500, seed=0)
    assert np.array_equal(again[1], low) and np.array_equal(again[2], high)
    both = compare.iqm_with_intervals(np.stack([scores, -scores], axis=-1), reps=500, seed=0)
    assert both[0] == pytest.approx([direct, -direct])
    assert both[1][0] == pytest.approx(low[0]) and both[2][1] == pytest.approx(-low[0])
    with pytest.raises(ValueError, match="scores must have shape"):
        compare.iqm_with_intervals(np.zeros(4))
    # The bootstrap seeds NumPy's global generator (rliable draws from it) and must hand it back untouched.
    np.random.seed(123)  # noqa: NPY002
    expected = np.random.random()  # noqa: NPY002
    np.random.seed(123)  # noqa: NPY002
    compare.iqm_with_intervals(scores, reps=50)
    assert np.random.random() == expected  # noqa: NPY002


def test_training_records_cpu_time_and_adds_it_up_over_resumes(tmp_path: Path) -> None:
    import csv

    argv = ["--algo", "sac", "--timesteps", "200", "--n-envs", "1", "--eval-freq", "100", "--eval-tasks", "1"]
    argv += ["--checkpoint-freq", "100", "--output", str(tmp_path), "--no-progress"]
    assert train.main(argv) == 0
    first = yaml.safe_load((tmp_path / "config.yml").read_text())["budget"]
    assert first["cpu_time_s"] > 0 and first["wall_time_s"] > 0

    # A curve from before the elapsed-time columns: its wall time is rebuilt from the clock and the budget.
    import compare  # baselines/compare.py

    legacy = tmp_path.parent / "legacy"
    legacy.mkdir()
    (legacy / "config.yml").write_text((tmp_path / "config.yml").read_text())
    with (tmp_path / "evaluations.csv").open() as source, (legacy / "evaluations.csv").open("w") as target:
        rows = list(csv.DictReader(source))
        old_columns = [c for c in rows[0] if c not in ("wall_time_s", "cpu_time_s")]
        writer = csv.DictWriter(target, fieldnames=old_columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    recorded, rebuilt = compare.learning_curve(tmp_path), compare.learning_curve(legacy)
    assert len(rows) == 3 and np.array_equal(recorded["timesteps"], [100, 200, 200])
    assert rebuilt["wall_time_s"] == pytest.approx(recorded["wall_time_s"], abs=0.2)
    argv[argv.index("200")] = "300"
    assert train.main(argv) == 0
    second = yaml.safe_load((tmp_path / "config.yml").read_text())["budget"]
    assert second["cpu_time_s"] > first["cpu_time_s"] and second["wall_time_s"] > first["wall_time_s"]
    with (tmp_path / "evaluations.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    cpu = [float(r["cpu_time_s"]) for r in rows]
    wall = [float(r["wall_time_s"]) for r in rows]
    assert cpu == sorted(cpu) and wall == sorted(wall) and cpu[-1] <= second["cpu_time_s"] + 0.05

    # A folder from before CPU time was recorded: a resumed run cannot know the total, so it records none.
    config = yaml.safe_load((tmp_path / "config.yml").read_text())
    del config["budget"]["cpu_time_s"]
    (tmp_path / "config.yml").write_text(yaml.safe_dump(config, sort_keys=False))
    argv[argv.index("300")] = "400"
    assert train.main(argv) == 0
    assert yaml.safe_load((tmp_path / "config.yml").read_text())["budget"]["cpu_time_s"] is None


def test_a_row_with_its_own_hyperparameter_file_trains_into_its_own_folder(tmp_path: Path) -> None:
    import train_all  # baselines/train_all.py

    argv = ["--algos", "ppo_log", "--seeds", "3", "--timesteps", "200", "--output-root", str(tmp_path)]
    assert train_all.main([*argv, "--n-envs", "2", "--eval-tasks", "1"]) == 0
    config = yaml.safe_load((tmp_path / "ppo_log" / "seed3" / "config.yml").read_text())
    assert config["algo"] == "ppo" and config["seed"] == 3
    assert config["env_kwargs"] == {"reward_type": "log"}
    assert config["hyperparams_file"].endswith("ppo_log.yml")
    agent = SB3Agent.load(tmp_path / "ppo_log" / "seed3")
    assert np.isfinite(evaluate_policy(agent, paper_cases()[:1], max_steps=20).records[0].metrics.final_error)


def test_the_recorded_command_names_the_script_relative_to_the_repository(monkeypatch: pytest.MonkeyPatch) -> None:
    inside = Path(train.__file__).resolve()
    monkeypatch.setattr(sys, "argv", [str(inside), "--algo", "ppo", "--seed", "3"])
    assert train.command_line() == "python baselines/train.py --algo ppo --seed 3"
    monkeypatch.setattr(sys, "argv", ["/elsewhere/train.py", "--seed", "1"])
    assert train.command_line() == "python /elsewhere/train.py --seed 1"


def test_the_budget_column_names_each_budget_of_a_mixed_row() -> None:
    import compare  # baselines/compare.py

    same = [{"env_steps": 1_000_000, "wall_time_s": 600.0, "cpu_time_s": 300.0}] * 2
    assert compare.budget_text(same) == "1,000,000 steps, 10.0 min wall, 5.0 min CPU"
    mixed = [*same, {"env_steps": 100_000, "wall_time_s": 60.0, "cpu_time_s": 30.0}]
    text = compare.budget_text(mixed)
    assert text.startswith("mixed budgets: 1,000,000 (2 seeds), 100,000 (1 seed) steps")
    assert "700,000" not in text  # no mean that describes no seed
    # Stopping at whole rollouts puts the seeds of one budget a rollout apart: still one budget, as a range.
    rollouts = [{**same[0], "env_steps": 20_004_928}, {**same[0], "env_steps": 20_003_456}]
    assert compare.budget_text(rollouts).startswith("20,003,456-20,004,928 steps, ")
    apart = [{**same[0], "env_steps": 1_000_000}, {**same[0], "env_steps": 1_002_000}]
    assert compare.budget_text(apart).startswith("mixed budgets: 1,002,000 (1 seed), 1,000,000 (1 seed) steps")
    # Cycle-level imitation records the cycles its data collection ran, not torque-level steps.
    imitation = [{"cycle_env_steps": 1230, "wall_time_s": 60.0}, {"cycle_env_steps": 1224, "wall_time_s": 60.0}]
    assert compare.budget_text(imitation).startswith("1,224-1,230 cycle-env steps, 1.0 min wall, ")
    assert compare.budget_text([{"wall_time_s": 60.0}]).startswith("env steps not recorded")


def test_the_lockstep_learning_curve_scores_episodes_as_the_harness_does() -> None:
    agent = SB3Agent.load(Path(__file__).resolve().parents[1] / "baselines" / "models" / "sac" / "seed0")
    tasks = random_suite(3, seed=train.DEV_SUITE_SEED)
    lockstep = train.lockstep_summary(agent, tasks, "Underactuated2R-v0", {}, max_steps=300)
    serial = evaluate_policy(agent, tasks, max_steps=300).summary
    assert lockstep["n"] == serial["n"] == 3
    assert lockstep["success_rate"] == serial["success_rate"]
    # The same episodes up to float32 rounding of the batched forward pass.
    for key in ("final_error_median", "final_error_max", "peak_torque_median"):
        assert lockstep[key] == pytest.approx(serial[key], rel=1e-4), key
