"""Gymnasium conventions, determinism and input validation of Underactuated2R-v0."""

from __future__ import annotations

import importlib.util
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy.integrate import solve_ivp

import underactuated2r
from underactuated2r.model import ArmParameters
from underactuated2r.tasks import distance_to_singular

from reference_dynamics import paper_derivative, rk4_step

# The checker also renders in "human" mode, which needs the "render" extra (pygame).
HAVE_PYGAME = importlib.util.find_spec("pygame") is not None


def make(**kwargs: object) -> gym.Env:
    return gym.make("Underactuated2R-v0", **kwargs)


def test_registration_and_time_limit() -> None:
    env = gym.make("underactuated2r:Underactuated2R-v0")
    assert env.spec is not None and env.spec.max_episode_steps == underactuated2r.MAX_EPISODE_STEPS
    assert env.spec.max_episode_steps * env.unwrapped.dt == pytest.approx(10.0)
    env.reset(seed=0)
    steps, truncated = 0, False
    while not truncated:
        *_, terminated, truncated, _ = env.step(np.zeros(1, dtype=np.float32))
        assert not terminated
        steps += 1
    assert steps == 1000


def test_gymnasium_env_checker_passes() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(make().unwrapped, skip_render_check=not HAVE_PYGAME)
        check_env(make(render_mode="rgb_array").unwrapped, skip_render_check=not HAVE_PYGAME)
    check_env(make(), skip_render_check=not HAVE_PYGAME)


def test_sb3_env_checker_passes() -> None:
    sb3_checker = pytest.importorskip(
        "stable_baselines3.common.env_checker", reason="the SB3 env checker needs the rl extra (stable-baselines3)"
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_checker.check_env(make(), warn=True)


def test_spaces_and_observation_layout() -> None:
    env = make()
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    assert env.observation_space.shape == (12,) and env.observation_space.dtype == np.float32
    task = underactuated2r.Task((0.3, 0.9, 1.0, -2.0), (-0.4, 1.2))
    obs, info = env.reset(seed=0, options=task.options())
    q1, q2, dq1, dq2 = task.initial_state
    expected = [math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2), dq1 / 10, dq2 / 10]
    expected += [math.cos(-0.4), math.sin(-0.4), math.cos(1.2), math.sin(1.2), -0.7 / math.pi, 0.3 / math.pi]
    np.testing.assert_allclose(obs, expected, rtol=1e-6, atol=1e-7)
    np.testing.assert_array_equal(info["state"], task.initial_state)
    np.testing.assert_allclose(info["error"], [-0.7, 0.3], atol=1e-12)
    assert info["time"] == 0.0 and info["is_success"] is False


def test_step_follows_independent_rk4_and_reports_torque() -> None:
    # The reference is Eq. (1) written out in numpy with textbook RK4 (tests/reference_dynamics.py)
    # and scipy's DOP853 on the same right-hand side: neither shares code with the model's kernels.
    env = make(torque_limit=3.0)
    _, info = env.reset(seed=1)
    params, dt, substeps = env.unwrapped.params, env.unwrapped.dt, env.unwrapped.substeps
    assert (dt, substeps) == (0.01, 8)
    x = info["state"].copy()
    actions = [0.5, -1.0, 0.25, 1.0, -0.6, 0.0, 0.9, -0.3, 1.7]
    for k, action in enumerate(actions):
        _, reward, _, _, info = env.step(np.array([action], dtype=np.float32))
        a = min(1.0, float(np.float32(action)))
        torque = a * 3.0
        assert info["torque"] == torque and info["action_clipped"] is (action > 1.0)
        np.testing.assert_allclose(info["state"], rk4_step(params, x, torque, 0.0, dt, substeps), rtol=0, atol=1e-12)
        exact = solve_ivp(
            lambda _t, y, tau=torque: paper_derivative(params, y, tau),
            (0.0, dt),
            x,
            method="DOP853",
            rtol=1e-12,
            atol=1e-12,
        ).y[:, -1]
        np.testing.assert_allclose(info["state"], exact, rtol=0, atol=1e-9)
        assert info["time"] == pytest.approx((k + 1) * dt)
        e, dq = info["error"], info["state"][2:]
        assert reward == pytest.approx(-(e @ e + 0.01 * dq @ dq + 0.001 * a**2))
        x = info["state"].copy()
    assert np.max(np.abs(x[2:])) > 0.1  # the arm really moved


