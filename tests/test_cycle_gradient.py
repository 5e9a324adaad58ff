"""The differentiable cycle of ``baselines/cycle_gradient.py`` and the steering features of its policy."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("stable_baselines3") is None, reason='torch and SB3 are the "rl" extra'
)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "baselines"))


@pytest.fixture(scope="module")
def setup():
    import cycle_gradient
    import torch

    torch.manual_seed(0)
    model, env = cycle_gradient.make_policy(0, cycle_gradient.Hyperparameters())
    return cycle_gradient, model, env, cycle_gradient.TorchCycle(env)


def test_the_torch_cycle_is_the_numpy_zero_order_hold_rollout(setup) -> None:
    import torch

    from underactuated2r.model import rollout_acceleration_polynomial_zoh
    from underactuated2r.model.rollouts import basis_matrix

    _cg, _, env, cycle = setup
    executor = env.executor
    rng = np.random.default_rng(0)
    for _ in range(3):
        x = np.concatenate([rng.uniform(-3, 3, 2), rng.uniform(-1, 1, 2)])
        target = rng.uniform(-3, 3, 2)
        action = rng.uniform(-0.05, 0.05, 6)
        a, _ = executor.coefficients(action, x, target)
        states, torques = rollout_acceleration_polynomial_zoh(
            env.plant.params, x, a @ basis_matrix(8) / executor.period**2, executor.period, env.plant.dt, 8
        )
        if np.abs(torques).max() > env.plant.torque_limit:
            continue
        as_t = [torch.tensor(v, dtype=torch.float64)[None] for v in (x, target, action)]
        _end, planned, path = cycle.run(*as_t, substeps=8, exact=True)
        np.testing.assert_allclose(path[0].numpy(), states, rtol=0, atol=1e-10)
        np.testing.assert_allclose(planned[0].numpy(), torques, rtol=0, atol=1e-9)
        end_grad, _, _ = cycle.run(*as_t, substeps=8, exact=False)
        np.testing.assert_allclose(end_grad[0].numpy(), states[-1], rtol=0, atol=1e-10)


def test_the_torch_cycle_clips_like_the_env(setup) -> None:
    import torch

    _, _, env, cycle = setup
    _obs, info = env.reset(seed=0, options={"initial_state": [0.0, 1.1, 0.0, 0.0], "target": [0.5, 0.8]})
    action = np.array([0.9, -0.9, 0.9, -0.9, 0.9, -0.9], dtype=np.float32)
    _, _, _, _, step_info = env.step(action)
    assert step_info["clipped_steps"] > 0
    state, target = (torch.tensor(info[k], dtype=torch.float64)[None] for k in ("state", "target"))
    # the env plans from the float32 observation, the torch cycle from the exact state
    end, _, _ = cycle.run(state, target, torch.tensor(action, dtype=torch.float64)[None], substeps=8, exact=True)
    np.testing.assert_allclose(end[0].numpy(), step_info["state"], rtol=0, atol=1e-4)


def test_the_torch_observation_is_the_envs(setup) -> None:
    import torch

    _, _, env, cycle = setup
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        torch_obs = cycle.observation(*(torch.tensor(info[k], dtype=torch.float64)[None] for k in ("state", "target")))
        np.testing.assert_allclose(torch_obs[0].numpy(), obs, rtol=0, atol=1e-6)


def test_the_gradient_of_the_cycle_matches_finite_differences(setup) -> None:
    import torch

    _, _, _, cycle = setup
    x = torch.tensor([[0.1, 1.0, 0.2, -0.3]], dtype=torch.float64)
    target = torch.tensor([[0.4, 0.7]], dtype=torch.float64)

    def end_distance(action: torch.Tensor) -> torch.Tensor:
        end, _, _ = cycle.run(x, target, action, substeps=1)
        return cycle.distance(end, target)

    action = torch.full((1, 6), 0.02, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(end_distance, (action,), eps=1e-6, atol=1e-5)


def test_steering_features_are_the_error_direction_and_size() -> None:
    import torch

    from underactuated2r.evaluation.features import SteeringFeatures, steering_features

    rng = np.random.default_rng(1)
    obs = rng.uniform(-1, 1, (5, 12)).astype(np.float32)
    out = steering_features(torch.tensor(obs), speed_scale=10.0, speed_weight=0.5).numpy()
    vector = np.concatenate([obs[:, 10:12] * math.pi, obs[:, 4:6] * 10.0 * 0.5], axis=1).astype(np.float64)
    rho = np.linalg.norm(vector, axis=1)
    np.testing.assert_array_equal(out[:, :12], obs)
    np.testing.assert_allclose(out[:, 12:16], vector / rho[:, None], rtol=1e-5)
    np.testing.assert_allclose(out[:, 16], np.sqrt(rho), rtol=1e-5)
    np.testing.assert_allclose(out[:, 17], np.log(rho), rtol=1e-5)
    # at the target the floor keeps every feature finite
    assert np.isfinite(steering_features(torch.zeros(1, 12)).numpy()).all()
    from gymnasium import spaces

    box = spaces.Box(-1, 1, (12,))
    with pytest.raises(ValueError, match="speed_weight"):
        SteeringFeatures(box, speed_weight=0.0)
    with pytest.raises(ValueError, match="observation_space"):
        SteeringFeatures(spaces.Box(-1, 1, (3,)))


def test_a_short_training_lowers_the_loss_on_held_out_states_and_saves_a_loadable_agent(tmp_path: Path) -> None:
    import cycle_gradient as cg
    import gymnasium as gym
    import torch

    import underactuated2r
    from underactuated2r.envs.cycle import Underactuated2RCycleEnv
    from underactuated2r.evaluation.agents import CycleAgent, SB3Agent

    hp = cg.Hyperparameters(batch=64, iterations=30, pool=2000, refresh_every=15, refresh_tasks=16,
                            dev_tasks=4, evaluate_every=30, checkpoint_every=15, learning_rate=1e-3)  # fmt: skip
    x, target = cg.tasks_tensor(128, 9999)

    cycle = cg.TorchCycle(Underactuated2RCycleEnv(**cg.ENV_KWARGS))

    def held_out_loss(model) -> float:
        with torch.no_grad():
            action = cg.deterministic_action(model, cycle.observation(x, target))
            end, _, _ = cycle.run(x, target, action, substeps=1)
            return float(torch.log(cycle.distance(end, target) + hp.floor).mean())

    torch.manual_seed(0)
    untrained, _ = cg.make_policy(0, hp)
    before = held_out_loss(untrained)
    config = cg.train(0, tmp_path, hp, "test")
    agent = SB3Agent.load(tmp_path)
    assert isinstance(agent, CycleAgent)
    after = held_out_loss(agent.model)
    assert after < before - 0.05, (before, after)
    assert config["budget"]["env_steps"] > 0 and (tmp_path / "evaluations.csv").is_file()
    env = gym.make(underactuated2r.ENV_ID)
    obs, _ = env.reset(seed=0)
    action, _ = agent.predict(obs, episode_start=np.array([True]))
    assert action.shape == (1,) and env.action_space.contains(action)

    # SB3 fine-tuning from these weights keeps the network and the action parameterisation
    import finetune_cycle

    tuned = finetune_cycle.finetune(tmp_path, tmp_path / "tuned", finetune_cycle.FineTuning.quick(), 0, "test")
    assert tuned["budget"]["env_steps"] > config["budget"]["env_steps"]
    assert tuned["env_kwargs"]["joint1_to_target"] is True
    loaded = SB3Agent.load(tmp_path / "tuned")
    assert isinstance(loaded, CycleAgent)
    features = loaded.model.policy.features_extractor
    assert type(features).__name__ == "SteeringFeatures"


def test_a_seed_whose_task_generators_could_reach_the_evaluation_seeds_is_refused(tmp_path: Path) -> None:
    import cycle_gradient as cg

    top = cg.TASK_SEED_BASE + 100 * (cg.MAX_SEEDS - 1) + 99
    assert top < cg.LABEL_SEED_BASE and cg.LABEL_SEED_BASE + 100 * (cg.MAX_SEEDS - 1) + 1 < cg.EVALUATION_SEED
    with pytest.raises(ValueError, match="seed"):
        cg.train(cg.MAX_SEEDS, tmp_path, cg.Hyperparameters.quick(), "test")
    assert not any(tmp_path.iterdir())


def test_the_torch_cycle_lands_joint_1_like_the_env_with_corrections() -> None:
    import cycle_gradient
    import torch

    from underactuated2r.envs.cycle import Underactuated2RCycleEnv
    from underactuated2r.envs.underactuated2r import decode_observation

    env = Underactuated2RCycleEnv(**cycle_gradient.LOOP_ENV_KWARGS)
    cycle = cycle_gradient.TorchCycle(env)
    rng = np.random.default_rng(2)
    for _ in range(3):
        v = rng.normal(size=6)
        action = (0.3 * v / np.linalg.norm(v)).astype(np.float32)
        obs, _ = env.reset(seed=0, options={"initial_state": [0.3, 0.7, 0.0, 0.0], "target": [0.4, 0.8]})
        command = env.executor.command(obs, action)
        state, target = decode_observation(obs, env.plant.speed_scale)
        as_t = [torch.tensor(np.asarray(a, dtype=np.float64))[None] for a in (state, target, action)]
        end, planned, _ = cycle.run(*as_t, substeps=8, exact=True)
        np.testing.assert_allclose(end[0].numpy(), command.states[-1], rtol=0, atol=1e-9)
        np.testing.assert_allclose(planned[0].numpy(), command.torques, rtol=0, atol=1e-7)


def test_loop_features_ignore_theta1_and_are_linear_in_the_error() -> None:
    import torch
    from gymnasium import spaces

    from underactuated2r.envs.cycle import Underactuated2RCycleEnv
    from underactuated2r.evaluation.features import LoopFeatures, loop_features

    env = Underactuated2RCycleEnv(joint1_to_target=True)
    rows = []
    for theta1, e1 in ((0.0, 1e-4), (2.0, 1e-4), (2.0, -1e-4), (-3.0, 2e-4)):
        obs, _ = env.reset(seed=0, options={"initial_state": [theta1, 0.7, 0.0, 0.0], "target": [theta1 + e1, 0.7]})
        rows.append(loop_features(torch.tensor(obs[None]), gain=10.0)[0].double().numpy())
    np.testing.assert_allclose(rows[0], rows[1], atol=1e-6)  # theta1 does not enter
    np.testing.assert_allclose(rows[2][2], -rows[1][2], atol=1e-6)  # the error's sign carries through zero
    np.testing.assert_allclose(rows[3][2], 2 * rows[1][2], rtol=1e-3)
    np.testing.assert_allclose(rows[1][2], 10.0 * 1e-4, rtol=1e-3)
    with pytest.raises(ValueError, match="gain"):
        LoopFeatures(env.observation_space, gain=0.0)
    with pytest.raises(ValueError, match="observation_space"):
        LoopFeatures(spaces.Box(-1, 1, (3,)))
