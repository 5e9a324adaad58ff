"""Actuator lag: the discrete lag against its continuous law, its inverse on the lagging env, its identification, the expert."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from drive_signals import plant_states, torque_sequence

import underactuated2r  # noqa: F401  (registers the env)
from underactuated2r import ENV_ID, SteeringExpert
from underactuated2r.control.actuator_lag import LagCompensator, LagIdentifier, lag_responsiveness
from underactuated2r.control.delay_identification import DelayIdentifier
from underactuated2r.envs.perturbations import apply_perturbations
from underactuated2r.model import ArmParameters
from underactuated2r.tasks import paper_cases


def run_plant(commands: np.ndarray, *, time_constant: float | None = None, action_delay: int = 0,
              params: ArmParameters | None = None) -> np.ndarray:  # fmt: skip
    """The plant's states (one per command, and the first) behind a lagging and delayed drive."""
    return plant_states(commands, params, time_constant=time_constant, action_delay=action_delay)


def test_the_discrete_lag_samples_the_continuous_step_response() -> None:
    # A unit step through tau dy/dt = u - y is y(t) = 1 - exp(-t / tau); at the control rate with
    # the setpoint held over each step, the sampled lag must reach exactly that.
    tau, dt = 0.03, 0.01
    compensator = LagCompensator(tau, dt, torque_limit=10.0)
    applied = [compensator.commanded(1.0) for _ in range(20)]
    t = dt * np.arange(1, 21)
    np.testing.assert_allclose(applied, 1.0 - np.exp(-t / tau), rtol=1e-12)
    assert lag_responsiveness(0.0, dt) == 1.0


def test_the_inverse_makes_the_lagging_drive_apply_the_torques_wanted() -> None:
    wanted = torque_sequence(150, seed=1)
    compensator = LagCompensator(0.03, 0.01, torque_limit=5.0)
    commands = []
    for u in wanted:
        command = float(np.float32(compensator.command(float(u)) / 5.0)) * 5.0
        compensator.commanded(command)
        commands.append(command)
    lagged = run_plant(np.asarray(commands), time_constant=0.03)
    direct = run_plant(wanted)
    uncompensated = run_plant(wanted, time_constant=0.03)
    # float32 actions on both sides: the states agree to the rounding of the torque, not bit for bit.
    np.testing.assert_allclose(lagged, direct, atol=1e-5)
    assert np.max(np.abs(uncompensated - direct)) > 1e-2


def test_a_saturated_inverse_still_knows_the_torque_applied() -> None:
    compensator = LagCompensator(0.1, 0.01, torque_limit=5.0)
    commands = [compensator.command(4.0)]  # a step the lag could only follow with a 40 N m command
    assert commands[0] == 5.0
    applied = compensator.commanded(commands[0])
    assert applied == pytest.approx(5.0 * lag_responsiveness(0.1, 0.01), rel=1e-12)


def identify(readings: np.ndarray, commands: np.ndarray, delay_steps: int = 0, **options) -> LagIdentifier:
    identifier = LagIdentifier(**options)
    for z, u in zip(readings[:-1], commands, strict=True):
        identifier.observe(z, delay_steps)
        identifier.commanded(float(np.float32(u / 5.0)) * 5.0)
    identifier.observe(readings[-1], delay_steps)
    return identifier


@pytest.mark.parametrize(("time_constant", "delay"), [(0.01, 0), (0.03, 0), (0.1, 0), (0.03, 2)])
def test_the_lag_of_a_lagging_drive_is_found(time_constant: float, delay: int) -> None:
    commands = torque_sequence(150, seed=7)
    readings = run_plant(commands, time_constant=time_constant, action_delay=delay)
    identifier = identify(readings, commands, delay)
    assert identifier.time_constant == time_constant
    others = np.delete(identifier.costs, identifier.index)
    assert identifier.costs[identifier.index] < 0.25 * others.min()


def test_no_lag_and_a_mismatched_model_keep_zero() -> None:
    commands = torque_sequence(300, seed=3)
    assert identify(run_plant(commands), commands).time_constant == 0.0
    heavier = ArmParameters().scaled(m2=1.25)
    identifier = identify(run_plant(commands, params=heavier), commands)
    assert identifier.windows >= identifier.min_windows
    assert identifier.time_constant == 0.0