def test_seeded_rollouts_are_identical() -> None:
    def run() -> np.ndarray:
        env = make()
        env.reset(seed=123)
        env.action_space.seed(5)
        states = []
        for _ in range(200):
            *_, info = env.step(env.action_space.sample())
            states.append(info["state"])
        return np.asarray(states)

    first, second = run(), run()
    assert np.array_equal(first, second)
    env = make()
    assert not np.array_equal(env.reset(seed=1)[0], env.reset(seed=2)[0])


def test_default_distribution_covers_errors_and_avoids_singular_set() -> None:
    env = make()
    errors, theta2 = [], []
    for seed in range(400):
        _, info = env.reset(seed=seed)
        errors.append(info["error"])
        theta2 += [info["state"][1], info["target"][1]]
        assert np.all(info["state"][2:] == 0.0)
    errors = np.asarray(errors)
    assert np.all(np.abs(errors) <= 1.0 + 1e-12)
    assert errors.min(axis=0).max() < -0.95 and errors.max(axis=0).min() > 0.95  # both signs, up to 1 rad
    assert np.min(distance_to_singular(np.asarray(theta2))) >= 0.2


@pytest.mark.parametrize("action", [np.array([np.nan]), np.array([np.inf]), np.zeros(2), np.zeros((1, 1)), "a"])
def test_bad_actions_raise_and_leave_state_untouched(action: object) -> None:
    env = make()
    _, info = env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(action)
    np.testing.assert_array_equal(env.unwrapped.state, info["state"])


def test_out_of_range_actions_are_clipped_and_flagged() -> None:
    env = make()
    env.reset(seed=0)
    *_, info = env.step(np.array([7.0]))
    assert info["action_clipped"] is True and info["torque"] == env.unwrapped.torque_limit
    *_, info = env.step(np.array([-1.0]))
    assert info["action_clipped"] is False and info["torque"] == -env.unwrapped.torque_limit


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"initial_state": [0.0, math.nan]}, "initial_state"),
        ({"initial_state": [0.0, 0.5, 1.0]}, "initial_state"),
        ({"target": [0.0]}, "target"),
        ({"target": [0.0, math.inf]}, "target"),
        ({"target": [0.0, math.pi / 2]}, "singular"),
        ({"target": [0.0, 0.05]}, "singular"),
        ({"goal": [0.0, 1.0]}, "unknown reset option"),
        ({"initial_state": [0.0, 0.5, 1e6, 0.0]}, "initial_state"),
    ],
)
def test_invalid_reset_options_are_rejected(options: dict, match: str) -> None:
    env = make()
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options=options)


def test_singular_target_allowed_with_warning() -> None:
    env = make()
    with pytest.warns(UserWarning, match="singular"):
        _, info = env.reset(seed=0, options={"target": [0.0, 0.0], "allow_singular": True})
    assert np.array_equal(info["target"], [0.0, 0.0])


