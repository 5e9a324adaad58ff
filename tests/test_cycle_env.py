"""Underactuated2RCycle-v0 and its torque-level wrapper: checkers, execution, exact equivalence, agent loading."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from numpy.polynomial import legendre

import underactuated2r
from underactuated2r import model
from underactuated2r.control.base import Policy
from underactuated2r.envs.cycle import CyclePolicy, Underactuated2RCycleEnv
from underactuated2r.envs.underactuated2r import decode_observation
from underactuated2r.evaluation import evaluate_policy, rollout
from underactuated2r.model import ArmParameters
from underactuated2r.model.rollouts import basis_matrix
from underactuated2r.tasks import Task, paper_cases

# The checker also renders in "human" mode, which needs the "render" extra (pygame).
HAVE_PYGAME = importlib.util.find_spec("pygame") is not None

HAS_SB3 = importlib.util.find_spec("stable_baselines3") is not None
REST_TASK = Task((0.3, 1.1, 0.0, 0.0), (0.3, 1.1), name="rest_at_target")


class Replay:
    """A cycle-level policy that plays a fixed sequence of coefficient actions and counts its calls."""

    def __init__(self, actions: np.ndarray) -> None:
        self.actions, self.calls = actions, 0

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True):
        action = self.actions[self.calls % len(self.actions)]
        self.calls += 1
        return action, state


def run_cycles(env: gym.Env, task: Task, actions: np.ndarray) -> tuple[np.ndarray, list[dict[str, Any]]]:
    """The plant's state at every control step ``(steps + 1, 4)`` and the per-cycle infos."""
    _, info = env.reset(seed=0, options=task.options())
    states, infos = [info["state"]], []
    for action in actions:
        _, _, terminated, truncated, info = env.step(action)
        states.extend(info["states"])
        infos.append(info)
        if terminated or truncated:
            break
    return np.asarray(states), infos


def small_actions(n_cycles: int, n_basis: int = 8, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-0.02, 0.02, (n_cycles, n_basis)).astype(np.float32)


# ---------------------------------------------------------------------------------- the env


def test_the_cycle_env_passes_gymnasiums_checker() -> None:
    env = gym.make(underactuated2r.CYCLE_ENV_ID)
    check_env(env.unwrapped, skip_render_check=not HAVE_PYGAME)
    assert env.action_space.shape == (8,) and env.observation_space.shape == (12,)


@pytest.mark.skipif(not HAS_SB3, reason='SB3 is the "rl" extra')
def test_the_cycle_env_passes_sb3s_checker() -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    sb3_check_env(gym.make(underactuated2r.CYCLE_ENV_ID, n_basis=5), warn=True)


def test_an_episode_is_ten_cycles_of_the_standard_env() -> None:
    env = gym.make(underactuated2r.CYCLE_ENV_ID)
    states, infos = run_cycles(env, paper_cases()[0], small_actions(20))
    assert len(infos) == 10 and states.shape == (1001, 4)
    assert infos[-1]["time"] == pytest.approx(10.0)


def test_the_observation_is_the_standard_one_at_the_cycle_start() -> None:
    cycle, standard = gym.make(underactuated2r.CYCLE_ENV_ID), gym.make(underactuated2r.ENV_ID)
    task = paper_cases()[1]
    obs, _ = cycle.reset(seed=3, options=task.options())
    expected, _ = standard.reset(seed=3, options=task.options())
    np.testing.assert_array_equal(obs, expected)
    obs, _, _, _, info = cycle.step(small_actions(1)[0])
    assert obs.dtype == np.float32
    q, t, e = info["state"], info["target"], info["error"]
    features = [*np.cos(q[:1]), *np.sin(q[:1]), *np.cos(q[1:2]), *np.sin(q[1:2]), *(q[2:] / 10.0)]
    features += [np.cos(t[0]), np.sin(t[0]), np.cos(t[1]), np.sin(t[1]), *(e / np.pi)]
    np.testing.assert_allclose(obs, features, rtol=0, atol=1e-6)


def test_a_zero_action_keeps_a_rest_state_at_rest() -> None:
    env = gym.make(underactuated2r.CYCLE_ENV_ID)
    states, infos = run_cycles(env, REST_TASK, np.zeros((2, 8), dtype=np.float32))
    assert np.max(np.abs(states - states[0])) < 1e-12
    assert np.all(infos[0]["torques"] == 0.0) and infos[0]["is_success"]
    assert infos[0]["clipped_steps"] == 0


