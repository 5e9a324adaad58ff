"""Every ``underactuated2r`` subcommand on a tiny case: exit status, the files it writes, one-line errors."""

from __future__ import annotations

import importlib.util
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from underactuated2r import MAX_EPISODE_STEPS
from underactuated2r.cli import main
from underactuated2r.data.trajectory import TRAJECTORY_COLUMNS, read_trajectory_csv
from underactuated2r.metrics import POS_TOL, VEL_TOL, episode_metrics, joint_errors
from underactuated2r.tasks import paper_cases

ROOT = Path(__file__).resolve().parents[1]


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def assert_png_not_blank(path: Path, min_side: int = 300) -> None:
    import matplotlib.image as mpimg

    assert path.is_file() and path.stat().st_size > 10_000
    pixels = mpimg.imread(path)
    assert min(pixels.shape[:2]) >= min_side
    assert float(pixels[..., :3].std()) > 0.05  # a blank figure has (almost) no spread


def demo_rows(out: str) -> list[dict[str, str]]:
    """The demo's table as dicts keyed by its header; cells are separated by two or more spaces."""
    lines = [line for line in out.splitlines() if line.strip()]
    header_at = next(i for i, line in enumerate(lines) if line.startswith("task"))
    header = re.split(r"\s{2,}", lines[header_at].strip())
    body = [re.split(r"\s{2,}", line.strip()) for line in lines[header_at + 2 :]]
    return [dict(zip(header, cells, strict=True)) for cells in body]


def test_demo_solves_the_paper_cases_inside_the_episode(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "demo", "--no-progress")
    assert code == 0
    # Without a bar, stderr carries at most the one-line notice of a first library build.
    assert all(line.startswith("underactuated2r: building") for line in err.splitlines()), err
    rows = demo_rows(out)
    cases = paper_cases()
    assert [r["task"] for r in rows] == [c.name for c in cases]
    episode_seconds = MAX_EPISODE_STEPS * 0.01
    for row, case in zip(rows, cases, strict=True):
        e1, e2 = (float(v) for v in row["initial error (rad)"].strip("()").split(","))
        np.testing.assert_allclose([e1, e2], case.initial_error, atol=0.005)
        assert row["success"] == "True"
        assert 0.0 < float(row["convergence time (s)"]) <= episode_seconds
        assert float(row["final error (rad)"]) < 1e-5
        assert float(row["final speed (rad/s)"]) < VEL_TOL
        assert 0.0 < float(row["peak |tau| (N m)"]) <= 5.0


def test_demo_shows_a_bar_over_the_three_cases_unless_told_not_to(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "demo")
    assert code == 0 and len(demo_rows(out)) == 3
    assert "3/3" in err  # the finished bar over the paper's three cases


@pytest.mark.parametrize(
    "argv",
    [
        ["demo"],
        ["rollout"],
        ["video", "--out", "run.gif"],
        ["dataset", "create"],
        ["dataset", "verify", "underactuated2r/x-v0"],
    ],
    ids=" ".join,
)
def test_every_long_command_takes_no_progress(argv: list[str]) -> None:
    from underactuated2r.cli import build_parser

    parser = build_parser()
    assert parser.parse_args(argv).progress is True
    assert parser.parse_args([*argv, "--no-progress"]).progress is False


