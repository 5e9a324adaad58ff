"""Evaluation and training fanned out over a process pool and a real local Ray: the serial results, exactly.

The serial run in this process is the reference: every parallel record must equal it
(task, metrics, trajectory and diagnostics, wall-clock timings aside). The Ray tests start
their own local cluster of 2 CPUs and shut it down; they skip when Ray (the
``distributed`` extra) is not installed.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import subprocess
import sys
import textwrap
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from underactuated2r import SteeringExpert
from underactuated2r.evaluation import EvaluationResult, evaluate_policy, paper_cases, random_suite
from underactuated2r.evaluation.executors import (
    add_executor_arguments,
    check_executor,
    executor_from_options,
    map_tasks,
)
from underactuated2r.evaluation.harness import without_wall_clock

ROOT = Path(__file__).resolve().parents[1]
SAC_AGENT = ROOT / "baselines" / "models" / "sac" / "seed0"
HAS_RL = importlib.util.find_spec("stable_baselines3") is not None
needs_rl = pytest.mark.skipif(not HAS_RL, reason='SB3 agents need the "rl" extra (stable-baselines3)')


def tasks() -> list:
    return paper_cases()[:1] + random_suite(2, seed=10_000)


def assert_same_records(parallel: EvaluationResult, serial: EvaluationResult) -> None:
    assert [r.task for r in parallel.records] == [r.task for r in serial.records]
    for got, want in zip(parallel.records, serial.records, strict=True):
        np.testing.assert_equal(got.metrics.as_dict(), want.metrics.as_dict())  # NaN equals NaN here
        for name in ("times", "states", "torques"):
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name))
        np.testing.assert_equal(without_wall_clock(got.diagnostics), without_wall_clock(want.diagnostics))


def serial_and(executor: Any, policy: Any, max_steps: int = 60, **kwargs: Any) -> None:
    run = {"max_steps": max_steps, "keep_trajectories": True, **kwargs}
    serial = evaluate_policy(policy, tasks(), **run)
    assert len(serial.records) == 3 and serial.records[0].states.shape == (max_steps + 1, 4)
    assert_same_records(evaluate_policy(policy, tasks(), executor=executor, **run), serial)


@pytest.fixture
def one_torch_thread() -> Iterator[None]:
    # Per-step inference of a small MLP: on a shared 2-core machine more threads only spin.
    torch = pytest.importorskip("torch")
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


class LockedPolicy:
    """A policy that holds a lock, which no pickler can send."""

    def __init__(self) -> None:
        self.lock = threading.Lock()

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True):
        return np.zeros(1), None


def square_plus_index(payload: int, index: int, item: int) -> int:
    return payload * item * item + index


# ------------------------------------------------------------------------------ without Ray


def test_the_core_install_never_imports_ray() -> None:
    code = textwrap.dedent(
        """
        import sys
        import underactuated2r, underactuated2r.cli, underactuated2r.evaluation.executors
        from underactuated2r import SteeringExpert
        from underactuated2r.evaluation import evaluate_policy, paper_cases
        if __name__ == "__main__":
            for executor in (None, 2):
                evaluate_policy(SteeringExpert.from_env, paper_cases()[:2], max_steps=5, executor=executor)
            assert "ray" not in sys.modules, sorted(m for m in sys.modules if m.startswith("ray"))
            print("no ray")
        """
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.strip() == "no ray"


def test_without_ray_the_ray_executor_names_the_extra() -> None:
    code = textwrap.dedent(
        """
        import sys
        sys.modules["ray"] = None  # as if Ray were not installed
        from underactuated2r import SteeringExpert
        from underactuated2r.evaluation import evaluate_policy, paper_cases
        try:
            evaluate_policy(SteeringExpert.from_env, paper_cases()[:1], max_steps=5, executor="ray")
        except ImportError as exc:
            print(exc)
        """
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "underactuated2r[distributed]" in done.stdout


@pytest.mark.parametrize("bad", ["spark", "serial", 0, -2, 1.5, True])
def test_a_bad_executor_is_named_with_the_allowed_values(bad: Any) -> None:
    with pytest.raises(ValueError, match=r"executor must be None \(serial\), 'ray' or an integer >= 1"):
        evaluate_policy(SteeringExpert.from_env, tasks(), executor=bad)
    with pytest.raises(ValueError, match="executor must be"):
        check_executor(bad)


def test_bad_command_line_options_are_named_with_the_allowed_values() -> None:
    with pytest.raises(ValueError, match="executor must be one of 'serial', 'ray', got 'spark'"):
        executor_from_options("spark")
    with pytest.raises(ValueError, match="workers must be an integer >= 1, got 0"):
        executor_from_options("serial", workers=0)
    import argparse

    parser = argparse.ArgumentParser()
    add_executor_arguments(parser)
    for argv in (["--workers", "0"], ["--workers", "two"], ["--executor", "spark"]):
        with pytest.raises(SystemExit):
            parser.parse_args(argv)
    assert executor_from_options("serial", workers=1) is None
    assert executor_from_options("serial", workers=3) == 3
    assert executor_from_options(**vars(parser.parse_args([]))) is None


def test_an_unpicklable_policy_names_what_to_pass_instead() -> None:
    with pytest.raises(ValueError, match=r"policy: a LockedPolicy cannot be pickled") as caught:
        evaluate_policy(LockedPolicy(), tasks(), max_steps=5, executor=2)
    assert "SteeringExpert.from_env" in str(caught.value) and "SB3 agent folder" in str(caught.value)
    lock = threading.Lock()
    with pytest.raises(ValueError, match="env_factory: a function cannot be pickled"):
        evaluate_policy(SteeringExpert.from_env, tasks(), env_factory=lambda i, task: lock, executor=2)
    # Serial needs no pickling: the same policy runs.
    assert len(evaluate_policy(LockedPolicy(), tasks(), max_steps=5).records) == 3


def test_map_tasks_returns_results_in_item_order() -> None:
    items = [5, 1, 4, 2, 3]
    want = [3 * x * x + i for i, x in enumerate(items)]
    seen: list[int] = []
    assert map_tasks(square_plus_index, 3, items, None) == want
    assert map_tasks(square_plus_index, 3, items, 2, on_result=lambda i, r: seen.append(i)) == want
    assert sorted(seen) == list(range(len(items)))


def test_a_process_pool_equals_serial_for_the_expert_factory() -> None:
    serial_and(2, SteeringExpert.from_env)


def test_a_process_pool_equals_serial_for_a_closure_on_a_perturbed_env() -> None:
    import gymnasium as gym

    from underactuated2r.envs.perturbations import apply_perturbations
    from underactuated2r.model import ArmParameters

    plant = ArmParameters().scaled(m2=1.1)

    def noisy_env(i: int, task: Any) -> gym.Env:
        return apply_perturbations(gym.make("Underactuated2R-v0", params=plant), torque_sigma=0.05)

    serial_and(2, lambda env: SteeringExpert.from_env(env, params=ArmParameters()), env_factory=noisy_env)


@needs_rl
def test_a_process_pool_equals_serial_for_an_agent_folder(one_torch_thread: None) -> None:
    serial_and(2, str(SAC_AGENT))


@needs_rl
def test_an_agent_episode_does_not_depend_on_the_callers_torch_threads() -> None:
    import torch

    # TD3's 400 x 300 layers are wide enough that a second thread changes the summation order.
    folder = str(ROOT / "baselines" / "models" / "td3" / "seed1")
    before = torch.get_num_threads()
    try:
        runs = []
        for threads in (1, 2):
            torch.set_num_threads(threads)
            runs.append(evaluate_policy(folder, tasks()[:1], max_steps=100, keep_trajectories=True))
            assert torch.get_num_threads() == threads  # the caller's setting is given back
    finally:
        torch.set_num_threads(before)
    assert_same_records(runs[1], runs[0])
    assert_same_records(
        evaluate_policy(folder, tasks()[:1], max_steps=100, keep_trajectories=True, executor=2), runs[0]
    )


@needs_rl
def test_an_agent_folder_brings_its_own_env(one_torch_thread: None) -> None:
    from underactuated2r.evaluation.agents import SB3Agent

    her = ROOT / "baselines" / "models" / "her" / "seed0"
    agent = SB3Agent.load(her)
    by_path = evaluate_policy(her, tasks()[:1], max_steps=20, keep_trajectories=True)
    by_object = evaluate_policy(agent, tasks()[:1], max_steps=20, keep_trajectories=True, env_id=agent.env_id)
    assert agent.env_id == "Underactuated2RGoal-v0"
    assert_same_records(by_path, by_object)


# ------------------------------------------------------------------------------ with Ray


@pytest.fixture(scope="module")
def local_ray() -> Iterator[Any]:
    ray = pytest.importorskip(
        "ray", reason='Ray is the "distributed" extra: pip install "underactuated2r[distributed]"'
    )
    if ray.is_initialized():
        ray.shutdown()
    ray.init(num_cpus=2, include_dashboard=False)
    try:
        yield ray
    finally:
        ray.shutdown()


def test_ray_equals_serial_for_the_expert_factory(local_ray: Any) -> None:
    assert local_ray.cluster_resources()["CPU"] == 2
    serial_and("ray", SteeringExpert.from_env)


@needs_rl
def test_ray_equals_serial_for_a_committed_agent_folder(local_ray: Any, one_torch_thread: None) -> None:
    serial_and("ray", str(SAC_AGENT))


@needs_rl
def test_ray_equals_serial_for_a_loaded_agent_with_observation_statistics(
    local_ray: Any, one_torch_thread: None
) -> None:
    from underactuated2r.evaluation.agents import SB3Agent

    agent = SB3Agent.load(ROOT / "baselines" / "models" / "ppo" / "seed0")
    assert agent.normalizer is not None  # the VecNormalize statistics travel with it
    serial_and("ray", agent, max_steps=40)


def test_ray_reproduces_a_robustness_grid_point(local_ray: Any) -> None:
    import cloudpickle

    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import robustness
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    # Run as a script its closures travel by value; imported here, Ray's workers could not import it by name.
    cloudpickle.register_pickle_by_value(robustness)
    try:
        cats = [c for c in robustness.categories(quick=True) if c.name in ("torque noise", "mismatch m2")]
        cats = [dataclasses.replace(c, values=c.values[-1:]) for c in cats]
        policies = {"expert": robustness.controllers(include_agents=False)["expert (H identification)"]}
        suite = robustness.suite(1)[2:]
        serial = robustness.run(cats, suite, policies, progress=False)
        on_ray = robustness.run(cats, suite, policies, progress=False, executor="ray")
    finally:
        cloudpickle.unregister_pickle_by_value(robustness)
    drop = ("wall_s", "cpu_s")
    assert [{k: v for k, v in r.items() if k not in drop} for r in on_ray] == [
        {k: v for k, v in r.items() if k not in drop} for r in serial
    ]
    assert len(serial) == 2


@needs_rl
def test_a_tiny_training_matrix_on_ray_completes_resumes_and_skips(
    local_ray: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import yaml

    sys.path.insert(0, str(ROOT / "baselines"))
    try:
        import train_all
    finally:
        sys.path.remove(str(ROOT / "baselines"))
    # A small SAC whose buffer fills and trains within a few hundred steps; budgets are multiples of its train_freq 8.
    conf = tmp_path / "sac.yml"
    hp = yaml.safe_load((ROOT / "baselines" / "hyperparams" / "sac.yml").read_text())
    hp["Underactuated2R-v0"].update(buffer_size=1000, learning_starts=100, batch_size=32)
    hp["Underactuated2R-v0"]["policy_kwargs"] = "dict(log_std_init=-3, net_arch=[32, 32])"
    conf.write_text(yaml.safe_dump(hp))
    root = tmp_path / "models"
    argv = ["--algos", "sac", "--seeds", "0", "1", "--output-root", str(root), "--executor", "ray"]
    argv += ["--conf-file", str(conf), "--n-envs", "1", "--eval-freq", "10000", "--eval-tasks", "1"]
    argv += ["--checkpoint-freq", "100"]

    def steps(seed: int) -> int:
        return int(yaml.safe_load((root / "sac" / f"seed{seed}" / "config.yml").read_text())["budget"]["env_steps"])

    assert train_all.main([*argv, "--timesteps", "200"]) == 0
    assert steps(0) == steps(1) == 200
    first = capsys.readouterr()
    assert "sac seed 0: finished" in first.err and "sac seed 1: finished" in first.err
    # Each run has its own checkpoints; a larger budget resumes both from their newest one.
    for seed in (0, 1):
        assert (root / "sac" / f"seed{seed}" / "checkpoints" / "rl_model_200_steps.zip").is_file()
    assert train_all.main([*argv, "--timesteps", "400"]) == 0
    assert steps(0) == steps(1) == 400
    for seed in (0, 1):
        log = (root / "sac" / f"seed{seed}" / "train.log").read_text()
        assert "resuming from" in log and "(200 steps)" in log
    # A lost run (its final files gone, its checkpoints kept) resumes; the finished one is skipped.
    (root / "sac" / "seed1" / "config.yml").unlink()
    (root / "sac" / "seed1" / "model.zip").unlink()
    capsys.readouterr()
    assert train_all.main([*argv, "--timesteps", "400"]) == 0
    out = capsys.readouterr()
    assert "sac seed 0: done, skipped" in out.out and "sac seed 1: finished" in out.err
    assert steps(1) == 400
    assert (root / "sac" / "seed1" / "train.log").read_text().count("(400 steps)") == 1
