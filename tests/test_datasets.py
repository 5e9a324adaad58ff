"""Minari datasets of policy rollouts: metadata, env recovery, exact replay, variants."""

from __future__ import annotations

import sys
import types
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

minari = pytest.importorskip("minari")

from underactuated2r.data import datasets
from underactuated2r.data.datasets import create_dataset, replay_episode

STEPS = 200


@pytest.fixture(autouse=True)
def datasets_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    path = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(path))
    return path


def episode_metadata(dataset: Any) -> list[dict[str, Any]]:
    return list(dataset.storage.get_episode_metadata(range(dataset.total_episodes)))


@pytest.fixture
def expert_dataset() -> Any:
    return create_dataset(
        "expert", episodes=2, seed=3, max_episode_steps=STEPS, dataset_id="underactuated2r/test-expert-v0"
    )


def test_dataset_loads_and_its_env_is_recovered(expert_dataset: Any, datasets_path: Path) -> None:
    dataset = minari.load_dataset("underactuated2r/test-expert-v0")
    assert (datasets_path / "underactuated2r" / "test-expert-v0" / "data").is_dir()
    assert dataset.total_episodes == 2 and dataset.total_steps == 2 * STEPS
    assert dataset.env_spec.id == "Underactuated2R-v0" and dataset.env_spec.max_episode_steps == STEPS
    env = dataset.recover_environment()
    obs, _ = env.reset(seed=0)
    obs, reward, terminated, _, _ = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs) and np.isfinite(reward) and not terminated
    assert dataset.recover_environment(eval_env=True).spec.max_episode_steps == STEPS


def test_dataset_metadata(expert_dataset: Any) -> None:
    meta = expert_dataset.storage.metadata
    assert meta["algorithm_name"].startswith("SteeringExpert")
    assert meta["author"] == {"underactuated2r developers"}
    assert "underactuated2r" in meta["code_permalink"] and meta["description"]
    assert any(r.startswith("underactuated2r==") for r in meta["requirements"])
    returns = [m["rewards_sum"] for m in episode_metadata(expert_dataset)]
    assert meta["ref_max_score"] == pytest.approx(np.mean(returns))
    assert meta["ref_min_score"] < meta["ref_max_score"]
    assert meta["policy"] == "expert" and meta["observation_noise"] == 0.0 and meta["seed"] == 3


def test_episode_metadata_is_the_task_and_the_shared_metrics(expert_dataset: Any) -> None:
    from underactuated2r.control import SteeringExpert
    from underactuated2r.evaluation import rollout
    from underactuated2r.metrics import episode_metrics
    from underactuated2r.tasks import Task

    for i, meta in enumerate(episode_metadata(expert_dataset)):
        assert meta["seed"] == 3 + i and meta["steps"] == STEPS
        env = gym.make("Underactuated2R-v0", max_episode_steps=STEPS)
        _, info = env.reset(seed=3 + i)
        np.testing.assert_array_equal(meta["initial_state"], info["state"])
        np.testing.assert_array_equal(meta["target"], info["target"])
        # The same task through the evaluation harness's episode loop gives the same numbers.
        task = Task(tuple(info["state"]), tuple(info["target"]))
        times, states, torques, _ = rollout(SteeringExpert.from_env(env), env, task, seed=3 + i)
        m = episode_metrics(times, states, task.target, torques, 0.01)
        assert bool(meta["success"]) == m.success
        assert meta["final_error"] == m.final_error and meta["effort"] == m.effort
        assert (np.isnan(meta["convergence_time"]) and np.isnan(m.convergence_time)) or (
            meta["convergence_time"] == m.convergence_time
        )


def test_every_episode_replays_exactly(expert_dataset: Any) -> None:
    for i in range(expert_dataset.total_episodes):
        diff = replay_episode(expert_dataset, i)
        assert diff == {
            "observation_max_abs_diff": 0.0,
            "reward_max_abs_diff": 0.0,
            "terminations_equal": 1.0,
            "truncations_equal": 1.0,
        }


def test_replay_detects_a_wrong_seed(expert_dataset: Any) -> None:
    episode = expert_dataset[0]
    env = expert_dataset.recover_environment()
    obs, _ = env.reset(seed=999)
    assert not np.array_equal(obs, episode.observations[0])


def _tree_map(fn: Any, tree: Any, *rest: Any) -> Any:
    # Enough of jax.tree_util.tree_map for DataCollector's buffers: dicts and tuples of leaves.
    if isinstance(tree, dict):
        return {k: _tree_map(fn, tree[k], *(r[k] for r in rest)) for k in tree}
    if isinstance(tree, tuple):
        return tuple(_tree_map(fn, t, *(r[i] for r in rest)) for i, t in enumerate(tree))
    return fn(tree, *rest)


