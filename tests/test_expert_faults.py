"""The reference expert under faults: it never raises mid-episode, and its diagnostics say what happened."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import underactuated2r  # noqa: F401  (registers the env)
from underactuated2r import SteeringExpert
from underactuated2r.control.identification import HEstimator
from underactuated2r.control.planner import MAX_RETRY_LEVEL, CyclePlan, with_H
from underactuated2r.model import ArmParameters, simulate

CASE1 = {"initial_state": [0.0, 1.1], "target": [0.5, 0.8]}


def drive(expert: SteeringExpert, env: gym.Env, steps: int, options: dict, corrupt=None):
    """Run ``steps`` steps; ``corrupt(k, obs)`` may replace the observation the expert sees."""
    obs, info = env.reset(seed=0, options=options)
    expert.reset()
    infos, actions = [info], []
    for k in range(steps):
        seen = corrupt(k, obs) if corrupt is not None else obs
        action, _ = expert.predict(seen)
        assert action.shape == (1,) and np.isfinite(action[0]) and abs(float(action[0])) <= 1.0
        actions.append(float(action[0]))
        obs, _, _, _, info = env.step(action)
        infos.append(info)
    return infos, np.asarray(actions)


def test_a_raising_planner_brakes_and_retries_without_raising(monkeypatch: pytest.MonkeyPatch) -> None:
    env = gym.make("Underactuated2R-v0")
    expert = SteeringExpert.from_env(env)
    calls = []

    def explode(*args, **kwargs):
        calls.append(1)
        raise np.linalg.LinAlgError("singular Gauss-Newton system")

    monkeypatch.setattr(expert.planner, "plan", explode)
    infos, _ = drive(expert, env, 120, {"initial_state": [0.0, 1.1, 0.8, 0.0], "target": [0.5, 0.8]})
    assert len(calls) >= 2  # it retried after braking
    assert "LinAlgError: singular Gauss-Newton system" in expert.diagnostics["last_fault"]
    assert expert.diagnostics["faults"][0][0] == 0.0
    assert abs(infos[-1]["state"][2]) < 0.05  # joint 1 braked from 0.8 rad/s


def test_a_failed_plan_is_counted_and_reported(monkeypatch: pytest.MonkeyPatch) -> None:
    env = gym.make("Underactuated2R-v0")
    expert = SteeringExpert.from_env(env)
    failed = CyclePlan(False, "no candidate converged", np.zeros(8), 1.0, np.zeros(4))
    monkeypatch.setattr(expert.planner, "plan", lambda *a, **k: failed)
    drive(expert, env, 80, CASE1)
    assert expert.diagnostics["planner_failures"] >= 2
    assert "planner failed (no candidate converged)" in expert.diagnostics["last_fault"]
    assert expert.diagnostics["mode"] == "brake"


def test_each_retry_after_a_failed_plan_searches_longer_until_a_cycle_starts(monkeypatch: pytest.MonkeyPatch) -> None:
    env = gym.make("Underactuated2R-v0")
    expert = SteeringExpert.from_env(env)
    failed = CyclePlan(False, "no candidate converged", np.zeros(8), 1.0, np.zeros(4))
    plan = expert.planner.plan
    retries: list[int] = []

    def fail_twice(*args, retry: int = 0, **kwargs):
        retries.append(retry)
        return failed if len(retries) <= 2 else plan(*args, retry=retry, **kwargs)

    monkeypatch.setattr(expert.planner, "plan", fail_twice)
    # Two brakes of 30 steps, then a cycle of at most 1 s, then a correction cycle if the error calls for one.
    drive(expert, env, 300, CASE1)
    assert retries[:3] == [0, 1, 2]
    assert expert.diagnostics["planner_failures"] == 2
    assert all(r == 0 for r in retries[3:])  # a cycle started: the next plan searches as usual


def test_inside_the_tolerance_the_expert_stops_retrying_once_every_search_length_failed(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    env = gym.make("Underactuated2R-v0")
    expert = SteeringExpert.from_env(env)
    failed = CyclePlan(False, "no solution inside the torque limit", np.zeros(8), 1.0, np.zeros(4))
    retries: list[int] = []

    def always_fail(*args, retry: int = 0, **kwargs):
        retries.append(retry)
        return failed

    monkeypatch.setattr(expert.planner, "plan", always_fail)
    # 3 mrad off in both joints, at rest: inside the success tolerance, outside the hold tolerance.
    inside = {"initial_state": [0.503, 0.797, 0.0, 0.0], "target": [0.5, 0.8]}
    infos, _ = drive(expert, env, 400, inside)
    assert retries == list(range(MAX_RETRY_LEVEL + 1))  # each search length once, then the hold
    assert expert.diagnostics["mode"] == "hold"
    assert np.allclose([i["state"][:2] for i in infos], [0.503, 0.797], atol=1e-9)

    # Outside the tolerance the same planner is retried for as long as the episode lasts.
    retries.clear()
    drive(expert, env, 400, {"initial_state": [0.55, 0.75, 0.0, 0.0], "target": [0.5, 0.8]})
    assert len(retries) > MAX_RETRY_LEVEL + 1


def test_torque_saturation_is_respected_and_reported() -> None:
    env = gym.make("Underactuated2R-v0", torque_limit=0.4)
    expert = SteeringExpert.from_env(env)
    infos, _ = drive(expert, env, 400, CASE1)
    torques = np.asarray([i["torque"] for i in infos[1:]])
    assert np.max(np.abs(torques)) <= 0.4 + 1e-12
    assert not any(i["action_clipped"] for i in infos[1:])  # the expert saturates itself
    cycles = expert.diagnostics["cycles"]
    # The plan is stretched to fit the limit, or the clipping is counted: either way it is on record.
    assert max(c["period"] for c in cycles) > 1.0 or expert.diagnostics["clipped_steps"] > 0
    assert np.all(np.isfinite([i["state"] for i in infos]))


def off_model_cycle(H_plant: float) -> np.ndarray:
    """One second of measured motion of a plant whose H is ``H_plant``, under a smooth torque."""
    plant = with_H(ArmParameters(), H_plant)
    t = np.arange(100) * 0.01
    torques = 0.8 * np.sin(2 * np.pi * t)
    return simulate(plant, [0.0, 1.0, 0.0, 0.0], torques, 0.01)


def test_a_diverging_H_fit_is_rejected_back_to_nominal() -> None:
    estimator = HEstimator(1.5)
    estimator.update(off_model_cycle(1.6), 0.01)
    assert estimator.estimate == pytest.approx(1.6, rel=0.02) and not estimator.fell_back
    estimator.update(off_model_cycle(5.0), 0.01)  # outside [0.75, 3]: the data are not this arm's
    assert estimator.fell_back and estimator.estimate == 1.5 and estimator.cycles == 0
    assert "outside" in estimator.last_fault


def test_the_expert_counts_a_rejected_fit_and_plans_on_nominal(monkeypatch: pytest.MonkeyPatch) -> None:
    env = gym.make("Underactuated2R-v0")
    expert = SteeringExpert.from_env(env)
    original = expert.estimator.update

    def corrupted(states, dt, *args):  # the cycle's measurements look like a plant with H = 5
        return original(off_model_cycle(5.0), dt)

    monkeypatch.setattr(expert.estimator, "update", corrupted)
    drive(expert, env, 110, CASE1)
    assert expert.diagnostics["H_fallbacks"] == 1
    assert expert.H_estimate == 1.5
    assert any("outside" in message for _, message in expert.diagnostics["faults"])


def test_a_corrupted_estimate_is_clamped_then_reset_at_the_next_cycle() -> None:
    env = gym.make("Underactuated2R-v0")
    expert = SteeringExpert.from_env(env)
    drive(expert, env, 10, CASE1)
    expert.estimator.estimate = 40.0  # as a diverged accumulator would leave it
    assert expert.H_estimate == pytest.approx(3.0)  # never planned on beyond the bounds
    expert._guard_estimate()
    assert expert.estimator.estimate == 1.5 and expert.diagnostics["H_fallbacks"] == 1
    assert "H estimate 40 outside [0.75, 3]: back to nominal" in expert.diagnostics["last_fault"]
    expert.estimator.estimate = math.nan
    assert expert.H_estimate == 1.5


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_a_non_finite_observation_holds_still_flags_and_the_episode_goes_on(bad: float) -> None:
    env = gym.make("Underactuated2R-v0")
    expert = SteeringExpert.from_env(env)

    def corrupt(k: int, obs: np.ndarray) -> np.ndarray:
        if k in (30, 31):
            obs = obs.copy()
            obs[4] = bad
        return obs

    infos, actions = drive(expert, env, 300, CASE1, corrupt)
    assert actions[30] == 0.0 and actions[31] == 0.0
    assert expert.diagnostics["nonfinite_observations"] == 2
    messages = [m for _, m in expert.diagnostics["faults"]]
    assert "non-finite observation: holding still" in messages
    assert "cycle had non-finite observations: not used for identification" in messages
    # The next cycle starts from the measured state and still brings the arm in.
    assert infos[-1]["is_success"]


def test_random_observations_never_raise() -> None:
    env = gym.make("Underactuated2R-v0")
    expert = SteeringExpert.from_env(env)
    rng = np.random.default_rng(0)
    for k in range(40):
        angles = rng.uniform(-np.pi, np.pi, 4)
        obs = np.array(
            [
                *np.ravel([[np.cos(a), np.sin(a)] for a in angles[:2]]),
                *rng.uniform(-10, 10, 2),
                *np.ravel([[np.cos(a), np.sin(a)] for a in angles[2:]]),
                *rng.uniform(-1, 1, 2),
            ],
            dtype=np.float32,
        )
        if k % 7 == 3:
            obs[rng.integers(12)] = np.nan
        action, _ = expert.predict(obs)
        assert np.isfinite(action[0]) and abs(float(action[0])) <= 1.0