def test_the_basis_is_the_legendre_weighted_input_with_zero_ends() -> None:
    s = np.linspace(0.0, 1.0, 11)
    rows = basis_matrix(6)
    for k in range(6):
        independent = s * (1.0 - s) * legendre.legval(2.0 * s - 1.0, np.eye(6)[k])
        np.testing.assert_allclose(np.polynomial.polynomial.polyval(s, rows[k]), independent, atol=1e-12)
    from underactuated2r.control import planner

    assert planner.basis_matrix is basis_matrix


def test_applied_torques_are_the_nominal_computed_torques_without_clipping() -> None:
    """An independent re-execution: u from numpy's Legendre series, computed torque and ZOH step per control step."""
    env = gym.make(underactuated2r.CYCLE_ENV_ID)
    base: Underactuated2RCycleEnv = env.unwrapped
    obs, _ = env.reset(seed=0, options=paper_cases()[0].options())
    action = small_actions(1, seed=4)[0]
    _, _, _, _, info = env.step(action)
    assert info["clipped_steps"] == 0 and info["peak_torque"] <= base.plant.torque_limit

    a = action.astype(np.float64) * base.coefficient_scale
    n, dt, period = 100, base.plant.dt, base.period
    x, _ = decode_observation(obs)
    torques = np.empty(n)
    for k in range(n):
        s = (k + 0.5) / n
        u = s * (1.0 - s) * legendre.legval(2.0 * s - 1.0, a) / period**2
        torques[k] = model.torque_for_acceleration(base.plant.params, x, u)
        x = model.step(base.plant.params, x, torques[k], dt, base.plant.substeps)
    np.testing.assert_allclose(info["planned_torques"], torques, rtol=0, atol=1e-9)
    # Applied through the plant's float32 action: equal up to that rounding.
    limit = base.plant.torque_limit
    np.testing.assert_array_equal(info["torques"], np.float32(torques / limit).astype(np.float64) * limit)
    assert np.max(np.abs(info["torques"] - torques)) <= 1e-7 * limit


def test_large_coefficients_are_clipped_and_reported() -> None:
    env = gym.make(underactuated2r.CYCLE_ENV_ID)
    limit = env.unwrapped.plant.torque_limit
    env.reset(seed=0, options=paper_cases()[0].options())
    _, _, _, _, info = env.step(np.full(8, 1.5, dtype=np.float32))
    assert info["action_clipped"]
    assert info["clipped_steps"] > 0 and info["peak_torque"] > limit
    assert np.max(np.abs(info["torques"])) == pytest.approx(limit)
    assert np.count_nonzero(np.abs(info["planned_torques"]) > limit) == info["clipped_steps"]


def test_a_diverging_nominal_plan_sends_zero_torque_and_counts_as_clipped() -> None:
    """A state and action met by an untrained PPO agent, where the nominal rollout itself blows up."""
    obs = np.array(
        [-0.9996717, 0.02562227, 0.9271224, 0.37475866, 6.9192104, -8.0957775,
         0.6520163, 0.758205, -0.9670439, -0.25460985, -0.7179199, 0.95967263],
        dtype=np.float32,
    )  # fmt: skip
    action = np.array([-0.41954422, 1.0, 1.0, -0.41588098, -0.8209044, 0.5182059], dtype=np.float32)
    command = Underactuated2RCycleEnv(period=0.5, n_basis=6, torque_limit=4.0).executor.command(obs, action)
    invalid = ~np.isfinite(command.torques)
    assert invalid.any() and np.all(np.isfinite(command.actions))
    assert np.all(command.actions[invalid] == 0.0) and np.all(command.clipped[invalid])
    assert command.peak_torque == np.inf


def test_the_reward_is_minus_the_cycle_end_error_and_speed_plus_the_bonus() -> None:
    env = gym.make(underactuated2r.CYCLE_ENV_ID, success_bonus=2.0, end_speed_weight=0.5)
    env.reset(seed=0, options=paper_cases()[2].options())
    _, reward, _, _, info = env.step(small_actions(1, seed=7)[0])
    e, dq = info["error"], info["state"][2:]
    assert not info["is_success"]
    assert reward == pytest.approx(-(np.linalg.norm(e) + 0.5 * np.linalg.norm(dq)))
    env.reset(seed=0, options=REST_TASK.options())
    _, reward, _, _, info = env.step(np.zeros(8, dtype=np.float32))
    assert info["is_success"] and reward == pytest.approx(2.0)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"period": 0.015}, "period"),
        ({"period": 0.0}, "period"),
        ({"n_basis": 0}, "n_basis"),
        ({"n_basis": 2.5}, "n_basis"),
        ({"coefficient_scale": -1.0}, "coefficient_scale"),
        ({"end_speed_weight": float("nan")}, "end_speed_weight"),
        ({"torque_limit": 0.0}, "torque_limit"),
        ({"wheel": 1.0}, "wheel"),
        ({"joint1_to_target": "yes"}, "joint1_to_target"),
        ({"joint1_to_target": True, "n_basis": 2}, "n_basis"),
        ({"joint1_to_target": True, "joint1_corrections": -1}, "joint1_corrections"),
        ({"joint1_to_target": True, "joint1_corrections": 1.5}, "joint1_corrections"),
        ({"joint1_to_target": True, "joint1_corrections": 11}, "joint1_corrections"),
        ({"joint1_corrections": 2}, "joint1_corrections"),
    ],
)
def test_bad_arguments_name_the_field(kwargs: dict[str, Any], field: str) -> None:
    with pytest.raises(ValueError, match=field):
        Underactuated2RCycleEnv(**kwargs)


