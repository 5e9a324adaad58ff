"""The perturbation wrappers: off by default, seeded, visible in info, and doing what they say."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import underactuated2r  # noqa: F401  (registers the env)
from underactuated2r import model
from underactuated2r.envs.perturbations import (
    ActionDelay,
    ActionNoise,
    ActuatorLag,
    Disturbance,
    DomainRandomization,
    EncoderQuantization,
    ObservationDelay,
    ObservationNoise,
    apply_perturbations,
    realistic_rig,
)
from underactuated2r.model import ArmParameters

TASK = {"initial_state": [0.0, 1.1], "target": [0.5, 0.8]}


def make(**kwargs: float) -> gym.Env:
    return gym.make("Underactuated2R-v0", **kwargs)


def actions(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (n, 1)).astype(np.float32)


def run(env: gym.Env, acts: np.ndarray, seed: int = 0, options: dict | None = None):
    obs, info = env.reset(seed=seed, options=TASK if options is None else options)
    observations, infos = [obs], [info]
    for a in acts:
        obs, _, _, _, info = env.step(a)
        observations.append(obs)
        infos.append(info)
    return np.asarray(observations), infos


def states(infos: list[dict]) -> np.ndarray:
    return np.asarray([i["state"] for i in infos])


ZERO_WRAPPERS = [
    lambda e: ObservationNoise(e, 0.0, 0.0),
    lambda e: ActionNoise(e, 0.0),
    lambda e: ActuatorLag(e, responsiveness=1.0),
    lambda e: ActuatorLag(e, time_constant=0.0),
    lambda e: ActionDelay(e, 0),
    lambda e: ObservationDelay(e, 0),
    lambda e: Disturbance(e, joint=2, magnitude=0.0),
    lambda e: DomainRandomization(e, scales={"m2": 1.0}),
]


def test_nothing_asked_for_returns_the_env_itself() -> None:
    env = make()
    assert apply_perturbations(env) is env


@pytest.mark.parametrize("wrap", ZERO_WRAPPERS)
def test_a_zero_perturbation_changes_nothing(wrap) -> None:
    acts = actions(150)
    obs_ref, info_ref = run(make(), acts)
    obs, info = run(wrap(make()), acts)
    np.testing.assert_array_equal(states(info), states(info_ref))
    # ObservationNoise re-encodes cos/sin through atan2: equal to float32 rounding.
    np.testing.assert_allclose(obs, obs_ref, atol=2e-7)
    assert "perturbation" in info[-1] and "perturbation" in info[0]


def full_stack(env: gym.Env) -> gym.Env:
    return apply_perturbations(
        env,
        scales={"m2": (0.8, 1.2), "I2": (0.9, 1.1)},
        values={"b2": (0.0, 1e-3)},
        angle_sigma=1e-3,
        speed_sigma=1e-2,
        torque_sigma=0.05,
        time_constant=0.02,
        action_delay=2,
        observation_delay=1,
        disturbance={"joint": 2, "magnitude": (-0.05, 0.05), "start": (0.1, 0.5), "kind": "impulse"},
    )


def test_the_full_stack_is_deterministic_under_a_seed_and_reports_every_key() -> None:
    acts = actions(120)
    obs_a, info_a = run(full_stack(make()), acts, seed=7)
    obs_b, info_b = run(full_stack(make()), acts, seed=7)
    _, info_c = run(full_stack(make()), acts, seed=8)
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(states(info_a), states(info_b))
    assert not np.array_equal(states(info_a), states(info_c))
    keys = set(info_a[-1]["perturbation"])
    assert keys == {
        "domain_randomization",
        "disturbance",
        "actuator_lag",
        "action_noise",
        "action_delay",
        "observation_noise",
        "observation_delay",
    }
    assert np.all(np.isfinite(states(info_a)))


def test_a_perturbation_does_not_shift_the_envs_own_task_draws() -> None:
    plain, perturbed = make(), full_stack(make())
    for seed in (0, 1, 2):
        _, info_plain = plain.reset(seed=seed)
        _, info_pert = perturbed.reset(seed=seed)
        np.testing.assert_array_equal(info_plain["target"], info_pert["target"])
        np.testing.assert_array_equal(info_plain["state"], info_pert["state"])


def test_unseeded_resets_continue_the_stream_of_the_first_seed() -> None:
    a, b = ActionNoise(make(), 0.2), ActionNoise(make(), 0.2)
    for env in (a, b):
        env.reset(seed=3, options=TASK)
    noise = []
    for env in (a, b):
        env.reset(options=TASK)  # no seed: continues, like the env's own generator
        noise.append([env.step(np.zeros(1, np.float32))[4]["perturbation"]["action_noise"]["torque_noise"]])
    assert noise[0] == noise[1]


def test_observation_noise_has_the_stated_sigma_and_consistent_errors() -> None:
    sigma_angle, sigma_speed = 0.01, 0.1
    env = ObservationNoise(make(), sigma_angle, sigma_speed)
    obs, infos = run(env, np.zeros((2000, 1), np.float32), seed=1)
    x, target = states(infos), np.asarray(TASK["target"])
    measured = np.arctan2(obs[:, [1, 3]], obs[:, [0, 2]])
    angle_error = (measured - x[:, :2] + np.pi) % (2 * np.pi) - np.pi
    speed_error = obs[:, 4:6] * 10.0 - x[:, 2:]
    assert np.std(angle_error) == pytest.approx(sigma_angle, rel=0.05)
    assert np.std(speed_error) == pytest.approx(sigma_speed, rel=0.05)
    # The observed errors are those of the noisy angles, as one encoder reading would give.
    wrapped = (target - measured + np.pi) % (2 * np.pi) - np.pi
    np.testing.assert_allclose(obs[:, 10:] * np.pi, wrapped, atol=1e-5)
    reported = np.asarray([i["perturbation"]["observation_noise"]["angle_noise"] for i in infos])
    np.testing.assert_allclose(angle_error, reported, atol=1e-5)


def test_observation_noise_on_the_goal_env_corrupts_observation_and_achieved_goal_alike() -> None:
    sigma_angle, sigma_speed = 0.02, 0.2
    env = ObservationNoise(gym.make("Underactuated2RGoal-v0"), sigma_angle, sigma_speed)
    obs, info = env.reset(seed=4, options=TASK)
    angle_errors, speed_errors, reported = [], [], []
    for _ in range(1500):
        assert env.observation_space.contains(obs)
        np.testing.assert_array_equal(obs["observation"], obs["achieved_goal"])
        target = np.asarray(TASK["target"])
        np.testing.assert_allclose(obs["desired_goal"][:4], np.ravel([np.cos(target), np.sin(target)], "F"), atol=1e-6)
        x = info["state"]
        measured = np.arctan2(obs["observation"][[1, 3]], obs["observation"][[0, 2]])
        angle_errors.append((measured - x[:2] + np.pi) % (2 * np.pi) - np.pi)
        speed_errors.append(obs["observation"][4:6] * 10.0 - x[2:])
        reported.append(info["perturbation"]["observation_noise"]["angle_noise"])
        obs, _, _, _, info = env.step(np.zeros(1, np.float32))
    assert np.std(angle_errors) == pytest.approx(sigma_angle, rel=0.06)
    assert np.std(speed_errors) == pytest.approx(sigma_speed, rel=0.06)
    np.testing.assert_allclose(angle_errors, reported, atol=1e-5)


def test_observation_noise_keeps_speeds_inside_the_observation_space() -> None:
    env = ObservationNoise(make(), 0.0, 1e4)
    obs, _ = run(env, np.zeros((50, 1), np.float32))
    assert np.all(np.abs(obs[:, 4:6]) <= 10.0)


def test_action_noise_has_the_stated_sigma_in_newton_metres() -> None:
    env = ActionNoise(make(), torque_sigma=0.1)
    _, infos = run(env, np.zeros((3000, 1), np.float32), seed=2)
    applied = np.asarray([i["torque"] for i in infos[1:]])
    assert np.std(applied) == pytest.approx(0.1, rel=0.05)
    reported = np.asarray([i["perturbation"]["action_noise"]["torque_noise"] for i in infos[1:]])
    np.testing.assert_allclose(applied, reported, atol=1e-6)


def test_actuator_lag_is_a_first_order_step_response() -> None:
    tc = 0.05
    env = ActuatorLag(make(), time_constant=tc)
    _, infos = run(env, np.full((30, 1), 0.5, np.float32))
    applied = np.asarray([i["torque"] for i in infos[1:]]) / 5.0
    k = np.arange(1, 31)
    np.testing.assert_allclose(applied, 0.5 * (1 - np.exp(-k * 0.01 / tc)), rtol=1e-6)


def test_actuator_lag_saturates_the_command_and_flags_it() -> None:
    env = ActuatorLag(make(), responsiveness=0.5)
    env.reset(seed=0, options=TASK)
    info = env.step(np.array([3.0], np.float32))[4]
    assert info["action_clipped"] and info["perturbation"]["actuator_lag"]["applied_action"] == 0.5


@pytest.mark.parametrize("k", [1, 3, 5])
def test_action_delay_applies_the_command_of_k_steps_ago(k: int) -> None:
    acts = actions(40)
    _, infos = run(ActionDelay(make(), k), acts)
    applied = np.asarray([i["torque"] for i in infos[1:]]) / 5.0
    expected = np.concatenate([np.zeros(k), acts[:-k, 0]])
    np.testing.assert_allclose(applied, expected, rtol=1e-6)


@pytest.mark.parametrize("k", [1, 4])
def test_observation_delay_shows_the_observation_of_k_steps_ago(k: int) -> None:
    acts = actions(40)
    obs_ref, info_ref = run(make(), acts)
    obs, info = run(ObservationDelay(make(), k), acts)
    np.testing.assert_array_equal(states(info), states(info_ref))  # the plant is untouched
    np.testing.assert_array_equal(obs[k:], obs_ref[:-k])
    np.testing.assert_array_equal(obs[:k], np.repeat(obs_ref[:1], k, axis=0))


def momentum(infos: list[dict]) -> np.ndarray:
    return np.asarray(model.angular_momentum(ArmParameters(), states(infos)))


def test_a_step_torque_on_the_passive_joint_is_internal_and_moves_the_arm() -> None:
    zero = np.zeros((100, 1), np.float32)
    _, plain = run(make(), zero)
    _, pushed = run(Disturbance(make(), joint=2, magnitude=0.05, start=0.2, duration=0.3), zero)
    # A torque between the links leaves the angular momentum about the base at its initial zero.
    np.testing.assert_allclose(momentum(pushed), 0.0, atol=1e-9)
    assert np.max(np.abs(states(pushed)[:, 3])) > 0.5
    np.testing.assert_array_equal(states(plain)[:, 3], 0.0)
    torque = np.asarray([i["perturbation"]["disturbance"]["torque"] for i in pushed[1:]])
    assert np.count_nonzero(torque) == 30 and np.flatnonzero(torque)[0] == 20


def test_an_impulse_on_joint_1_gives_exactly_its_angular_momentum() -> None:
    _, infos = run(
        Disturbance(make(), joint=1, magnitude=0.02, start=0.1, kind="impulse"), np.zeros((50, 1), np.float32)
    )
    L = momentum(infos)
    np.testing.assert_allclose(L[:10], 0.0, atol=1e-12)
    np.testing.assert_allclose(L[11:], 0.02, rtol=1e-7)
    assert infos[-1]["torque"] == 0.0  # the actuator's torque is reported apart from the disturbance


def test_a_disturbance_never_leaks_into_an_unwrapped_step() -> None:
    env = Disturbance(make(), joint=1, magnitude=1.0)
    env.reset(seed=0, options=TASK)
    env.step(np.zeros(1, np.float32))
    assert env.unwrapped.external_torque == (0.0, 0.0)


def test_domain_randomization_draws_in_range_per_episode() -> None:
    env = DomainRandomization(make(), scales={"m2": (0.75, 1.25), "l1": 0.9}, values={"coulomb2": (0.0, 0.01)})
    nominal = ArmParameters()
    draws = []
    for episode in range(20):
        _, info = env.reset(seed=100 if episode == 0 else None, options=TASK)
        p = env.unwrapped.params
        assert 0.75 * nominal.m2 <= p.m2 <= 1.25 * nominal.m2
        assert p.l1 == pytest.approx(0.9 * nominal.l1) and 0.0 <= p.coulomb2 <= 0.01
        assert info["perturbation"]["domain_randomization"]["H"] == pytest.approx(p.H)
        draws.append(p.m2)
    assert len(set(draws)) == 20
    again = DomainRandomization(make(), scales={"m2": (0.75, 1.25), "l1": 0.9}, values={"coulomb2": (0.0, 0.01)})
    again.reset(seed=100, options=TASK)
    assert again.unwrapped.params.m2 == draws[0]


def test_domain_randomization_changes_the_dynamics_like_env_kwargs() -> None:
    acts = actions(100)
    _, ref = run(make(m2=0.6, b2=0.002), acts)
    _, got = run(DomainRandomization(make(), scales={"m2": 1.2}, values={"b2": 0.002}), acts)
    np.testing.assert_allclose(states(got), states(ref), rtol=1e-12, atol=1e-12)


def test_set_params_and_external_torque_on_the_env() -> None:
    env = make().unwrapped
    env.set_params(ArmParameters(m2=0.7))
    assert env.params.m2 == 0.7 and env._coefficients[1] == pytest.approx(0.7 * 0.3 * 0.15)
    with pytest.raises(ValueError, match="params must be an ArmParameters"):
        env.set_params({"m2": 0.7})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"external torque joint2 \(N m\) must be a finite number, got nan"):
        env.set_external_torque(0.0, math.nan)
    env.set_external_torque(0.0, 0.0)
    assert env._external_torque is None  # back on the default, fastest path


def test_generalised_step_reduces_to_step_and_matches_the_mass_matrix() -> None:
    p = ArmParameters(b1=0.01, b2=0.003, coulomb2=0.002)
    x = np.array([0.3, 0.9, 1.5, -2.0])
    np.testing.assert_array_equal(model.step_generalized(p, x, 0.7, 0.0, 0.01), model.step(p, x, 0.7, 0.01))
    tau = np.array([0.4, -0.2])
    expected = np.linalg.solve(model.mass_matrix(p, x[1]), tau - model.bias_forces(p, x))
    np.testing.assert_allclose(model.generalized_accelerations(p, x, *tau), expected, rtol=1e-12)


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda e: ObservationNoise(e, -1.0), "angle_sigma"),
        (lambda e: ObservationNoise(e, 0.0, math.inf), "speed_sigma"),
        (lambda e: ActionNoise(e, math.nan), "torque_sigma"),
        (lambda e: ActuatorLag(e), "exactly one of time_constant"),
        (lambda e: ActuatorLag(e, responsiveness=1.5), "responsiveness"),
        (lambda e: ActionDelay(e, 1.5), "action delay steps"),
        (lambda e: ObservationDelay(e, -1), "observation delay steps"),
        (lambda e: Disturbance(e, joint=3), "joint must be 1 or 2"),
        (lambda e: Disturbance(e, kind="ramp"), "kind must be"),
        (lambda e: Disturbance(e, start=-1.0), "start"),
        (lambda e: DomainRandomization(e, scales={"mass": 1.1}), "unknown field 'mass'"),
        (lambda e: DomainRandomization(e, scales={"m2": (1.2, 0.8)}), "low <= high"),
        (lambda e: DomainRandomization(e, scales={"lc2": (1.0, 3.0)}), "not a valid arm"),
        (
            lambda e: ObservationNoise(gym.wrappers.FlattenObservation(gym.make("Underactuated2RGoal-v0"))),
            "Box observation",
        ),
    ],
)
def test_bad_wrapper_arguments_name_the_problem(build, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        build(make())


@pytest.mark.parametrize(
    "wrap", [lambda e: ActionNoise(e, 0.1), lambda e: ActionDelay(e, 3), lambda e: ActuatorLag(e, responsiveness=0.5)]
)
def test_action_wrappers_reject_bad_actions_at_once(wrap) -> None:
    env = wrap(make())
    env.reset(seed=0, options=TASK)
    for bad, message in ((np.array([math.nan]), "finite"), (np.zeros(2), "shape")):
        with pytest.raises(ValueError, match=message):
            env.step(bad)


# ----------------------------------------------------------------------------- encoder


def decoded_angles(obs: np.ndarray) -> np.ndarray:
    x = np.asarray(obs, dtype=np.float64)  # float32 arctan2 and unwrap would lose 1e-6 rad
    return np.stack([np.arctan2(x[:, 1], x[:, 0]), np.arctan2(x[:, 3], x[:, 2])], axis=1)


def test_encoder_reads_whole_counts_by_the_floor_rule() -> None:
    # 8 counts: q = pi / 4. theta1 = 0.9 is 1.15 counts, read as 1 count; theta2 = -0.1 is -0.13 counts,
    # read as -1 count (floor, not truncation towards zero).
    env = EncoderQuantization(make(), counts=8)
    obs, info = env.reset(seed=0, options={"initial_state": [0.9, -0.1], "target": [0.5, 0.8]})
    q = math.pi / 4
    read = info["perturbation"]["encoder"]
    assert read["counts"].tolist() == [1, -1]
    np.testing.assert_allclose(read["angles"], [q, -q], rtol=1e-15)
    np.testing.assert_allclose(obs[:4], [math.cos(q), math.sin(q), math.cos(-q), math.sin(-q)], atol=1e-7)
    np.testing.assert_allclose(obs[10:] * math.pi, [0.5 - q, 0.8 + q], atol=1e-6)  # errors from the read angles
    np.testing.assert_array_equal(info["state"][:2], [0.9, -0.1])  # the plant is untouched


def test_encoder_reading_is_the_last_count_edge_below_the_angle() -> None:
    counts = 4096
    q = 2 * math.pi / counts
    env = EncoderQuantization(make(), counts=counts)
    observations, infos = run(env, actions(200, seed=3))
    for obs, info in zip(observations, infos, strict=True):
        for j in range(2):
            theta = float(info["state"][j])
            n = math.floor(theta / q)  # the hand rule, independently of the wrapper's arithmetic
            assert info["perturbation"]["encoder"]["counts"][j] == n
            assert n * q <= theta < (n + 1) * q
            error = (info["target"][j] - n * q + math.pi) % (2 * math.pi) - math.pi
            assert obs[10 + j] * math.pi == pytest.approx(error, abs=1e-6)
        np.testing.assert_allclose(
            np.arctan2(obs[[1, 3]], obs[[0, 2]]), wrap_angles(info["perturbation"]["encoder"]["angles"]), atol=1e-6
        )


def wrap_angles(x: np.ndarray) -> np.ndarray:
    return (x + np.pi) % (2 * np.pi) - np.pi


def test_encoder_differenced_speeds_are_the_difference_of_the_reported_angles() -> None:
    env = EncoderQuantization(make(), counts=1024, differenced_speeds=True)
    observations, infos = run(env, actions(300, seed=4))
    angles = np.unwrap(decoded_angles(observations), axis=0)
    expected = np.diff(angles, axis=0) / env.unwrapped.dt
    speeds = observations[:, 4:6] * env.unwrapped.speed_scale
    np.testing.assert_array_equal(speeds[0], [0.0, 0.0])  # no earlier reading at reset
    np.testing.assert_allclose(speeds[1:], expected, atol=1e-4)  # float32 angles and speeds
    q_over_dt = 2 * math.pi / 1024 / env.unwrapped.dt
    np.testing.assert_allclose(speeds / q_over_dt, np.round(speeds / q_over_dt), atol=1e-4)  # whole counts per step
    true_speeds = states(infos)[1:, 2:]
    assert np.max(np.abs(speeds[1:] - true_speeds)) > 0.5 * q_over_dt  # they are not the plant's


def test_encoder_true_speeds_are_the_plants() -> None:
    acts = actions(100, seed=5)
    obs, infos = run(EncoderQuantization(make(), counts=4096, differenced_speeds=False), acts)
    obs_ref, _ = run(make(), acts)
    np.testing.assert_array_equal(obs[:, 4:6], obs_ref[:, 4:6])
    np.testing.assert_allclose(obs[:, 4:6] * 10.0, states(infos)[:, 2:], rtol=1e-6, atol=1e-6)


def test_encoder_is_reproducible_and_stacks_in_the_loop_order() -> None:
    def stack() -> gym.Env:
        return apply_perturbations(make(), encoder_counts=2048, angle_sigma=1e-3, observation_delay=1, action_delay=1)

    env = stack()
    assert [type(w).__name__ for w in (env, env.env, env.env.env, env.env.env.env)] == [
        "ObservationDelay",
        "ObservationNoise",
        "EncoderQuantization",
        "ActionDelay",
    ]
    acts = actions(80, seed=6)
    obs_a, info_a = run(stack(), acts, seed=11)
    obs_b, _ = run(stack(), acts, seed=11)
    np.testing.assert_array_equal(obs_a, obs_b)
    assert {"encoder", "observation_noise", "observation_delay", "action_delay"} <= set(info_a[-1]["perturbation"])
    # A very fine encoder with true speeds is no perturbation at all.
    obs_fine, _ = run(EncoderQuantization(make(), counts=10**9, differenced_speeds=False), acts)
    obs_ref, _ = run(make(), acts)
    np.testing.assert_allclose(obs_fine, obs_ref, atol=2e-7)


def test_encoder_on_the_goal_env_reads_observation_and_achieved_goal_alike() -> None:
    acts = actions(60, seed=7)
    box_obs, _ = run(EncoderQuantization(make(), counts=512), acts)
    goal = EncoderQuantization(gym.make("Underactuated2RGoal-v0"), counts=512)
    obs, _ = goal.reset(seed=0, options=TASK)
    for a in acts:
        obs, _, _, _, _ = goal.step(a)
    np.testing.assert_array_equal(obs["observation"], obs["achieved_goal"])
    np.testing.assert_allclose(obs["observation"], box_obs[-1][:6], atol=1e-7)


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda e: EncoderQuantization(e, counts=3), "encoder counts"),
        (lambda e: EncoderQuantization(e, counts=4096.0), "encoder counts"),
        (lambda e: EncoderQuantization(e, counts=-4096), "encoder counts"),
        (lambda e: EncoderQuantization(e, differenced_speeds="tachometer"), "differenced_speeds"),
        (lambda e: EncoderQuantization(ObservationNoise(e, 0.01)), "below ObservationNoise"),
        (lambda e: EncoderQuantization(ObservationDelay(e, 1)), "below ObservationDelay"),
        (lambda e: apply_perturbations(e, encoder_counts=-1), "encoder_counts"),
        (lambda e: apply_perturbations(e, encoder_counts=1.5), "encoder_counts"),
        (lambda e: apply_perturbations(e, encoder_counts=4.5), "encoder_counts"),
        (
            lambda e: EncoderQuantization(gym.wrappers.FlattenObservation(gym.make("Underactuated2RGoal-v0"))),
            "Box observation",
        ),
    ],
)
def test_bad_encoder_arguments_name_the_field(build, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        build(make())


def test_realistic_rig_is_the_arm_it_describes_and_reproducible() -> None:
    def rollout(seed: int) -> tuple[np.ndarray, list[dict]]:
        env = realistic_rig(make(), torque_sigma=0.05)
        obs, info = env.reset(seed=seed)
        observations, infos = [obs], [info]
        for k in range(12):
            obs, *_, info = env.step(np.array([0.8 if k == 0 else 0.0], dtype=np.float32))
            observations.append(obs)
            infos.append(info)
        return np.array(observations), infos

    first, infos = rollout(5)
    again, _ = rollout(5)
    np.testing.assert_array_equal(first, again)
    plant = ArmParameters()
    env = realistic_rig(make())
    env.reset(seed=0)
    params = env.unwrapped.params
    assert (params.b2, params.coulomb2) == (1e-3, 1e-3)
    assert params.m2 == pytest.approx(1.05 * plant.m2)
    # The first command reaches the plant three steps later (30 ms), the torque noise on top.
    applied = [i["perturbation"]["action_delay"]["applied_action"] for i in infos[1:]]
    assert applied[:3] == [0.0, 0.0, 0.0] and applied[3] == pytest.approx(0.8)
    # Angles in whole counts of 2 pi / 4096 (floor), taken from the plant's true state.
    quantum = 2 * math.pi / 4096
    for info in infos:
        state = info["state"]
        read = info["perturbation"]["encoder"]["angles"]
        assert np.all(state[:2] - read >= 0) and np.all(state[:2] - read < quantum)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"delay_steps": -1}, "delay_steps"),
        ({"delay_steps": 1.5}, "delay_steps"),
        ({"counts": -4096}, "encoder_counts"),
        ({"b2": -1.0}, "b2"),
    ],
)
def test_realistic_rig_rejects_bad_values(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        realistic_rig(make(), **kwargs)
