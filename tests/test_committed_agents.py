"""Every committed agent folder loads with ``SB3Agent.load`` and acts on ``Underactuated2R-v0`` through ``predict``."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import underactuated2r
from underactuated2r.tasks import paper_cases

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = sorted(p.parent for p in (ROOT / "baselines" / "models").glob("*/seed*/model.zip"))

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("stable_baselines3") is None, reason='the agents need the "rl" extra'
)


def test_the_repository_has_committed_agents() -> None:
    assert len(FOLDERS) >= 20
    assert {"apg_cycle", "dagger_cycle", "ppo", "sac"} <= {p.parent.name for p in FOLDERS}


@pytest.mark.parametrize("folder", FOLDERS, ids=[f"{p.parent.name}/{p.name}" for p in FOLDERS])
def test_a_committed_agent_loads_and_acts_on_the_standard_env(folder: Path) -> None:
    from underactuated2r.evaluation.agents import ResidualAgent, SB3Agent
    from underactuated2r.evaluation.harness import evaluate_policy

    agent = SB3Agent.load(folder)
    assert agent.env_id in (underactuated2r.ENV_ID, underactuated2r.GOAL_ENV_ID)
    env = gym.make(agent.env_id, **agent.env_kwargs)
    policy = agent(env.unwrapped) if isinstance(agent, ResidualAgent) else agent
    obs, _ = env.reset(seed=0, options=paper_cases()[0].options())
    start = True
    for _ in range(120):  # past the first cycle of a cycle-level agent
        action, _ = policy.predict(obs, episode_start=np.array([start]), deterministic=True)
        assert env.action_space.contains(np.asarray(action, dtype=np.float32).reshape(env.action_space.shape))
        obs, _, _, _, info = env.step(action)
        start = False
    assert np.all(np.isfinite(info["state"]))
    if agent.env_id == underactuated2r.ENV_ID:  # the shared harness takes the folder itself
        result = evaluate_policy(str(folder), paper_cases()[:1], max_steps=50)
        assert len(result.records) == 1 and np.isfinite(result.records[0].metrics.final_error)


TRAINED_FOLDERS = [p for p in FOLDERS if "hyperparams_file" in (p / "config.yml").read_text()]


@pytest.mark.parametrize("folder", TRAINED_FOLDERS, ids=[f"{p.parent.name}/{p.name}" for p in TRAINED_FOLDERS])
def test_a_trained_agent_records_the_hyperparameters_its_file_holds_now(folder: Path) -> None:
    """The command in ``config.yml`` retrains the agent: its hyperparameter file has not moved on since."""
    import yaml

    config = yaml.safe_load((folder / "config.yml").read_text())
    current = yaml.safe_load((ROOT / config["hyperparams_file"]).read_text())[config["env_id"]]
    assert config["hyperparams"] == current
    assert config["budget"]["env_steps"] >= current["n_timesteps"]