def test_two_element_initial_state_means_rest_and_missing_target_is_drawn() -> None:
    env = make()
    _, info = env.reset(seed=3, options={"initial_state": [0.1, 0.9]})
    np.testing.assert_array_equal(info["state"], [0.1, 0.9, 0.0, 0.0])
    assert distance_to_singular(info["target"][1]) >= 0.2


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"dt": 0.0}, "dt"),
        ({"dt": math.nan}, "dt"),
        ({"substeps": 0}, "substeps"),
        ({"torque_limit": -1.0}, "torque_limit"),
        ({"m2": 0.0}, "m2"),
        ({"lc1": 0.9}, "lc1"),
        ({"position_weight": -1.0}, "position_weight"),
        ({"reward_type": "dense"}, "reward_type"),
        ({"max_error": 5.0}, "max_error"),
        ({"singular_margin": 1.0}, "singular_margin"),
        ({"mass": 1.0}, "unknown argument"),
        ({"render_mode": "ascii"}, "render_mode"),
    ],
)
def test_invalid_kwargs_are_rejected(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make(**kwargs)


def test_physical_kwargs_reach_the_model() -> None:
    env = make(m2=0.7, l1=0.4, b2=0.01)
    params = env.unwrapped.params
    assert (params.m2, params.l1, params.b2) == (0.7, 0.4, 0.01)
    assert make(params=ArmParameters.uniform_rods(m2=0.2)).unwrapped.params.m2 == 0.2


def test_success_flag_and_termination() -> None:
    env = make(terminate_on_success=True, success_bonus=1.0)
    env.reset(seed=0, options={"initial_state": [0.5, 0.8, 0.0, 0.0], "target": [0.5, 0.8]})
    _, reward, terminated, _, info = env.step(np.zeros(1))
    assert info["is_success"] and terminated and reward == pytest.approx(1.0)
    env = make()
    env.reset(seed=0, options={"initial_state": [0.5, 0.8, 0.0, 0.04], "target": [0.5 + 0.009, 0.8]})
    *_, terminated, _, info = env.step(np.zeros(1))
    assert info["is_success"] and not terminated


def test_extreme_but_valid_inputs_stay_finite() -> None:
    env = make(torque_limit=50.0)
    env.reset(seed=0, options={"initial_state": [0.0, 0.3, 90.0, -90.0]})
    for k in range(1000):
        obs, *_, info = env.step(np.array([1.0 if (k // 37) % 2 else -1.0]))
        assert np.all(np.isfinite(info["state"])) and np.all(np.isfinite(obs))
        assert env.observation_space.contains(obs)


def test_rgb_array_render_draws_the_arm() -> None:
    env = make(render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.array([1.0]))
    frame = env.render()
    assert frame.shape == (400, 400, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) >= 5  # background, ghost, two links, torque bar
    assert env.metadata["render_fps"] == 50
    env.close()


def test_human_render_with_dummy_display(monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = make(render_mode="human")
    env.reset(seed=0)
    env.step(np.array([0.2]))
    env.close()


def test_goal_env_follows_the_gymnasium_robotics_convention() -> None:
    env = gym.make("Underactuated2RGoal-v0")
    check_env(env.unwrapped, skip_render_check=not HAVE_PYGAME)
    obs, _ = env.reset(seed=0, options={"initial_state": [0.0, 1.1], "target": [0.5, 0.8]})
    assert set(obs) == {"observation", "achieved_goal", "desired_goal"}
    obs, reward, *_, info = env.step(np.array([0.3]))
    e, dq = info["error"], info["state"][2:]
    assert reward == pytest.approx(-(e @ e + 0.01 * dq @ dq), rel=1e-5)
    batch = env.unwrapped.compute_reward(np.stack([obs["achieved_goal"]] * 3), np.stack([obs["desired_goal"]] * 3), {})
    np.testing.assert_allclose(batch, reward)
    at_goal = env.unwrapped.compute_reward(obs["desired_goal"], obs["desired_goal"], {})
    assert at_goal == pytest.approx(0.0, abs=1e-9)
    assert not hasattr(gym.make("Underactuated2R-v0").unwrapped, "compute_reward")


def test_goal_env_passes_the_sb3_env_checker() -> None:
    sb3_checker = pytest.importorskip(
        "stable_baselines3.common.env_checker", reason="the SB3 env checker needs the rl extra (stable-baselines3)"
    )
    sb3_checker.check_env(gym.make("Underactuated2RGoal-v0").unwrapped)


def test_goal_env_steps_the_same_arm_as_the_plain_env() -> None:
    task = {"initial_state": [0.2, 1.1, 0.3, -0.4], "target": [0.5, 0.8]}
    plain, goal = make(), gym.make("Underactuated2RGoal-v0")
    box, _ = plain.reset(seed=0, options=task)
    obs, _ = goal.reset(seed=0, options=task)
    assert goal.observation_space.contains(obs) and plain.observation_space.contains(box)
    rng = np.random.default_rng(3)
    for _ in range(25):
        action = rng.uniform(-1.0, 1.0, 1).astype(np.float32)
        box, plain_reward, *_, plain_info = plain.step(action)
        obs, goal_reward, *_, goal_info = goal.step(action)
        np.testing.assert_array_equal(goal_info["state"], plain_info["state"])
        np.testing.assert_array_equal(obs["observation"], box[:6])
        np.testing.assert_array_equal(obs["desired_goal"][:4], box[6:10])
        # The goal reward drops the torque term: the plain reward minus it.
        torque_term = 0.001 * float(np.clip(action[0], -1, 1)) ** 2
        assert goal_reward == pytest.approx(plain_reward + torque_term, rel=1e-5, abs=1e-9)


def test_sparse_reward_is_zero_inside_the_tolerance_and_minus_one_outside() -> None:
    env = make(reward_type="sparse")
    env.reset(seed=0, options={"initial_state": [0.5, 0.8], "target": [0.5, 0.8]})
    assert env.step(np.zeros(1))[1] == 0.0
    env.reset(seed=0, options={"initial_state": [0.5, 0.8], "target": [0.5 + 0.02, 0.8]})
    assert env.step(np.zeros(1))[1] == -1.0


def test_log_reward_halving_the_distance_earns_the_same_at_every_scale() -> None:
    # At rest with zero action, -reward = log(1 + |e| / pos_tol): far from the target, halving
    # the error gains log 2 whatever its size (the point of this shaping).
    env = make(reward_type="log")

    def reward_at(error: float) -> float:
        env.reset(seed=0, options={"initial_state": [0.5, 0.8 - error], "target": [0.5, 0.8]})
        return env.step(np.zeros(1))[1]

    assert reward_at(0.0) == pytest.approx(0.0, abs=1e-12)
    for error in (1.6, 0.8):
        gain = reward_at(error / 2) - reward_at(error)
        assert gain == pytest.approx(math.log(2.0), rel=0.03)
    assert reward_at(0.005) > reward_at(0.01) > reward_at(0.1)


def test_set_tolerance_widens_success_and_bad_values_change_nothing() -> None:
    env = make()
    options = {"initial_state": [0.5, 0.8], "target": [0.5 + 0.2, 0.8]}
    env.reset(seed=0, options=options)
    assert not env.step(np.zeros(1))[4]["is_success"]
    env.unwrapped.set_tolerance(0.35, 1.0)
    env.reset(seed=0, options=options)
    assert env.step(np.zeros(1))[4]["is_success"]
    for bad in ((0.0, 1.0), (0.1, math.nan)):
        with pytest.raises(ValueError, match=r"pos_tol|vel_tol"):
            env.unwrapped.set_tolerance(*bad)
    assert (env.unwrapped.pos_tol, env.unwrapped.vel_tol) == (0.35, 1.0)


def test_goal_env_sparse_reward_relabels_to_zero_at_the_goal() -> None:
    env = gym.make("Underactuated2RGoal-v0", reward_type="sparse")
    obs, _ = env.reset(seed=4)
    achieved = np.stack([obs["achieved_goal"], obs["desired_goal"]])
    desired = np.stack([obs["desired_goal"], obs["desired_goal"]])
    np.testing.assert_array_equal(env.unwrapped.compute_reward(achieved, desired, None), [-1.0, 0.0])
