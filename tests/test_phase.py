"""The cycle-phase observation, the agent that keeps its clock, and torque-level imitation through it."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

pytest.importorskip("stable_baselines3", reason='the phase agents need the "rl" extra (stable-baselines3)')

from stable_baselines3 import SAC
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import underactuated2r  # noqa: F401  (registers the envs)
from underactuated2r.envs.phase import CyclePhase, CyclePhaseObservation
from underactuated2r.evaluation import evaluate_policy, random_suite
from underactuated2r.evaluation.agents import PhaseAgent, SB3Agent

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "baselines"))


def wrapped(period_steps: int = 7) -> gym.Env:
    return CyclePhaseObservation(gym.make("Underactuated2R-v0"), period_steps)


def test_wrapped_env_passes_both_checkers() -> None:
    check_env(wrapped(), skip_render_check=True)
    sb3_check_env(wrapped())


def test_the_cycle_start_part_repeats_the_observation_every_period_and_the_phase_turns_once() -> None:
    env = wrapped(period_steps=5)
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    for step in range(1, 16):
        obs, *_ = env.step(rng.uniform(-1, 1, 1).astype(np.float32))
        if step % 5 == 0:
            np.testing.assert_array_equal(obs[12:24], obs[:12])
        else:
            assert not np.array_equal(obs[12:24], obs[:12])
        angle = 2 * math.pi * (step % 5) / 5
        np.testing.assert_allclose(obs[24:], [math.sin(angle), math.cos(angle)], atol=1e-6)


def test_bad_period_is_rejected() -> None:
    with pytest.raises(ValueError, match="period_steps"):
        CyclePhase(0)
    with pytest.raises(ValueError, match="Box"):
        CyclePhaseObservation(gym.make("Underactuated2RGoal-v0"))


def test_phase_agent_on_the_plain_env_acts_as_its_model_on_the_wrapped_env() -> None:
    model = SAC("MlpPolicy", wrapped(period_steps=9), seed=1, buffer_size=1, device="cpu")
    agent = PhaseAgent(model, None, {"level": "phase", "period_steps": 9})
    plain, env = gym.make("Underactuated2R-v0"), wrapped(period_steps=9)
    for episode in range(2):  # the second episode checks that the clock restarts
        obs, _ = env.reset(seed=episode)
        plain_obs, _ = plain.reset(seed=episode)
        for step in range(30):
            want, _ = model.predict(obs, deterministic=True)
            got, _ = agent.predict(plain_obs, episode_start=np.array([step == 0]))
            np.testing.assert_array_equal(got, want)
            obs, *_ = env.step(want)
            plain_obs, *_ = plain.step(got)
            np.testing.assert_array_equal(obs[:12], plain_obs)


def test_saved_phase_agent_loads_and_runs_through_the_harness(tmp_path: Path) -> None:
    import imitation_torque

    sizes = imitation_torque.Sizes(
        episode_steps=20, bc_tasks=2, dagger_iterations=1, dagger_tasks=1, epochs=1, held_out_tasks=1, dev_tasks=1
    )
    imitation_torque.run(tmp_path / "agent", sizes, dagger=True, seed=0, command="test")
    agent = SB3Agent.load(tmp_path / "agent")
    assert isinstance(agent, PhaseAgent)
    result = evaluate_policy(agent, random_suite(2, seed=5), max_steps=30)
    assert all(np.isfinite(r.metrics.final_error) for r in result.records)


def test_the_teacher_keeps_the_learners_clock_and_converges() -> None:
    import imitation_torque

    _, labels, counts = imitation_torque.rollout(
        imitation_torque.development_tasks(4, 9), None, 1.0, 300, np.random.default_rng(0)
    )
    assert counts.unaligned == 0 and counts.labels == 4 * 300 == labels.shape[0]
    assert np.all(np.abs(labels) <= 1.0)


def test_behaviour_cloning_lowers_the_imitation_loss_on_held_out_states() -> None:
    import imitation_torque

    rng = np.random.default_rng(0)
    # Too few tasks over-fit (the solution map is not smooth): 12 tasks raised this loss, measured.
    train_x, train_y, _ = imitation_torque.rollout(imitation_torque.development_tasks(80, 31), None, 1.0, 100, rng)
    held_x, held_y, _ = imitation_torque.rollout(imitation_torque.development_tasks(10, 32), None, 1.0, 100, rng)
    model = imitation_torque.make_learner(0)
    before = imitation_torque.imitation_loss(model, held_x, held_y)
    imitation_torque.train_actor(model, train_x, train_y, epochs=30, seed=0, batch=256)
    after = imitation_torque.imitation_loss(model, held_x, held_y)
    assert after < 0.5 * before
