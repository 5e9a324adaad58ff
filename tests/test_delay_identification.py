"""Loop-delay identification: the delay of a delayed plant is found, and nothing is found where there is none."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from drive_signals import plant_states, torque_sequence

import underactuated2r  # noqa: F401  (registers the env)
from underactuated2r import ENV_ID, SteeringExpert
from underactuated2r.control.delay_identification import DelayIdentifier
from underactuated2r.control.state_estimation import SensorFrontEnd
from underactuated2r.envs.perturbations import apply_perturbations
from underactuated2r.model import ArmParameters
from underactuated2r.tasks import paper_cases


def delayed_readings(torques: np.ndarray, *, action_delay: int = 0, observation_delay: int = 0, params=None):
    """The plant's states through a delayed drive or a late sensor, one reading per commanded torque."""
    history = plant_states(torques, params, action_delay=action_delay, observation_delay=observation_delay)
    if observation_delay:  # the reading at step k is the state at k - d; the first d readings repeat the start
        history = np.concatenate([np.repeat(history[:1], observation_delay, axis=0), history[:-observation_delay]])
    return history


def identify(readings: np.ndarray, torques: np.ndarray, **options) -> DelayIdentifier:
    identifier = DelayIdentifier(**options)
    for z, u in zip(readings[:-1], torques, strict=True):
        identifier.observe(z)
        identifier.commanded(float(u))
    identifier.observe(readings[-1])
    return identifier


@pytest.mark.parametrize("delay", [0, 1, 3, 5])
def test_the_delay_of_a_delayed_drive_is_found_and_settles(delay: int) -> None:
    torques = torque_sequence(100, seed=delay)
    identifier = identify(delayed_readings(torques, action_delay=delay), torques)
    assert identifier.delay_steps == delay
    assert identifier.settled
    assert int(np.argmin(identifier.costs)) == delay


def test_a_late_sensor_is_the_same_loop_delay_as_a_late_drive() -> None:
    torques = torque_sequence(100, seed=7)
    identifier = identify(delayed_readings(torques, observation_delay=4), torques)
    assert identifier.delay_steps == 4


def test_a_mismatched_model_without_delay_keeps_zero() -> None:
    torques = torque_sequence(300, seed=3)
    plant = ArmParameters().scaled(m2=1.25, l1=0.9)
    identifier = identify(delayed_readings(torques, params=plant), torques)
    assert identifier.delay_steps == 0
    assert identifier.costs[0] > 0.0  # the model does err; the ratio test is what keeps the estimate


def test_an_actuator_lag_is_no_whole_step_delay_and_keeps_zero() -> None:
    torques = torque_sequence(300, seed=4)
    identifier = identify(plant_states(torques, time_constant=0.03), torques)
    assert identifier.delay_steps == 0
    assert int(np.argmin(identifier.costs)) > 0  # a delay does explain a lag better than none, but not decisively


def test_no_torque_is_no_evidence_and_keeps_the_told_delay() -> None:
    torques = np.zeros(60)
    identifier = identify(delayed_readings(torques, action_delay=2), torques, initial_delay_steps=3)
    assert identifier.windows == 0
    assert identifier.delay_steps == 3


def test_lost_readings_are_skipped() -> None:
    torques = torque_sequence(120, seed=11)
    readings = list(delayed_readings(torques, action_delay=2))
    for k in range(0, len(readings), 7):
        readings[k] = None
    identifier = DelayIdentifier()
    for z, u in zip(readings[:-1], torques, strict=True):
        identifier.observe(z)
        identifier.commanded(float(u))
    assert identifier.delay_steps == 2


@pytest.mark.parametrize(
    ("options", "field"),
    [
        ({"max_delay_steps": -1}, "max_delay_steps"),
        ({"initial_delay_steps": 11}, "delay_steps"),
        ({"switch_ratio": 1.5}, "switch_ratio"),
        ({"settle_ratio": 0.5}, "settle_ratio"),
        ({"decisive_ratio": 1.0}, "decisive_ratio"),
        ({"window_steps": 0}, "window_steps"),
    ],
)
def test_bad_options_name_the_field(options: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        DelayIdentifier(**options)


def test_the_front_end_predicts_as_if_told_once_it_has_identified() -> None:
    torques = torque_sequence(100, seed=5)
    readings = delayed_readings(torques, action_delay=3)
    identifying = SensorFrontEnd(mode="exact", identify_delay=True)
    told = SensorFrontEnd(mode="exact", delay_steps=3)
    switched_at = None
    for k, (z, u) in enumerate(zip(readings[:-1], torques, strict=True)):
        a, b = identifying.observe(z), told.observe(z)
        if switched_at is None and identifying.delay_steps == 3:
            switched_at = k
        if switched_at is not None:
            np.testing.assert_array_equal(a, b)
        identifying.commanded(float(u))
        told.commanded(float(u))
    assert switched_at is not None and switched_at < 50
    identifying.reset()
    assert identifying.delay_steps == 0  # a new episode starts from the delay given


def test_bad_front_end_delay_options_name_the_field() -> None:
    with pytest.raises(ValueError, match="identify_delay"):
        SensorFrontEnd(identify_delay="yes")
    with pytest.raises(ValueError, match="max_delay_steps"):
        SensorFrontEnd(identify_delay=True, delay_steps=5, max_delay_steps=2)


def test_the_expert_converges_through_a_delay_it_was_not_told() -> None:
    task = paper_cases()[2]

    def final_error(identify_delay: bool) -> float:
        env = apply_perturbations(gym.make(ENV_ID), action_delay=3)
        expert = SteeringExpert.from_env(env, identify_delay=identify_delay)
        obs, info = env.reset(seed=10_000, options=task.options())
        expert.reset()
        for _ in range(1000):
            action, _ = expert.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        env.close()
        assert expert.delay_steps == (3 if identify_delay else 0)
        return float(np.max(np.abs(info["error"])))

    assert final_error(True) < 1e-3
    assert final_error(False) > 1e-2