def test_a_bad_action_raises_and_leaves_the_state_unchanged() -> None:
    env = gym.make(underactuated2r.CYCLE_ENV_ID)
    env.reset(seed=0, options=paper_cases()[0].options())
    before = env.unwrapped.plant.state
    for bad in (np.zeros(7), np.array([np.nan] + [0.0] * 7), "x"):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)
    np.testing.assert_array_equal(env.unwrapped.plant.state, before)


def test_joint1_to_target_brings_joint_1_to_rest_at_its_target_whatever_the_action() -> None:
    env = Underactuated2RCycleEnv(joint1_to_target=True)
    assert env.action_space.shape == (6,)
    check_env(env, skip_render_check=True)
    rng = np.random.default_rng(3)
    # From rest, and from a moving start with the target across the wrap at +-pi. Joint 1 lands
    # within the zero-order hold's error: each step's torque is computed at the step's start
    # state, and the speeds the passive joint reaches shift joint 1's acceleration within it.
    for start, target, bound in [
        ((0.0, 1.1, 0.0, 0.0), (0.5, 0.8), 0.02),
        ((3.0, -1.0, 0.4, -0.7), (-2.9, -1.3), 0.02),
    ]:
        for _ in range(3):
            env.reset(seed=0, options={"initial_state": list(start), "target": list(target)})
            _, _, _, _, info = env.step(rng.uniform(-0.05, 0.05, 6).astype(np.float32))
            assert info["clipped_steps"] == 0
            assert abs(info["error"][0]) < bound and abs(info["state"][2]) < bound
            # while the passive joint moves with the action
            assert abs(info["error"][1]) > 1e-2
    # without the parameterisation the same zero action leaves joint 1's error where it was
    plain = Underactuated2RCycleEnv()
    plain.reset(seed=0, options={"initial_state": [0.0, 1.1, 0.0, 0.0], "target": [0.5, 0.8]})
    assert abs(plain.step(np.zeros(8, dtype=np.float32))[4]["error"][0] - 0.5) < 1e-9


def test_joint1_corrections_land_joint_1_on_its_target_after_a_full_size_maneuver() -> None:
    # A maneuver of the size that steers the passive joint near the target (peak torque about
    # 1 N m): the plain landing map misses by the zero-order hold's drift, the corrected one
    # lands to the rollout's precision, and the plant's trajectory is the corrected plan's.
    rng = np.random.default_rng(5)
    start, target = [0.3, 0.7, 0.0, 0.0], [0.4, 0.8]
    worst_plain, worst_corrected = 0.0, 0.0
    for _ in range(3):
        v = rng.normal(size=6)
        action = (0.3 * v / np.linalg.norm(v)).astype(np.float32)
        misses = {}
        for corrections in (0, 3):
            env = Underactuated2RCycleEnv(period=1.25, joint1_to_target=True, joint1_corrections=corrections)
            obs, _ = env.reset(seed=0, options={"initial_state": start, "target": target})
            _, _, _, _, info = env.step(action)
            assert info["clipped_steps"] == 0
            misses[corrections] = max(abs(info["error"][0]), abs(info["state"][2]))
            command = env.executor.command(obs, action)
            np.testing.assert_allclose(command.states[-1], info["state"], atol=1e-5)
        worst_plain, worst_corrected = max(worst_plain, misses[0]), max(worst_corrected, misses[3])
    assert worst_plain > 1e-2
    assert worst_corrected < 1e-5