def test_rollout_csv_reaches_the_target_by_the_shared_metrics(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    csv_path = tmp_path / "case1.csv"
    code, out, _ = run(capsys, "rollout", "--task", "case1", "--csv", str(csv_path), "--no-progress")
    assert code == 0
    lines = csv_path.read_text().splitlines()
    assert lines[0] == ",".join(TRAJECTORY_COLUMNS)
    assert len(lines) == 1 + MAX_EPISODE_STEPS + 1  # the reset sample and one per step
    trajectory = read_trajectory_csv(csv_path)
    case = paper_cases()[0]
    np.testing.assert_array_equal(trajectory.states[0], case.initial_state)
    np.testing.assert_array_equal(trajectory.target, case.target)
    # The CSV's own columns, scored by the shared metrics, must show the arm at rest on the target.
    dt = float(trajectory.times[1] - trajectory.times[0])
    metrics = episode_metrics(
        trajectory.times, trajectory.states, trajectory.target, trajectory.torques, dt, POS_TOL, VEL_TOL
    )
    assert metrics.success
    final = trajectory.states[-1]
    assert np.all(np.abs(joint_errors(final, trajectory.target)) <= POS_TOL)
    assert np.all(np.abs(final[2:]) <= VEL_TOL)
    assert np.max(np.abs(trajectory.torques)) <= 5.0
    # What the command printed is what its own CSV says.
    printed = dict(re.split(r"\s{2,}", line.strip()) for line in out.splitlines() if line.startswith("  "))
    assert float(printed["final error (rad)"]) == pytest.approx(metrics.final_error, rel=1e-3, abs=1e-15)
    assert float(printed["convergence time (s)"]) == pytest.approx(metrics.convergence_time, abs=0.005)


def test_rollout_json_agrees_with_its_csv(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    csv_path = tmp_path / "case3.csv"
    argv = ["rollout", "--task", "case3", "--max-steps", "120", "--json", "--no-progress", "--csv", str(csv_path)]
    code, out, _ = run(capsys, *argv)
    assert code == 0
    result = json.loads(out)
    case = paper_cases()[2]
    assert result["task"] == case.name and result["csv"] == str(csv_path)
    assert result["initial_state"] == list(case.initial_state) and result["target"] == list(case.target)
    trajectory = read_trajectory_csv(csv_path)
    assert trajectory.states.shape == (121, 4)
    assert result["final_error"] == pytest.approx(float(np.max(np.abs(trajectory.errors[-1]))), rel=1e-12)
    assert result["peak_torque"] == pytest.approx(float(np.max(np.abs(trajectory.torques))), rel=1e-12)


def test_rollout_random_task_is_the_env_reset_with_that_seed(capsys: pytest.CaptureFixture[str]) -> None:
    import gymnasium as gym

    code, out, _ = run(
        capsys, "rollout", "--policy", "paper", "--task", "random", "--seed", "7", "--max-steps", "20", "--json"
    )
    assert code == 0
    _, info = gym.make("Underactuated2R-v0").reset(seed=7)
    result = json.loads(out)
    np.testing.assert_array_equal(result["initial_state"], info["state"])
    np.testing.assert_array_equal(result["target"], info["target"])


def test_rollout_of_a_saved_sb3_model(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    pytest.importorskip("stable_baselines3")
    import gymnasium as gym
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", gym.make("Underactuated2R-v0"), n_steps=64, batch_size=32, seed=0, device="cpu")
    model.save(tmp_path / "model.zip")
    code, out, _ = run(capsys, "rollout", "--policy", str(tmp_path / "model.zip"), "--max-steps", "30", "--json")
    assert code == 0
    assert json.loads(out)["policy"].startswith("sb3:")


def test_plot_writes_a_non_blank_png(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    csv_path = tmp_path / "run.csv"
    assert run(capsys, "rollout", "--max-steps", "120", "--csv", str(csv_path), "--no-progress")[0] == 0
    code, out, _ = run(capsys, "plot", str(csv_path))
    assert code == 0 and "run.png" in out
    assert_png_not_blank(tmp_path / "run.png")
    code, _, _ = run(
        capsys,
        "plot",
        str(csv_path),
        "--out",
        str(tmp_path / "fig5.png"),
        "--window",
        "0.5",
        "--panels",
        "speed,acceleration",
    )
    assert code == 0
    assert_png_not_blank(tmp_path / "fig5.png")


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_video_writes_frames(capsys: pytest.CaptureFixture[str], tmp_path: Path, suffix: str) -> None:
    imageio = pytest.importorskip("imageio.v2")
    if suffix == ".mp4":
        pytest.importorskip("imageio_ffmpeg")
    out = tmp_path / f"run{suffix}"
    code, stdout, _ = run(capsys, "video", "--out", str(out), "--max-steps", "20", "--frame-skip", "2")
    assert code == 0 and "11 frames" in stdout  # the reset frame and one every 2 of 20 steps
    assert out.stat().st_size > 1000
    frames = imageio.mimread(out)
    assert len(frames) == 11
    assert frames[0].shape[:2] == (400, 400) and float(np.asarray(frames[0]).std()) > 5


def test_dataset_create_and_verify(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pytest.importorskip("minari")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    argv = ["dataset", "create", "--policy", "expert", "--episodes", "2", "--seed", "5", "--max-episode-steps", "100"]
    argv += ["--id", "underactuated2r/cli-test-v0"]
    code, out, _ = run(capsys, *argv)
    assert code == 0 and "2 episodes, 200 steps" in out
    files = list((tmp_path / "datasets" / "underactuated2r" / "cli-test-v0" / "data").iterdir())
    assert files and all(f.stat().st_size > 0 for f in files)
    code, out, _ = run(capsys, "dataset", "verify", "underactuated2r/cli-test-v0")
    assert code == 0 and "2/2 episodes replay exactly" in out
    code, _, err = run(capsys, *argv)  # the id exists now
    assert code == 2 and "already exists" in err and len(err.strip().splitlines()) == 1


def test_benchmark_lists_and_delegates(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "benchmark", "--list")
    assert code == 0 and "paper_scheme" in out and "expert" in out
    # --help of the script itself: the delegation works without running a benchmark.
    done = subprocess.run(
        [sys.executable, "-m", "underactuated2r.cli", "benchmark", "env_throughput", "--help"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert done.returncode == 0 and "usage" in done.stdout


def test_analyze_is_reachable(capsys: pytest.CaptureFixture[str]) -> None:
    if importlib.util.find_spec("sympy") is None:
        code, _, err = run(capsys, "analyze", "--help")
        assert code == 1 and "underactuated2r[analysis]" in err and "Traceback" not in err
        return
    code, out, _ = run(capsys, "analyze", "--help")
    assert code == 0 and "theta2" in out


BAD_ARGUMENTS = [
    ["rollout", "--policy", "nope"],
    ["rollout", "--policy", "README.md"],
    ["rollout", "--task", "case9"],
    ["rollout", "--env-kwargs", '{"torque_limit": -1}'],
    ["rollout", "--env-kwargs", '{"not_a_kwarg": 1}'],
    ["rollout", "--env-kwargs", "[1, 2]"],
    ["rollout", "--env-kwargs", "{not json"],
    ["rollout", "--target", "0.5,1.5708"],
    ["rollout", "--target", "0.5"],
    ["rollout", "--seed", "-1"],
    ["rollout", "--max-steps", "0"],
    ["rollout", "--csv", "/no/such/folder/x.csv"],
    ["rollout", "--csv", "out.txt"],
    ["plot", "/no/such/file.csv"],
    ["plot", "README.md"],
    ["plot", "README.md", "--window", "-2"],
    ["video", "--out", "run.avi"],
    ["video"],
    ["dataset"],
    ["dataset", "create", "--episodes", "0"],
    ["dataset", "create", "--observation-noise", "-0.1"],
    ["dataset", "create", "--id", "bad id!"],
    ["dataset", "create", "--policy", "sac"],
    ["dataset", "verify", "underactuated2r/does-not-exist-v0"],
    ["benchmark", "nope"],
    ["frobnicate"],
    [],
]


@pytest.mark.parametrize("argv", BAD_ARGUMENTS, ids=lambda a: " ".join(a) or "<none>")
def test_bad_arguments_exit_2_with_one_line(
    argv: list[str], capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    if argv[:1] == ["dataset"] and importlib.util.find_spec("minari") is None:
        pytest.skip('dataset commands need the "data" extra (minari) before they read their arguments')
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    monkeypatch.chdir(ROOT)
    code, _, err = run(capsys, *argv)
    assert code == 2
    assert len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err and "error" in err


def test_console_script_exits_2_without_a_traceback() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "underactuated2r.cli", "rollout", "--env-kwargs", '{"dt": -1}'],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    assert done.stderr.strip().count("\n") == 0 and "dt" in done.stderr