def test_an_unknown_delay_is_not_taken_for_a_lag() -> None:
    # Replayed without its delay, a 3-step delay looks like a lag; beside a DelayIdentifier, whose
    # whole-step candidates explain it exactly, the lag must stay at zero, and it must still be found
    # when there is a lag and no delay.
    commands = torque_sequence(150, seed=11)
    for plant, expected in ((dict(action_delay=3), 0.0), (dict(time_constant=0.03), 0.03)):
        readings = run_plant(commands, **plant)
        delays, lag = DelayIdentifier(), LagIdentifier()
        alone = identify(readings, commands)
        for z, u in zip(readings[:-1], commands, strict=True):
            delays.observe(z)
            rival = float(np.min(delays.costs)) / delays.windows if delays.windows else None
            lag.observe(z, 0, rival)
            sent = float(np.float32(u / 5.0)) * 5.0
            delays.commanded(sent)
            lag.commanded(sent)
        assert lag.time_constant == expected
        if "action_delay" in plant:
            assert alone.time_constant > 0.0  # without the rival the delay is mistaken for a lag


def test_the_replay_settles_and_stops() -> None:
    commands = torque_sequence(400, seed=5)
    identifier = identify(run_plant(commands, time_constant=0.02), commands, settle_windows=50)
    assert identifier.settled and identifier.windows == 50
    assert identifier.time_constant == 0.02


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: LagIdentifier(time_constants=(0.01, 0.02)), "time_constants"),
        (lambda: LagIdentifier(initial_time_constant=0.011), "initial_time_constant"),
        (lambda: LagIdentifier(settle_windows=5, min_windows=10), "settle_windows"),
        (lambda: LagIdentifier().observe(np.zeros(4), delay_steps=11), "delay_steps"),
        (lambda: LagCompensator(-0.01), "time_constant"),
        (lambda: SteeringExpert(actuator_time_constant=-1.0), "actuator_time_constant"),
        (lambda: SteeringExpert(identify_lag="yes"), "identify_lag"),
    ],
)
def test_bad_lag_options_name_the_field(make, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        make()


def run_expert(expert: SteeringExpert, env: gym.Env, task) -> tuple[np.ndarray, dict]:
    obs, info = env.reset(seed=10_000, options=task.options())
    expert.reset()
    states = [env.unwrapped.state.copy()]
    for _ in range(1000):
        action, _ = expert.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        states.append(env.unwrapped.state.copy())
        if terminated or truncated:
            break
    env.close()
    return np.asarray(states), info


def test_a_told_lag_gives_the_lag_free_trajectory() -> None:
    # With the lag told the expert plans with the period floor a lag needs; the same floor on a
    # lag-free drive must give the same motion, since the inverse makes the drive apply the plan.
    task = paper_cases()[0]
    lagging = apply_perturbations(gym.make(ENV_ID), time_constant=0.03)
    told = SteeringExpert.from_env(lagging, actuator_time_constant=0.03, identify_lag=False)
    with_lag, info = run_expert(told, lagging, task)
    free = gym.make(ENV_ID)
    without_lag, _ = run_expert(SteeringExpert.from_env(free, min_period=1.0, identify_lag=False), free, task)
    np.testing.assert_allclose(with_lag, without_lag, atol=1e-5)
    assert np.max(np.abs(info["error"])) < 1e-4


def test_the_expert_converges_through_a_lag_it_was_not_told() -> None:
    task = paper_cases()[2]

    def final_error(identify_lag: bool) -> float:
        env = apply_perturbations(gym.make(ENV_ID), time_constant=0.03)
        expert = SteeringExpert.from_env(env, identify_lag=identify_lag)
        _, info = run_expert(expert, env, task)
        assert expert.lag_compensator.time_constant == (0.03 if identify_lag else 0.0)
        return float(np.max(np.abs(info["error"])))

    assert final_error(True) < 1e-3
    assert final_error(False) > 1e-2