def test_joint1_to_target_spans_exactly_the_polynomials_that_leave_joint_1_alone() -> None:
    executor = Underactuated2RCycleEnv(joint1_to_target=True).executor
    params, x = ArmParameters(), np.array([0.2, 1.0, 0.0, 0.0])
    basis = basis_matrix(8)
    # an independent computation of joint 1's end state: the exact rollout of each direction, joint 2 frozen far
    for column in executor.null_space.T:
        states, _ = model.rollout_acceleration_polynomial_zoh(params, x, 50.0 * column @ basis, 1.0, 0.01, 8)
        assert abs(states[-1, 0] - x[0]) < 2e-3 and abs(states[-1, 2]) < 2e-3
    np.testing.assert_allclose(executor.null_space.T @ executor.null_space, np.eye(6), atol=1e-12)
    np.testing.assert_allclose(executor.joint1_map @ executor.null_space, 0.0, atol=1e-12)
    # the least-norm part is orthogonal to the action's span: the action cannot undo it
    a1 = executor.joint1_coefficients(x, np.array([0.7, 1.0]))
    np.testing.assert_allclose(executor.null_space.T @ a1, 0.0, atol=1e-9)
    assert np.linalg.norm(a1) > 1.0


# ------------------------------------------------------------------------------ the wrapper


@pytest.mark.parametrize(
    "kwargs",
    [{}, {"period": 0.5, "n_basis": 5, "torque_limit": 4.0, "m2": 0.6}, {"joint1_to_target": True}],
)
def test_the_wrapper_reproduces_the_cycle_envs_trajectory_exactly(kwargs: dict[str, Any]) -> None:
    cycle_kwargs = {k: v for k, v in kwargs.items() if k in ("period", "n_basis", "joint1_to_target")}
    plant_kwargs = {k: v for k, v in kwargs.items() if k not in cycle_kwargs}
    n_basis = kwargs.get("n_basis", 8) - (2 if kwargs.get("joint1_to_target") else 0)
    cycles = round(10.0 / kwargs.get("period", 1.0))
    actions = small_actions(cycles, n_basis, seed=1)
    env = Underactuated2RCycleEnv(**kwargs)  # unwrapped: as many cycles as the standard episode has
    task = paper_cases()[0]
    expected, infos = run_cycles(env, task, actions)
    assert sum(info["clipped_steps"] for info in infos) < len(expected) - 1  # mostly unclipped, some maybe

    inner = Replay(actions)
    policy = CyclePolicy.from_env_kwargs(inner, kwargs)
    assert isinstance(policy, Policy)
    for _ in range(2):  # the second episode checks that episode_start resets the phase
        _, states, torques, _ = rollout(policy, gym.make(underactuated2r.ENV_ID, **plant_kwargs), task, seed=0)
        np.testing.assert_array_equal(states, expected)
        np.testing.assert_array_equal(torques, np.concatenate([info["torques"] for info in infos]))
        inner.calls = 0
    assert policy.diagnostics["cycles"] == cycles


def test_the_phase_is_the_policy_state_and_episode_start_resets_it() -> None:
    env = Underactuated2RCycleEnv(period=0.1)
    obs, _ = env.reset(seed=0, options=paper_cases()[0].options())
    inner = Replay(small_actions(3))
    policy = CyclePolicy(inner, env.executor)
    phases = [policy.predict(obs, episode_start=np.array([i == 0]))[1] for i in range(25)]
    assert phases == [*range(1, 11), *range(1, 11), 1, 2, 3, 4, 5] and inner.calls == 3
    action, phase = policy.predict(obs[None], episode_start=np.array([True]))
    assert phase == 1 and inner.calls == 4 and action.shape == (1, 1) and action.dtype == np.float32
    policy.reset()
    assert policy.predict(obs)[1] == 1 and inner.calls == 5


def test_the_execution_model_is_the_nominal_one_whatever_the_plant() -> None:
    """A mismatched plant changes the trajectory but not the torques the policy sends."""
    actions = small_actions(1, seed=2)
    task = paper_cases()[0]
    _, nominal = run_cycles(Underactuated2RCycleEnv(), task, actions)
    mismatched_env = Underactuated2RCycleEnv(params=ArmParameters().replace(m2=0.8))
    _, mismatched = run_cycles(mismatched_env, task, actions)
    assert not np.allclose(nominal[0]["states"], mismatched[0]["states"])
    policy = CyclePolicy(Replay(actions), Underactuated2RCycleEnv().executor)
    _, _, torques, _ = rollout(policy, gym.make(underactuated2r.ENV_ID, m2=0.8), task, max_steps=100)
    np.testing.assert_array_equal(torques, nominal[0]["torques"])


