"""The reference expert in the env: convergence, identification and safe failure."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import underactuated2r  # noqa: F401  (registers the env)
from underactuated2r import SteeringExpert
from underactuated2r.control.planner import PlannerConfig
from underactuated2r.evaluation import evaluate_policy
from underactuated2r.model import ArmParameters
from underactuated2r.tasks import Task, paper_cases


def test_paper_case_converges_in_env() -> None:
    result = evaluate_policy(lambda env: SteeringExpert.from_env(env), paper_cases()[:1])
    m = result.records[0].metrics
    assert m.success
    assert m.final_error <= 1e-4 and m.final_speed <= 1e-3
    assert m.convergence_time <= 2.0
    assert m.peak_torque <= 5.0


def test_mismatched_plant_converges_with_identification() -> None:
    plant = ArmParameters().scaled(m2=1.07, l1=0.94, lc2=1.06, I2=0.92)
    env_kwargs = {"params": plant}
    expert = SteeringExpert(params=ArmParameters(), horizon_steps=1000)
    result = evaluate_policy(expert, [Task((0.0, 0.5), (0.5, 0.8), "m")], env_kwargs=env_kwargs)
    assert result.records[0].metrics.success
    assert abs(expert.H_estimate / plant.H - 1.0) < 0.01


def test_solver_failure_brakes_and_never_raises() -> None:
    cfg = PlannerConfig(max_iterations=1, n_random=1)
    expert = SteeringExpert(params=ArmParameters(), library=None, planner_config=cfg)
    env = gym.make("Underactuated2R-v0")
    obs, _ = env.reset(options={"initial_state": [0.0, 0.5, 0.3, 0.0], "target": [1.0, 1.3]})
    expert.reset()
    for _ in range(60):
        action, _ = expert.predict(obs)
        assert np.all(np.isfinite(action)) and abs(float(action[0])) <= 1.0
        obs, *_ = env.step(action)
    env.close()
    assert expert.diagnostics["planner_failures"] >= 1
    assert "planner failed" in expert.diagnostics["last_fault"]
    assert abs(obs[4] * 10.0) < 0.3  # joint 1 braked from 0.3 rad/s


def test_hold_still_at_target() -> None:
    expert = SteeringExpert(params=ArmParameters())
    env = gym.make("Underactuated2R-v0")
    obs, _ = env.reset(options={"initial_state": [0.5, 0.8], "target": [0.5, 0.8]})
    action, _ = expert.predict(obs, episode_start=np.array([True]))
    env.close()
    assert float(action[0]) == 0.0 and expert.diagnostics["mode"] == "hold"


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"period": -1.0}, "period"), ({"eta": 1.5}, "eta"), ({"dt": 0.0}, "dt"), ({"torque_limit": 0.0}, "torque_limit")],
)
def test_bad_arguments_name_the_field(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(ValueError, match=field):
        SteeringExpert(library=None, **kwargs)


def test_bad_observation_shape() -> None:
    expert = SteeringExpert(library=None)
    with pytest.raises(ValueError, match="observation"):
        expert.predict(np.zeros(5))


def test_every_policy_of_the_package_satisfies_the_policy_protocol() -> None:
    from underactuated2r.control import PaperSchemeController
    from underactuated2r.control.base import Policy
    from underactuated2r.evaluation.agents import SB3Agent

    class PredictOnly:
        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            return np.zeros(1, dtype=np.float32), state

    class ResetOnly:
        def reset(self) -> None:
            return None

    assert isinstance(SteeringExpert(library=None), Policy)
    assert isinstance(PaperSchemeController(ArmParameters(), 0.01, 5.0), Policy)
    assert isinstance(SB3Agent(model=None), Policy)
    assert not isinstance(PredictOnly(), Policy)
    assert not isinstance(ResetOnly(), Policy)
