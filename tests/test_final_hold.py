"""The expert's last second: the balanced final hold, the loop delay in the horizon, the last cycle timed late."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import underactuated2r  # noqa: F401  (registers the env)
from underactuated2r import SteeringExpert
from underactuated2r.control.expert import LAST_CYCLE_MARGIN
from underactuated2r.envs.perturbations import EncoderQuantization, realistic_rig
from underactuated2r.metrics import POS_TOL, VEL_TOL, joint_errors
from underactuated2r.model import ArmParameters, step, torque_for_acceleration
from underactuated2r.tasks import Task, random_suite

NOMINAL = ArmParameters()
TARGET = (0.3, -0.4)


def episode(
    env: gym.Env, expert: SteeringExpert, task: Task, steps: int, seed: int = 0
) -> tuple[np.ndarray, list[float]]:
    obs, info = env.reset(seed=seed, options=task.options())
    states, torques = [info["state"]], []
    for k in range(steps):
        action, _ = expert.predict(obs, episode_start=np.array([k == 0]))
        torques.append(float(action[0]) * expert.torque_limit)
        obs, _, _, _, info = env.step(action)
        states.append(info["state"])
    return np.array(states), torques


def plain_hold(x0: np.ndarray, steps: int, dt: float = 0.01) -> np.ndarray:
    """The arm under the plain hold law (joint 1 damped at 5/s) on the nominal model, the env's 8 substeps."""
    x = np.array(x0, dtype=np.float64)
    for _ in range(steps):
        x = step(NOMINAL, x, float(torque_for_acceleration(NOMINAL, x, -5.0 * x[2])), dt, 8)
    return x


def test_the_final_hold_shares_the_passive_joints_drift_with_joint_1() -> None:
    # At the target with a residual passive speed and 0.9 s left: no cycle fits, the plain hold lets the
    # passive joint drift out of the tolerance.
    speed, steps = 0.012, 90
    task = Task((*TARGET, 0.0, speed), TARGET, "drift")
    x_plain = plain_hold(np.array(task.initial_state), steps)
    assert abs(joint_errors(x_plain, TARGET)[1]) > POS_TOL
    env = gym.make("Underactuated2R-v0")
    expert = SteeringExpert.from_env(env, library=None, horizon_steps=steps)
    states, _ = episode(env, expert, task, steps)
    assert expert.diagnostics["cycles"] == [] and expert.diagnostics["balanced_hold_time"] == 0.0
    e = joint_errors(states, TARGET)
    assert np.all(np.abs(e) <= POS_TOL) and np.all(np.abs(states[:, 2:]) <= VEL_TOL)
    # Independently: the passive joint's momentum dq2 + a dq1, a = 1 + H cos q2, carries e2 + a e1 by
    # -speed * T whatever joint 1 does, and an equal share of it is the least largest final error.
    a = 1.0 + NOMINAL.H * math.cos(TARGET[1])
    share = speed * steps * env.unwrapped.dt / (1.0 + abs(a))
    assert np.max(np.abs(e[-1])) == pytest.approx(share, rel=0.2)
    assert abs(e[-1, 0]) == pytest.approx(abs(e[-1, 1]), rel=0.3)


def test_an_arm_settling_well_inside_keeps_the_plain_hold() -> None:
    steps = 60
    task = Task((*TARGET, 0.0, 1e-3), TARGET, "settled")
    env = gym.make("Underactuated2R-v0")
    expert = SteeringExpert.from_env(env, library=None, horizon_steps=steps)
    states, torques = episode(env, expert, task, steps)
    assert expert.diagnostics["balanced_hold_time"] is None
    # The plain hold's torque, computed from the model at each state the expert saw (exact state).
    plain = [torque_for_acceleration(NOMINAL, x, -5.0 * x[2]) for x in states[:-1]]
    np.testing.assert_allclose(torques, np.float32(np.array(plain) / 5.0) * 5.0, atol=1e-6)


def test_no_cycle_starts_that_would_end_after_the_episode_with_the_loop_delay() -> None:
    # A combined rig with a 30 ms delay told: cycles of 1 s once the encoder is recognised. The last
    # one must end, delay included, before the episode does.
    task = random_suite(1, seed=123)[0]
    env = realistic_rig(gym.make("Underactuated2R-v0"), mass_scale=0.95)
    expert = SteeringExpert.from_env(env, params=NOMINAL, delay_steps=3)
    episode(env, expert, task, 1000)
    cycles = expert.diagnostics["cycles"]
    assert cycles
    dt = env.unwrapped.dt
    for cycle in cycles:
        end = cycle["start_time"] + cycle["period"] + 3 * dt
        assert end <= 10.0 + 1e-9, cycle


@pytest.mark.parametrize(("index", "realtime"), [(3, False), (27, False), (86, False), (27, True)])
def test_an_encoder_task_stays_inside_the_tolerance_through_the_final_hold(index: int, realtime: bool) -> None:
    # Development tasks (reset as evaluate_policy does) whose passive joint drifted out in the last
    # second when the last cycle started at once and the hold stopped joint 1 where it was.
    task = random_suite(100, seed=123)[index]
    # In real time the last cycle's plan is made with a lead of the wait, and starts then.
    env = EncoderQuantization(gym.make("Underactuated2R-v0"), 4096)
    expert = SteeringExpert.from_env(env, params=NOMINAL, realtime=realtime)
    states, _ = episode(env, expert, task, 1000, seed=123 + index)
    cycles = expert.diagnostics["cycles"]
    last = cycles[-1]
    if last["start_time"] >= 10.0 - 2 * expert.period:
        # A last cycle in the episode's last two periods, where no cycle could follow it, ends late:
        # LAST_CYCLE_MARGIN before the end, later by a longer plan's few steps. (Whether a task needs
        # one that late can change with the CPU that built the warm-start library.)
        assert 10.0 - LAST_CYCLE_MARGIN - 1e-9 <= last["start_time"] + last["period"] <= 10.0 + 1e-9
    end = round((last["start_time"] + last["period"]) / env.unwrapped.dt)
    assert end < len(states) - 1
    e = joint_errors(states[end:], task.target)
    assert np.all(np.abs(e) <= POS_TOL) and np.all(np.abs(states[end:, 2:]) <= VEL_TOL)


def test_the_balanced_share_splits_the_error_equally_and_fades_continuously_through_zero_coupling() -> None:
    from underactuated2r.control.expert import SHARE_FADE_COUPLING, balanced_share

    z = 0.004
    for a in (0.3, 1.0, 2.5, -0.4, -1.7):
        e1 = balanced_share(z, a)
        assert abs(e1) == pytest.approx(abs(z - a * e1), rel=1e-12)  # |e1| = |e2|: the least largest error
        assert max(abs(e1), abs(z - a * e1)) < abs(z)  # better than leaving it all to the passive joint
    # through a = 0 the goal is continuous: no jump between +z and -z as the sign of a flips
    couplings = np.linspace(-SHARE_FADE_COUPLING, SHARE_FADE_COUPLING, 2001)
    goals = np.array([balanced_share(z, a) for a in couplings])
    assert np.max(np.abs(np.diff(goals))) < 1e-5 and balanced_share(z, 0.0) == 0.0
    # and the largest final error never exceeds the plain hold's |z|
    assert all(max(abs(g), abs(z - a * g)) <= abs(z) + 1e-15 for g, a in zip(goals, couplings, strict=True))