def test_terminate_on_success_ends_the_cycle_at_the_first_success() -> None:
    env = gym.make(underactuated2r.CYCLE_ENV_ID, terminate_on_success=True)
    env.reset(seed=0, options=REST_TASK.options())
    _, _, terminated, _, info = env.step(np.zeros(8, dtype=np.float32))
    assert terminated and info["is_success"] and info["states"].shape == (1, 4)


def test_the_experts_own_cycle_solution_converges_in_one_cycle() -> None:
    """The action space contains a converging policy: the expert's plan, normalised, lands inside tolerance."""
    env = gym.make(underactuated2r.CYCLE_ENV_ID)
    base: Underactuated2RCycleEnv = env.unwrapped
    _, info = env.reset(seed=0, options=paper_cases()[0].options())
    # The cycle env's period is fixed: the expert's effort objective plans at it.
    expert = underactuated2r.SteeringExpert.from_env(base.plant, library=None, objective="effort")
    plan = expert.planner.plan(info["state"], info["target"])
    assert plan.success and plan.period == pytest.approx(base.period)
    action = plan.coefficients / base.coefficient_scale
    assert np.max(np.abs(action)) <= 1.0
    _, _, _, _, info = env.step(action.astype(np.float32))
    assert info["is_success"] and info["clipped_steps"] == 0
    assert np.max(np.abs(info["error"])) < 1e-4


# ----------------------------------------------------------------------------- agent folders


@pytest.mark.skipif(not HAS_SB3, reason='SB3 is the "rl" extra')
def test_sb3agent_loads_a_cycle_level_folder_and_runs_it_on_the_standard_env(tmp_path: Path) -> None:
    import torch
    import yaml
    from stable_baselines3 import PPO

    from underactuated2r.evaluation.agents import CycleAgent, SB3Agent

    torch.set_num_threads(1)
    env_kwargs = {"period": 0.5, "n_basis": 6, "torque_limit": 4.0}
    train_env = gym.make(underactuated2r.CYCLE_ENV_ID, **env_kwargs)
    ppo = PPO("MlpPolicy", train_env, n_steps=16, batch_size=16, n_epochs=1, seed=0, device="cpu")
    ppo.learn(total_timesteps=32)
    ppo.save(tmp_path / "model.zip")
    config = {
        "algo": "ppo",
        "level": "cycle",
        "env_id": underactuated2r.CYCLE_ENV_ID,
        "env_kwargs": env_kwargs,
        "seed": 0,
        "n_envs": 1,
        "hyperparams_file": "baselines/hyperparams/ppo.yml",
        "hyperparams": {"n_steps": 16, "batch_size": 16, "n_epochs": 1},
        "budget": {"env_steps": int(ppo.num_timesteps), "wall_time_s": 1.0},
        "final_dev_evaluation": {"success_rate": 0.0},
        "command": "test",
    }
    (tmp_path / "config.yml").write_text(yaml.safe_dump(config, sort_keys=False))

    agent = SB3Agent.load(tmp_path)
    assert isinstance(agent, CycleAgent) and isinstance(agent, Policy)
    assert agent.env_id == underactuated2r.ENV_ID and agent.env_kwargs == {"torque_limit": 4.0}
    task = paper_cases()[0]
    result = evaluate_policy(agent, [task], env_kwargs=agent.env_kwargs, env_id=agent.env_id, keep_trajectories=True)
    record = result.records[0]
    assert record.states.shape == (1001, 4) and np.isfinite(record.metrics.final_error)
    assert np.max(np.abs(record.torques)) <= 4.0

    # The same model stepped on the cycle env gives the same trajectory.
    cycle_env = Underactuated2RCycleEnv(**env_kwargs)
    obs, info = cycle_env.reset(seed=0, options=task.options())
    expected = [info["state"]]
    for _ in range(20):
        action, _ = ppo.predict(obs, deterministic=True)
        obs, _, _, _, info = cycle_env.step(action)
        expected.extend(info["states"])
    np.testing.assert_array_equal(record.states, np.asarray(expected))
    assert agent.diagnostics["cycles"] == 20


@pytest.mark.skipif(not HAS_SB3, reason='SB3 is the "rl" extra')
def test_an_unknown_level_is_a_clear_error(tmp_path: Path) -> None:
    import yaml
    from stable_baselines3 import PPO

    from underactuated2r.evaluation.agents import SB3Agent

    PPO("MlpPolicy", gym.make(underactuated2r.CYCLE_ENV_ID), n_steps=8, batch_size=8, device="cpu").save(
        tmp_path / "model.zip"
    )
    (tmp_path / "config.yml").write_text(yaml.safe_dump({"algo": "ppo", "level": "episode"}))
    with pytest.raises(ValueError, match="level"):
        SB3Agent.load(tmp_path)
