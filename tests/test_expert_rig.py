"""The expert on a rig's imperfections: loop delay it is told, unknown bearing friction, encoders."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import underactuated2r  # noqa: F401  (registers the env)
from underactuated2r import SteeringExpert
from underactuated2r.control.planner import PlannerConfig
from underactuated2r.envs.perturbations import ActionDelay, EncoderQuantization
from underactuated2r.evaluation import evaluate_policy, paper_cases, random_suite
from underactuated2r.model import ArmParameters
from underactuated2r.tasks import Task

NOMINAL = ArmParameters()


def run(env: gym.Env, expert: SteeringExpert, task, steps: int = 400) -> tuple[np.ndarray, dict]:
    obs, info = env.reset(seed=0, options=task.options())
    states = [info["state"]]
    for k in range(steps):
        action, _ = expert.predict(obs, episode_start=np.array([k == 0]))
        obs, _, _, _, info = env.step(action)
        states.append(info["state"])
    return np.array(states), info


def test_exact_state_passes_the_front_end_untouched() -> None:
    case = paper_cases()[0]
    trajectories = []
    for sensors in ("auto", "exact"):
        env = gym.make("Underactuated2R-v0")
        expert = SteeringExpert.from_env(env, sensors=sensors)
        states, _ = run(env, expert, case, 150)
        assert expert.front_end.in_use == "exact"
        trajectories.append(states)
    np.testing.assert_array_equal(trajectories[0], trajectories[1])


def test_a_delay_it_is_told_is_compensated() -> None:
    case = paper_cases()[1]
    errors = {}
    for told in (0, 3):
        env = ActionDelay(gym.make("Underactuated2R-v0"), 3)
        _, info = run(env, SteeringExpert.from_env(env, delay_steps=told, identify_delay=False), case, 300)
        errors[told] = float(np.max(np.abs(info["error"])))
    assert errors[3] < 1e-4
    assert errors[0] > 100 * errors[3]


def test_unknown_bearing_friction_is_identified_and_the_expert_converges() -> None:
    plant = {"b2": 1e-3, "coulomb2": 1e-3}
    default = evaluate_policy(
        lambda env: SteeringExpert.from_env(env, params=NOMINAL), random_suite(3, seed=77), env_kwargs=plant
    )
    assert default.summary["success_rate"] == 1.0
    experts: list[SteeringExpert] = []

    # The fit is checked on 1 s cycles: the time objective's shorter cycles carry less
    # friction evidence each (its Coulomb term comes out about a third low), which its
    # convergence above tolerates.
    def factory(env: gym.Env) -> SteeringExpert:
        experts.append(SteeringExpert.from_env(env, params=NOMINAL, objective="effort"))
        return experts[-1]

    result = evaluate_policy(factory, random_suite(3, seed=77), env_kwargs=plant)
    assert result.summary["success_rate"] == 1.0
    d = NOMINAL.coefficients()[2]
    identified = [e for e in experts if e.estimator.cycles > 0]
    assert identified, "no cycle fed the identification"
    for expert in identified:
        beta, gamma = expert.estimator.friction_estimate
        assert beta + gamma == pytest.approx((plant["b2"] + plant["coulomb2"]) / d, rel=0.3)
    blind = SteeringExpert.from_env(gym.make("Underactuated2R-v0", **plant), params=NOMINAL, identify_friction=False)
    run(gym.make("Underactuated2R-v0", **plant), blind, random_suite(1, seed=77)[0], 250)
    assert blind.estimator.friction_estimate == (0.0, 0.0)


@pytest.mark.parametrize("differenced", [True, False])
def test_an_encoder_is_recognised_and_the_paper_case_converges(differenced: bool) -> None:
    env = EncoderQuantization(gym.make("Underactuated2R-v0"), 4096, differenced_speeds=differenced)
    expert = SteeringExpert.from_env(env, params=NOMINAL)
    # The whole 10 s episode: with an encoder, correction cycles at the sensors' resolution go on for a while.
    _, info = run(env, expert, paper_cases()[1], 1000)
    assert expert.front_end.in_use == "encoder"
    if differenced:
        # The weak case (short of its goal in benchmarks/results/rig.md): close, and never left mid-maneuver.
        assert np.max(np.abs(info["error"])) < 0.02 and np.max(np.abs(info["state"][2:])) < 0.05
    else:
        assert info["is_success"]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"delay_steps": -1}, "delay_steps"),
        ({"delay_steps": 1.5}, "delay_steps"),
        ({"sensors": "kalman"}, "sensors"),
        ({"encoder_counts": 0}, "encoder_counts"),
        ({"identify_friction": "yes"}, "identify_friction"),
    ],
)
def test_bad_rig_settings_are_rejected(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        SteeringExpert(library=None, **kwargs)


def test_an_encoder_raises_the_period_floor_for_its_episode_only() -> None:
    env = EncoderQuantization(gym.make("Underactuated2R-v0"), 4096)
    expert = SteeringExpert.from_env(env, params=NOMINAL)
    floor = expert.planner.config.min_period
    assert floor < expert.period
    run(env, expert, paper_cases()[0], 150)
    assert expert.front_end.in_use == "encoder"
    assert expert.planner.config.min_period == expert.period
    expert.reset()
    assert expert.planner.config.min_period == floor
    exact = gym.make("Underactuated2R-v0")
    plain = SteeringExpert.from_env(exact, params=NOMINAL)
    run(exact, plain, paper_cases()[0], 150)
    assert plain.planner.config.min_period == floor


@pytest.mark.parametrize("counts", [4096, 1024])
@pytest.mark.parametrize("realtime", [False, True])
def test_the_first_cycle_with_an_encoder_is_planned_with_the_raised_floor(counts: int, realtime: bool) -> None:
    tasks = [*paper_cases(), *random_suite(2, seed=10000)]
    for task in tasks:
        periods = {}
        for encoder in (True, False):
            env = gym.make("Underactuated2R-v0")
            if encoder:
                env = EncoderQuantization(env, counts)
            expert = SteeringExpert.from_env(env, params=NOMINAL, realtime=realtime)
            obs, _ = env.reset(seed=0, options=task.options())
            action, _ = expert.predict(obs)
            # Recognised from the first reading, before the first plan is made.
            assert expert.front_end.in_use == ("encoder" if encoder else "exact"), task.name
            while not expert.diagnostics["cycles"]:
                obs, *_ = env.step(action)
                action, _ = expert.predict(obs)
            periods[encoder] = expert.diagnostics["cycles"][0]["period"]
            assert expert.planner.config.min_period == (expert.period if encoder else PlannerConfig().min_period)
        # The time objective's own choice on exact state is shorter: the floor is what made it period long.
        assert periods[False] < 1.0 <= periods[True], (task.name, periods)


def test_exact_angles_taken_for_an_encoder_at_rest_get_the_exact_floor_back_at_the_first_move() -> None:
    # (0, 0.071) lies on the 20 000-count grid (355 / 113 is pi to 3e-7): an encoder's reading, until it moves.
    env = gym.make("Underactuated2R-v0")
    expert = SteeringExpert.from_env(env, params=NOMINAL)
    floor = expert.planner.config.min_period
    start = Task((0.0, 0.071, 0.0, 0.0), paper_cases()[0].target, name="near_pi_fraction")
    obs, _ = env.reset(seed=0, options=start.options())
    action, _ = expert.predict(obs)
    assert expert.front_end.in_use == "encoder"
    assert expert.planner.config.min_period == expert.period
    for _ in range(20):
        obs, *_ = env.step(action)
        action, _ = expert.predict(obs)
    assert expert.front_end.in_use == "exact"
    assert expert.planner.config.min_period == floor
