"""The tolerance curriculum: its ladder, its promotions during real SB3 training, and its resume."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3", reason='the curriculum needs the "rl" extra (stable-baselines3)')

from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

import underactuated2r  # noqa: F401  (registers the envs)
from underactuated2r.envs.curriculum import ToleranceCurriculum, tolerance_ladder


def test_ladder_is_geometric_between_its_end_points() -> None:
    ladder = tolerance_ladder(0.35, 0.01, 1.0, 0.05, 6)
    assert ladder[0] == pytest.approx((0.35, 1.0)) and ladder[-1] == pytest.approx((0.01, 0.05))
    ratios = np.array(ladder[1:]) / np.array(ladder[:-1])
    np.testing.assert_allclose(ratios, np.broadcast_to(ratios[0], ratios.shape))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"levels": 1}, "levels"),
        ({"start_pos_tol": 0.0}, "start_pos_tol"),
        ({"end_pos_tol": 0.5}, "end_pos_tol"),
        ({"promote_at": 0.0}, "promote_at"),
        ({"window": 0}, "window"),
    ],
)
def test_bad_settings_are_rejected(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ToleranceCurriculum(**kwargs)


def short_episode_env(seed: int) -> object:
    # Episodes of 5 steps that start 0.05 rad from the target: at rest they succeed at a wide
    # tolerance and fail at a tight one, so the success rate, not the schedule, drives promotions.
    return make_vec_env(
        lambda: gym.make("Underactuated2R-v0", max_episode_steps=5, max_error=0.05, torque_limit=1e-3),
        n_envs=2,
        seed=seed,
    )


def test_promotes_while_training_episodes_succeed_and_stops_where_they_fail(tmp_path: Path) -> None:
    state = tmp_path / "curriculum.json"
    curriculum = ToleranceCurriculum(
        start_pos_tol=1.0, end_pos_tol=0.001, start_vel_tol=1.0, end_vel_tol=0.001, levels=4, window=4, state_path=state
    )
    venv = short_episode_env(0)
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(400, callback=curriculum)
    # Ladder 1, 0.1, 0.01, 0.001 rad: errors up to 0.05 rad pass the first two levels only.
    assert curriculum.level == 2
    assert [level for _, level in curriculum.history] == [1, 2]
    assert venv.get_attr("pos_tol") == [pytest.approx(0.01)] * 2
    assert json.loads(state.read_text())["level"] == 2

    resumed = ToleranceCurriculum(
        start_pos_tol=1.0, end_pos_tol=0.001, start_vel_tol=1.0, end_vel_tol=0.001, levels=4, window=4, state_path=state
    )
    fresh_env = short_episode_env(1)
    PPO("MlpPolicy", fresh_env, n_steps=16, batch_size=32, n_epochs=1, seed=1, device="cpu").learn(32, callback=resumed)
    assert resumed.level == 2
    assert fresh_env.get_attr("pos_tol") == [pytest.approx(0.01)] * 2
