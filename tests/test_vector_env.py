"""The native vector env equals a SyncVectorEnv of single envs, bit for bit."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import underactuated2r  # noqa: F401
from underactuated2r.envs.vector import Underactuated2RVectorEnv

N = 5


def assert_same(a: Any, b: Any, where: str) -> None:
    if isinstance(b, tuple):
        assert isinstance(a, tuple) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{where}[{i}]")
    elif isinstance(b, dict):
        assert set(a) == set(b), f"{where}: keys {set(a) ^ set(b)}"
        for key in b:
            assert_same(a[key], b[key], f"{where}[{key}]")
    elif isinstance(b, np.ndarray) and b.dtype == object:
        assert a.shape == b.shape, where
        for x, y in zip(a, b, strict=True):
            assert (x is None and y is None) or np.array_equal(x, y), where
    else:
        assert np.asarray(a).dtype == np.asarray(b).dtype, (
            f"{where}: dtype {np.asarray(a).dtype} vs {np.asarray(b).dtype}"
        )
        assert np.array_equal(a, b), f"{where}: {a} vs {b}"


def sync_reference(mode: AutoresetMode, **kwargs: Any) -> SyncVectorEnv:
    return SyncVectorEnv(
        [lambda: gym.make("Underactuated2R-v0", max_episode_steps=60, **kwargs) for _ in range(N)],
        autoreset_mode=mode,
    )


@pytest.mark.parametrize(
    ("mode", "reward_type"),
    [(AutoresetMode.NEXT_STEP, "quadratic"), (AutoresetMode.SAME_STEP, "quadratic"),
     (AutoresetMode.SAME_STEP, "log"), (AutoresetMode.SAME_STEP, "sparse")],
)  # fmt: skip
def test_matches_sync_vector_env_bit_for_bit(mode: AutoresetMode, reward_type: str) -> None:
    kwargs = {"terminate_on_success": True, "max_error": 0.02, "success_bonus": 1.0, "vel_tol": 0.5}
    kwargs["reward_type"] = reward_type
    native = gym.make_vec(
        "Underactuated2R-v0", num_envs=N, vectorization_mode="vector_entry_point",
        max_episode_steps=60, autoreset_mode=mode, **kwargs,
    )  # fmt: skip
    reference = sync_reference(mode, **kwargs)
    assert native.metadata["autoreset_mode"] == mode
    assert native.observation_space == reference.observation_space
    assert native.action_space == reference.action_space
    assert_same(native.reset(seed=11), reference.reset(seed=11), "reset")
    rng = np.random.default_rng(0)
    ended = 0
    for t in range(200):  # several truncations and early terminations per env
        actions = rng.uniform(-1.4, 1.4, (N, 1)).astype(np.float32)
        if t % 7 == 0:
            actions[:] = 0.0  # gives the near-target tasks a chance to terminate on success
        got, want = native.step(actions), reference.step(actions)
        assert_same(got, want, f"step {t}")
        ended += int(np.sum(want[2] | want[3]))
    assert ended >= 2 * N
    partial = np.array([True, False, True, False, False])
    assert_same(
        native.reset(seed=[1, None, 2, None, None], options={"reset_mask": partial}),
        reference.reset(seed=[1, None, 2, None, None], options={"reset_mask": partial}),
        "partial reset",
    )


def test_reset_options_set_every_env_and_bad_actions_raise() -> None:
    env = Underactuated2RVectorEnv(num_envs=3)
    obs, info = env.reset(seed=0, options={"initial_state": [0.0, 1.1], "target": [0.5, 0.8]})
    assert obs.shape == (3, 12) and np.all(info["state"] == [0.0, 1.1, 0.0, 0.0])
    before = env.states.copy()
    for bad in (np.full((3, 1), np.nan), np.zeros((3,)), np.zeros((2, 1))):
        with pytest.raises(ValueError, match="actions"):
            env.step(bad)
    assert np.array_equal(env.states, before)
    with pytest.raises(ValueError, match="num_envs"):
        Underactuated2RVectorEnv(num_envs=0)
    with pytest.raises(ValueError, match="autoreset_mode"):
        Underactuated2RVectorEnv(num_envs=2, autoreset_mode="disabled")
    with pytest.raises(ValueError, match="torque_limit"):
        Underactuated2RVectorEnv(num_envs=2, torque_limit=0.0)
    with pytest.raises(ValueError, match="reset_mask"):
        env.reset(options={"reset_mask": np.zeros(3, dtype=bool)})


def test_rgb_array_frames() -> None:
    env = Underactuated2RVectorEnv(num_envs=2, render_mode="rgb_array")
    env.reset(seed=0)
    frames = env.render()
    assert len(frames) == 2 and frames[0].shape == (400, 400, 3)
    assert not np.array_equal(frames[0], frames[1])


def test_sb3_adapter_matches_sb3_dummy_vec_env_and_trains_ppo() -> None:
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env  # noqa: F401  (import proves sb3 works)
    from stable_baselines3.common.vec_env import DummyVecEnv

    from underactuated2r.envs.sb3 import make_sb3_vec_env

    native = make_sb3_vec_env(num_envs=3, seed=4, max_episode_steps=25)
    dummy = DummyVecEnv([lambda: gym.make("Underactuated2R-v0", max_episode_steps=25) for _ in range(3)])
    dummy.seed(4)
    np.testing.assert_array_equal(native.reset(), dummy.reset())
    rng = np.random.default_rng(1)
    for _ in range(60):
        actions = rng.uniform(-1, 1, (3, 1)).astype(np.float32)
        got, want = native.step(actions), dummy.step(actions)
        for x, y in zip(got[:3], want[:3], strict=True):
            np.testing.assert_array_equal(x, y)
        for gi, wi in zip(got[3], want[3], strict=True):
            assert gi["is_success"] == wi["is_success"]
            if "terminal_observation" in wi:
                np.testing.assert_array_equal(gi["terminal_observation"], wi["terminal_observation"])
                assert gi["TimeLimit.truncated"] == wi["TimeLimit.truncated"]
    model = sb3.PPO("MlpPolicy", make_sb3_vec_env(num_envs=4, seed=0), n_steps=64, batch_size=64, n_epochs=1, seed=0)
    model.learn(total_timesteps=512)
    assert model.num_timesteps >= 512
