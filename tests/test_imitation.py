"""Behaviour cloning and DAgger at the cycle level (baselines/imitation.py), at tiny sizes."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("yaml", reason='imitation needs the "rl" extra (pyyaml, stable-baselines3)')
pytest.importorskip("stable_baselines3", reason='imitation needs the "rl" extra (pyyaml, stable-baselines3)')

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "baselines"))

import imitation  # baselines/imitation.py, a script

from underactuated2r.evaluation import EVALUATION_SEED, evaluate_policy, paper_cases
from underactuated2r.evaluation.agents import CycleAgent, SB3Agent
from underactuated2r.tasks import PAPER_TARGET, Task

TINY = imitation.Sizes(
    bc_tasks=5, bc_epochs=10, bc_blocks=1, dagger_start_tasks=4, dagger_iterations=1, dagger_tasks=2,
    dagger_cycles=2, dagger_epochs=5, dev_tasks=1, held_out=2, eval_tasks=1,
)  # fmt: skip


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A tiny BC run and a DAgger run of one iteration, then its rerun to two; the seeds and collections they drew."""
    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("imitation")
    seeds: list[int] = []
    collections: list[int] = []
    real_suite, real_collect = imitation.random_suite, imitation.collect

    def recording_suite(n: int, seed: int, *args: Any) -> Any:
        seeds.append(seed)
        return real_suite(n, seed, *args)

    def counting_collect(*args: Any, **kwargs: Any) -> Any:
        collections.append(1)
        return real_collect(*args, **kwargs)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(imitation, "random_suite", recording_suite)
        patch.setattr(imitation, "collect", counting_collect)
        bc = imitation.run_bc(root / "bc", TINY)
        first = imitation.run_dagger(root / "dagger", TINY)
        first_collections = len(collections)
        files_after_first = sorted(p.name for p in (root / "dagger" / "checkpoints").iterdir())
        second = imitation.run_dagger(root / "dagger", imitation.Sizes(**{**TINY.__dict__, "dagger_iterations": 2}))
    return {
        "root": root, "bc": bc, "first": first, "second": second, "seeds": seeds,
        "first_collections": first_collections, "second_collections": len(collections) - first_collections,
        "files_after_first": files_after_first,
    }  # fmt: skip


def _labelled(tasks: list[Any], teacher: imitation.Teacher) -> tuple[np.ndarray, np.ndarray]:
    env = imitation.make_cycle_env()
    xs, ys = [], []
    for i, task in enumerate(tasks):
        obs, _ = env.reset(seed=i, options=task.options())
        label = teacher.expert_label(obs)
        if label is not None:
            xs.append(obs)
            ys.append(label)
    env.close()
    return np.asarray(xs), np.asarray(ys)


def _neighbourhood(n: int, seed: int) -> list[Task]:
    """Starts within 0.4 rad of the paper's target, where the expert's solution map is one smooth branch.

    Over the whole task distribution the least-effort choice jumps between branches and
    a few dozen labels do not generalise (the docs page measures that at full size).
    """
    rng = np.random.default_rng(seed)
    t1, t2 = PAPER_TARGET
    return [Task((t1 - e1, t2 - e2, 0.0, 0.0), PAPER_TARGET) for e1, e2 in rng.uniform(-0.4, 0.4, (n, 2))]


def test_bc_lowers_the_imitation_loss_on_held_out_states() -> None:
    torch.set_num_threads(1)
    teacher = imitation.Teacher()
    train_x, train_y = _labelled(_neighbourhood(40, 3), teacher)
    test_x, test_y = _labelled(_neighbourhood(15, 4), teacher)
    assert len(train_x) >= 30 and len(test_x) >= 10
    model = imitation.make_learner(seed=0)
    before = imitation.imitation_loss(model, test_x, test_y)
    imitation.train_actor(model, train_x, train_y, epochs=100, seed=0)
    after = imitation.imitation_loss(model, test_x, test_y)
    assert after < before
    assert imitation.imitation_loss(model, train_x, train_y) < after  # it fits what it saw best


def test_labels_are_the_expert_planner_solution_in_action_units() -> None:
    teacher = imitation.Teacher()
    task = imitation.development_tasks(1, 7)[0]
    env = imitation.make_cycle_env()
    obs, _ = env.reset(seed=0, options=task.options())
    label = teacher.expert_label(obs)
    if label is None:
        pytest.skip("the expert stretches the period on this task")
    _, _, _, _, info = env.step(label.astype(np.float32))
    env.close()
    # The expert's own solution, executed open loop by the cycle env, lands on the target.
    assert np.max(np.abs(info["error"])) < 1e-4
    assert np.max(np.abs(label)) <= 1.0


def test_dagger_checkpoints_and_a_rerun_resumes_after_the_newest(runs: dict[str, Any]) -> None:
    assert runs["first"]["iterations_run"] == [0, 1]
    assert runs["files_after_first"] == ["iter_001.npz", "iter_001.zip"]
    assert runs["second"]["iterations_run"] == [2]
    assert runs["first_collections"] == 1 + 2  # BC, then DAgger iterations 0 and 1
    assert runs["second_collections"] == 1
    assert runs["second"]["budget"]["labels"] >= runs["first"]["budget"]["labels"]
    assert runs["second"]["budget"]["planner_calls"] > runs["first"]["budget"]["planner_calls"]
    assert (runs["root"] / "dagger" / "checkpoints" / "iter_002.npz").is_file()
    assert not (runs["root"] / "dagger" / "checkpoints" / "iter_001.npz").exists()


def test_saved_folders_load_and_run_on_the_torque_level_env(runs: dict[str, Any]) -> None:
    for name in ("bc", "dagger"):
        agent = SB3Agent.load(runs["root"] / name)
        assert isinstance(agent, CycleAgent) and agent.env_id == "Underactuated2R-v0"
        record = evaluate_policy(agent, paper_cases()[:1], env_kwargs=agent.env_kwargs, max_steps=150).records[0]
        assert np.isfinite(record.metrics.final_error)
        assert record.diagnostics["cycles"] == 2
    curve = (runs["root"] / "dagger" / "evaluations.csv").read_text().splitlines()
    assert curve[0].startswith("iteration,") and len(curve) == 1 + 3


def test_training_never_draws_evaluation_seeds(runs: dict[str, Any]) -> None:
    assert runs["seeds"]
    assert all(0 <= seed < EVALUATION_SEED for seed in runs["seeds"])
    with pytest.raises(ValueError, match="training seed"):
        imitation.development_tasks(5, EVALUATION_SEED)


def test_bad_label_mode_is_rejected(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="labels must be one of"):
        imitation.run_dagger(tmp_path, TINY, labels="oracle")
    assert not (tmp_path / "checkpoints").exists()