def test_data_collector_and_buffer_recorder_store_the_same_episodes(monkeypatch: pytest.MonkeyPatch) -> None:
    """minari.DataCollector (which needs jax) and the jax-free recorder write identical datasets."""
    if not datasets.collector_available():
        jax = types.ModuleType("jax")
        jax.tree_util = types.SimpleNamespace(tree_map=_tree_map)  # type: ignore[attr-defined]
        monkeypatch.setitem(sys.modules, "jax", jax)
        monkeypatch.setitem(sys.modules, "jax.tree_util", jax.tree_util)
    monkeypatch.setattr(datasets, "collector_available", lambda: True)
    collected = create_dataset("expert", episodes=2, seed=3, max_episode_steps=STEPS, dataset_id="underactuated2r/c-v0")
    monkeypatch.setattr(datasets, "collector_available", lambda: False)
    buffered = create_dataset("expert", episodes=2, seed=3, max_episode_steps=STEPS, dataset_id="underactuated2r/b-v0")
    assert collected.storage.metadata["recorder"] == "minari.DataCollector"
    assert buffered.storage.metadata["recorder"] != "minari.DataCollector"
    for a, b in zip(collected, buffered, strict=True):
        np.testing.assert_array_equal(a.observations, b.observations)
        np.testing.assert_array_equal(a.actions, b.actions)
        np.testing.assert_array_equal(a.rewards, b.rewards)
        np.testing.assert_array_equal(a.truncations, b.truncations)
        np.testing.assert_array_equal(a.infos["state"], b.infos["state"])
    for a, b in zip(episode_metadata(collected), episode_metadata(buffered), strict=True):
        assert a.keys() == b.keys() and a["seed"] == b["seed"] and a["final_error"] == b["final_error"]


def test_observation_noise_variant_is_seeded_and_still_replays() -> None:
    kwargs = {"episodes": 1, "seed": 4, "max_episode_steps": 100, "observation_noise": 0.01}
    noisy = create_dataset("expert", dataset_id="underactuated2r/noisy-a-v0", **kwargs)
    again = create_dataset("expert", dataset_id="underactuated2r/noisy-b-v0", **kwargs)
    clean = create_dataset("expert", episodes=1, seed=4, max_episode_steps=100, dataset_id="underactuated2r/clean-v0")
    np.testing.assert_array_equal(noisy[0].actions, again[0].actions)  # same seeds, same noise
    assert not np.array_equal(noisy[0].actions, clean[0].actions)  # the policy did see noise
    np.testing.assert_array_equal(noisy[0].observations[0], clean[0].observations[0])  # same task, true obs
    assert replay_episode(noisy, 0)["observation_max_abs_diff"] == 0.0
    meta = noisy.storage.metadata
    assert meta["observation_noise"] == 0.01 and "ref_max_score" not in meta and "noise" in meta["description"]


def test_paper_scheme_variant() -> None:
    dataset = create_dataset("paper", episodes=1, seed=0, max_episode_steps=100)
    assert dataset.id == "underactuated2r/paper-scheme-v0"
    assert dataset.storage.metadata["algorithm_name"] == "paper-printed"
    assert replay_episode(dataset, 0)["reward_max_abs_diff"] == 0.0


def test_env_kwargs_are_stored_in_the_spec() -> None:
    dataset = create_dataset(
        "expert", episodes=1, seed=0, max_episode_steps=50, env_kwargs={"torque_limit": 4.0}, dataset_id="u2r/kw-v0"
    )
    env = dataset.recover_environment()
    assert env.unwrapped.torque_limit == 4.0
    assert replay_episode(dataset, 0)["observation_max_abs_diff"] == 0.0


def test_an_existing_id_is_refused_unless_overwritten(datasets_path: Path) -> None:
    create_dataset("expert", episodes=1, seed=0, max_episode_steps=20, dataset_id="underactuated2r/dup-v0")
    with pytest.raises(ValueError, match="dataset_id"):
        create_dataset("expert", episodes=1, seed=0, max_episode_steps=20, dataset_id="underactuated2r/dup-v0")
    dataset = create_dataset(
        "expert", episodes=2, seed=0, max_episode_steps=20, dataset_id="underactuated2r/dup-v0", overwrite=True
    )
    assert dataset.total_episodes == 2


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"episodes": 0}, "episodes"),
        ({"seed": -1}, "seed"),
        ({"observation_noise": -1.0}, "observation_noise"),
        ({"max_episode_steps": 0}, "max_episode_steps"),
        ({"dataset_id": "not a valid id"}, "dataset ID"),
        ({"policy": "no/such/agent.zip"}, "policy"),
        ({"env_kwargs": {"torque_limit": -2.0}}, "torque_limit"),
        ({"env_kwargs": {"bogus": 1.0}}, "bogus"),
    ],
)
def test_bad_input_raises_value_error_naming_the_field(kwargs: dict[str, Any], field: str, datasets_path: Path) -> None:
    with pytest.raises(ValueError, match=field):
        create_dataset(**{"policy": "expert", "episodes": 1, "max_episode_steps": 10, **kwargs})
    # Nothing half-written is left behind.
    assert not any(datasets_path.rglob("*.hdf5"))


def test_resolve_policy_moved_but_its_old_path_still_works() -> None:
    from underactuated2r.evaluation import policies

    with pytest.warns(DeprecationWarning, match="underactuated2r.evaluation.policies"):
        from underactuated2r.data.datasets import resolve_policy
    assert resolve_policy is policies.resolve_policy
    with pytest.warns(DeprecationWarning):
        assert datasets.PolicySource is policies.PolicySource
