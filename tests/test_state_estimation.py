"""The expert's state estimator, checked against the true plant state the env reports in ``info["state"]``."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import underactuated2r  # noqa: F401  (registers the env)
from underactuated2r.control.state_estimation import (
    DEFAULT_ANGLE_NOISE,
    ENCODER_COUNTS,
    EXACT,
    SensorFrontEnd,
    StateEstimator,
    exact_state_estimator,
    grid_counts,
)
from underactuated2r.envs.perturbations import ActionDelay, EncoderQuantization, ObservationDelay
from underactuated2r.envs.underactuated2r import decode_observation
from underactuated2r.model import ArmParameters

COUNTS = 4096
QUANTUM = 2.0 * math.pi / COUNTS
TORQUE_LIMIT = 5.0  # the env's default
SETTLE = 30  # steps left out of the error statistics while the filter settles


def make(**kwargs: float) -> gym.Env:
    return gym.make("Underactuated2R-v0", **kwargs)


def smooth_torques(n: int, seed: int, amplitude: float = 1.5) -> np.ndarray:
    """A seeded sum of four sinusoids (0.3-2 Hz), scaled to peak ``amplitude`` N m: excitation like a maneuver's."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.01
    freq, phase, weight = rng.uniform(0.3, 2.0, 4), rng.uniform(0, 2 * np.pi, 4), rng.uniform(0.3, 1.0, 4)
    u = sum(weight[i] * np.sin(2 * np.pi * freq[i] * t + phase[i]) for i in range(4))
    return amplitude * u / np.max(np.abs(u))


def action(torque: float) -> tuple[np.ndarray, float]:
    """The action for ``torque`` and the torque the env will apply for it (float32 rounding included)."""
    a = np.array([torque / TORQUE_LIMIT], dtype=np.float32)
    return a, float(a[0]) * TORQUE_LIMIT


def wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2 * np.pi) - np.pi


def state_error(x: np.ndarray, truth: np.ndarray) -> np.ndarray:
    e = np.array(x, dtype=np.float64) - truth
    e[..., :2] = wrap(e[..., :2])
    return e


def track(env: gym.Env, est: StateEstimator, torques: np.ndarray, seed: int = 0, options: dict | None = None):
    """Run the env under ``torques`` with ``est`` filtering its decoded observations.

    Returns the true states, the measured states and the filtered ones, each ``(n, 4)``,
    for the observations after each step.
    """
    obs, _ = env.reset(seed=seed, options=options)
    est.reset(decode_observation(obs)[0])
    truth, measured, filtered = [], [], []
    for tau in torques:
        a, applied = action(tau)
        est.commanded(applied)
        obs, _, _, _, info = env.step(a)
        z = decode_observation(obs)[0]
        filtered.append(est.update(z))
        truth.append(info["state"])
        measured.append(z)
    return np.array(truth), np.array(measured), np.array(filtered)


def rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(e**2)))


# --------------------------------------------------------------------------- accuracy


@pytest.mark.parametrize(
    ("plant", "seed"),
    [({}, 0), ({}, 1), ({"m2": 0.525, "b2": 1e-3, "coulomb2": 1e-3}, 2)],
    ids=["nominal-0", "nominal-1", "m2+5%-friction"],
)
def test_filtered_speeds_beat_differenced_encoder_speeds(plant: dict, seed: int) -> None:
    # The estimator keeps the nominal model; the third plant is 5 % heavier with bearing friction it does not know.
    env = EncoderQuantization(make(**plant), COUNTS)
    truth, measured, filtered = track(env, StateEstimator(ArmParameters(), 0.01), smooth_torques(300, seed), seed)
    s = slice(SETTLE, None)
    differenced = rms(measured[s, 2:] - truth[s, 2:])
    estimated = rms(filtered[s, 2:] - truth[s, 2:])
    assert differenced > 0.1  # the excitation is real: differenced speeds are off by several q / dt
    assert estimated * 5 <= differenced, (differenced, estimated)
    angle_error = np.abs(state_error(filtered, truth)[s, :2])
    limit = 1.1 if not plant else 2.5  # counts: the floor reading is up to one count low
    assert angle_error.max() <= limit * QUANTUM, angle_error.max() / QUANTUM


def test_resolution_covers_the_actual_error_on_the_nominal_arm() -> None:
    # A consistent filter's 3-sigma band holds the true error nearly always, moving and at rest.
    torques = smooth_torques(400, 3)
    torques[250:] = 0.0
    env = EncoderQuantization(make(), COUNTS)
    obs, _ = env.reset(seed=3)
    est = StateEstimator()
    est.reset(decode_observation(obs)[0])
    inside = []
    for tau in torques:
        a, applied = action(tau)
        est.commanded(applied)
        obs, _, _, _, info = env.step(a)
        e = np.abs(state_error(est.update(decode_observation(obs)[0]), info["state"]))
        r = est.resolution
        inside.append(np.concatenate([e[:2] <= r.position, e[2:] <= r.speed]))
    assert np.mean(inside[SETTLE:], axis=0).min() >= 0.97


def test_resolution_at_rest_is_one_count_and_a_speed_below_the_success_tolerance() -> None:
    est = StateEstimator()
    at_rest = np.array([0.3, 1.2, 0.0, 0.0])
    est.reset(at_rest)
    for _ in range(300):
        est.commanded(0.0)
        est.update(at_rest)
    r = est.resolution
    np.testing.assert_allclose(r.position, 2 * math.pi / 4096, rtol=1e-12)  # sqrt(12) * q / sqrt(12)
    assert np.all(r.speed > 0) and np.all(r.speed < 0.05)
    np.testing.assert_allclose(est.state, at_rest, atol=1e-12)


def test_angles_are_filtered_on_the_circle() -> None:
    # Spun up from rest, joint 1 turns through +-pi several times, and its readings jump by 2 pi. The
    # arm's dynamics do not depend on theta1, so the same run started half a turn (2048 counts) further
    # crosses at other times yet must give the same filtered speeds and the same angles, shifted.
    torques = np.concatenate([np.full(60, 2.0), np.zeros(140)])
    runs = []
    for theta1 in (0.0, math.pi):
        env = EncoderQuantization(make(), COUNTS)
        options = {"initial_state": [theta1, 1.0], "target": [0.5, 0.8]}
        runs.append(track(env, StateEstimator(), torques, options=options))
    (truth, measured, filtered), (_, measured_shifted, filtered_shifted) = runs
    assert np.ptp(measured[:, 0]) > 6.0 and np.ptp(measured_shifted[:, 0]) > 6.0  # both crossed
    assert np.all(filtered[:, :2] <= math.pi) and np.all(filtered[:, :2] > -math.pi)
    np.testing.assert_allclose(filtered_shifted[:, 2:], filtered[:, 2:], atol=1e-6)
    np.testing.assert_allclose(wrap(filtered_shifted[:, 0] - filtered[:, 0] - math.pi), 0.0, atol=1e-9)
    np.testing.assert_allclose(filtered_shifted[:, 1], filtered[:, 1], atol=1e-9)
    e = state_error(filtered, truth)
    assert np.abs(e[SETTLE:, :2]).max() <= 2 * QUANTUM
    assert np.abs(e[SETTLE:, 2:]).max() <= 0.5  # a 2 pi jump taken for motion would be 600 rad/s


# ------------------------------------------------------------------------ exact state


@pytest.mark.parametrize(
    "build",
    [
        exact_state_estimator,
        lambda p, dt: StateEstimator(p, dt, angle_noise=EXACT, speed_noise=EXACT, speed_measurements="use"),
    ],
)
def test_exact_measurements_are_returned_unchanged(build) -> None:
    # A 10 % heavier plant than the model: large innovations, still the measurement comes back.
    env = make(m2=0.55)
    truth, measured, filtered = track(env, build(ArmParameters(), 0.01), smooth_torques(200, 4, 3.0))
    np.testing.assert_allclose(state_error(filtered, measured), 0.0, atol=1e-9)
    np.testing.assert_allclose(state_error(filtered, truth), 0.0, atol=1e-5)  # float32 observation


# ---------------------------------------------------------------------------- delay


@pytest.mark.parametrize("k", [0, 1, 3, 5])
def test_delay_prediction_is_the_true_state_k_steps_later(k: int) -> None:
    # ActionDelay(k): the plant gets the command of k steps ago. Fed the true state, with the env's
    # own integrator (8 substeps), the prediction through the k queued torques is the plant's future.
    env = ActionDelay(make(), k)
    _, info = env.reset(seed=5)
    est = exact_state_estimator(ArmParameters(), 0.01, substeps=8, delay_steps=k)
    est.reset(info["state"])
    predictions, truth = [], [info["state"]]
    for tau in smooth_torques(200, 5, 2.0):
        predictions.append(est.predicted_state())
        a, applied = action(tau)
        est.commanded(applied)
        assert len(est.pending_torques) == k + 1
        _, _, _, _, info = env.step(a)
        truth.append(info["state"])
        # The torque update() takes from its queue is the one the plant was given.
        assert est.pending_torques[0] == info["perturbation"]["action_delay"]["applied_action"] * TORQUE_LIMIT
        est.update(info["state"])
    # predictions[m], made at the measurement of x_m, is compared with x_{m + k}.
    n = min(len(predictions), len(truth) - k)
    error = state_error(np.array(predictions)[:n], np.array(truth)[k : k + n])
    np.testing.assert_allclose(error, 0.0, atol=1e-10)
    if k:
        # Without the prediction the state would be off by k steps of motion.
        assert np.abs(state_error(np.array(truth)[:n], np.array(truth)[k : k + n])).max() > 0.1


@pytest.mark.parametrize("k", [1, 3])
def test_delay_prediction_through_an_observation_delay_is_the_current_state(k: int) -> None:
    # ObservationDelay(k): the observation is k steps old and the torque acts at once; the same loop delay.
    env = ObservationDelay(make(), k)
    obs, info = env.reset(seed=6)
    est = exact_state_estimator(ArmParameters(), 0.01, substeps=8, delay_steps=k)
    est.reset(decode_observation(obs)[0])
    worst = 0.0
    for tau in smooth_torques(150, 6, 2.0):
        worst = max(worst, np.abs(state_error(est.predicted_state(), info["state"])).max())
        a, applied = action(tau)
        est.commanded(applied)
        obs, _, _, _, info = env.step(a)
        est.update(decode_observation(obs)[0])
    assert worst <= 1e-5  # float32 observations, propagated over k steps


def test_delay_prediction_on_an_encoder_stays_within_the_filter_error() -> None:
    k = 3
    env = EncoderQuantization(ActionDelay(make(), k), COUNTS)
    obs, info = env.reset(seed=7)
    est = StateEstimator(delay_steps=k)
    est.reset(decode_observation(obs)[0])
    predictions, truth, differenced = [], [info["state"]], []
    for tau in smooth_torques(300, 7, 2.0):
        predictions.append(est.predicted_state())
        a, applied = action(tau)
        est.commanded(applied)
        obs, _, _, _, info = env.step(a)
        truth.append(info["state"])
        z = decode_observation(obs)[0]
        differenced.append(z[2:] - info["state"][2:])
        est.update(z)
    n = min(len(predictions), len(truth) - k)
    e = state_error(np.array(predictions)[SETTLE:n], np.array(truth)[SETTLE + k : k + n])
    assert np.abs(e[:, :2]).max() <= 5 * QUANTUM
    assert rms(e[:, 2:]) * 5 <= rms(np.array(differenced)[SETTLE:])


def test_update_takes_the_applied_torque_from_the_queue_or_as_given() -> None:
    x0 = np.array([0.1, 1.0, 0.0, 0.0])
    queued, given = exact_state_estimator(delay_steps=2), exact_state_estimator(delay_steps=2)
    for est in (queued, given):
        est.reset(x0)
        est.commanded(1.0)
    assert queued.pending_torques == (0.0, 0.0, 1.0)
    queued.update(x0)
    given.update(x0, applied_torque=0.0)
    assert queued.pending_torques == given.pending_torques == (0.0, 1.0)
    np.testing.assert_array_equal(queued.state, given.state)
    with pytest.raises(ValueError, match="applied_torque must be given"):
        queued.update(x0)  # no new command since: the queue holds only the two not yet applied


def test_a_lost_measurement_is_bridged_by_the_model() -> None:
    # Every third reading is lost: the filter predicts through it and still tracks the plant.
    env = EncoderQuantization(make(), COUNTS)
    obs, _ = env.reset(seed=10)
    est = StateEstimator()
    est.reset(decode_observation(obs)[0])
    errors = []
    for m, tau in enumerate(smooth_torques(200, 10)):
        a, applied = action(tau)
        est.commanded(applied)
        obs, _, _, _, info = env.step(a)
        x = est.update(None if m % 3 == 1 else decode_observation(obs)[0])
        errors.append(state_error(x, info["state"]))
    errors = np.array(errors)[SETTLE:]
    assert not est.speeds_used  # a difference across the gap is not mistaken for a tachometer
    assert np.abs(errors[:, :2]).max() <= 2 * QUANTUM
    assert rms(errors[:, 2:]) <= 0.05
    assert est.pending_torques == ()


# ------------------------------------------------------------------- speed detection


def test_auto_ignores_differenced_speeds_and_uses_true_ones() -> None:
    torques = smooth_torques(150, 8)
    differenced = StateEstimator()
    truth, _, filtered_d = track(EncoderQuantization(make(), COUNTS), differenced, torques)
    assert not differenced.speeds_used
    tachometer = StateEstimator()
    truth_t, _, filtered_t = track(EncoderQuantization(make(), COUNTS, differenced_speeds=False), tachometer, torques)
    assert tachometer.speeds_used
    plain = StateEstimator()
    track(make(), plain, torques)
    assert plain.speeds_used
    # Trusted speeds make the filtered ones nearly exact; ignored ones leave the angle-only accuracy.
    assert rms(filtered_t[SETTLE:, 2:] - truth_t[SETTLE:, 2:]) < 1e-3
    assert rms(filtered_d[SETTLE:, 2:] - truth[SETTLE:, 2:]) > 3e-3


def test_auto_decides_on_the_first_moving_step_and_forgets_at_reset() -> None:
    est = StateEstimator()
    at_rest = np.array([0.2, 1.0, 0.0, 0.0])
    est.reset(at_rest)
    est.commanded(0.0)
    est.update(at_rest)
    assert not est.speeds_used  # at rest a tachometer and a difference agree
    est.commanded(0.0)
    est.update(np.array([0.2, 1.0, 0.05, 0.0]))  # a speed the angles do not show
    assert est.speeds_used
    est.commanded(0.0)
    est.update(np.array([0.2005, 1.0, 0.05, 0.0]))  # now they agree, the decision stays
    assert est.speeds_used
    est.reset(at_rest)
    assert not est.speeds_used


@pytest.mark.parametrize(("mode", "used"), [("use", True), ("ignore", False)])
def test_explicit_speed_modes_are_kept(mode: str, used: bool) -> None:
    est = StateEstimator(speed_measurements=mode)
    track(EncoderQuantization(make(), COUNTS, differenced_speeds=False), est, smooth_torques(50, 9))
    assert est.speeds_used is used


# ----------------------------------------------------------------------- arguments


def test_default_angle_noise_is_a_4096_count_quantisation() -> None:
    assert DEFAULT_ANGLE_NOISE == pytest.approx(2 * math.pi / 4096 / math.sqrt(12), rel=1e-15)
    assert StateEstimator().angle_noise == DEFAULT_ANGLE_NOISE


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"angle_noise": 0.0}, "angle_noise"),
        ({"angle_noise": -1e-3}, "angle_noise"),
        ({"angle_noise": math.nan}, "angle_noise"),
        ({"angle_noise": 4.0}, "angle_noise"),
        ({"speed_noise": 0.0}, "speed_noise"),
        ({"speed_noise": math.inf}, "speed_noise"),
        ({"process_noise": -0.1}, "process_noise"),
        ({"model_error": 1.5}, "model_error"),
        ({"speed_measurements": "maybe"}, "speed_measurements"),
        ({"delay_steps": -1}, "delay_steps"),
        ({"delay_steps": 1.5}, "delay_steps"),
        ({"delay_steps": True}, "delay_steps"),
        ({"substeps": 0}, "substeps"),
        ({"dt": 0.0}, "dt"),
        ({"params": "nominal"}, "params"),
    ],
)
def test_bad_settings_name_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        StateEstimator(**kwargs)


def test_bad_calls_name_the_argument() -> None:
    est = StateEstimator()
    with pytest.raises(ValueError, match="state"):
        est.reset([0.0, 1.0])
    with pytest.raises(ValueError, match="covariance"):
        est.reset(np.zeros(4), covariance=-np.eye(4))
    est.reset(np.zeros(4))
    with pytest.raises(ValueError, match="torque"):
        est.commanded(math.nan)
    with pytest.raises(ValueError, match="measured_state"):
        est.update([0.0, 0.0, math.inf, 0.0], applied_torque=0.0)
    with pytest.raises(ValueError, match="applied_torque"):
        est.update(np.zeros(4), applied_torque=math.inf)
    np.testing.assert_array_equal(est.state, np.zeros(4))  # nothing half-applied


# ------------------------------------------------------------------ the front end


def drive(env: gym.Env, front: SensorFrontEnd, torques: np.ndarray, seed: int = 0) -> tuple[list, list, list]:
    """Run ``torques`` through ``env`` with ``front`` observing; returns its outputs, the measured and true states."""
    obs, info = env.reset(seed=seed)
    front.reset()
    outputs, measured, truth = [], [], []
    for tau in torques:
        z = decode_observation(obs)[0]
        outputs.append(front.observe(z))
        measured.append(z)
        truth.append(info["state"])
        a, applied = action(tau)
        front.commanded(applied)
        obs, _, _, _, info = env.step(a)
    return outputs, measured, truth


def test_front_end_passes_exact_state_through_unchanged() -> None:
    front = SensorFrontEnd()
    outputs, measured, _ = drive(make(), front, smooth_torques(200, 3, 2.0))
    assert front.in_use == "exact"
    np.testing.assert_array_equal(np.array(outputs), np.array(measured))
    assert np.all(front.resolution.position == 0.0)


@pytest.mark.parametrize("differenced", [True, False])
def test_front_end_recognises_an_encoder_and_its_count(differenced: bool) -> None:
    front = SensorFrontEnd()
    env = EncoderQuantization(make(), COUNTS, differenced_speeds=differenced)
    outputs, _, truth = drive(env, front, smooth_torques(300, 4, 1.5))
    assert front.in_use == "encoder"
    assert front.quantum == pytest.approx(QUANTUM, rel=1e-6)
    assert np.all(front.resolution.position >= QUANTUM * (1 - 1e-9))
    # After the switch the speeds come from the filter: far closer to the truth than a difference of counts.
    e = state_error(np.array(outputs)[100:], np.array(truth)[100:])
    assert rms(e[:, 2:]) < 0.1


def test_front_end_predicts_exact_state_through_the_delay() -> None:
    k = 3
    front = SensorFrontEnd(dt=0.01, substeps=8, mode="exact", delay_steps=k)
    outputs, _, truth = drive(ActionDelay(make(), k), front, smooth_torques(150, 5, 2.0))
    e = state_error(np.array(outputs)[:-k], np.array(truth)[k:])
    assert np.abs(e).max() <= 1e-5  # float32 observations, carried over k steps


def test_front_end_rejects_bad_settings() -> None:
    with pytest.raises(ValueError, match="sensors"):
        SensorFrontEnd(mode="kalman")
    with pytest.raises(ValueError, match="delay_steps"):
        SensorFrontEnd(delay_steps=-1)
    with pytest.raises(ValueError, match="delay_steps"):
        SensorFrontEnd(delay_steps=1.5)
    with pytest.raises(ValueError, match="encoder_counts"):
        SensorFrontEnd(counts=2)


def test_front_end_keeps_exact_state_through_a_slow_drift() -> None:
    # A passive link coasting to rest under viscous friction: speeds and angle differences agree to
    # about a dt / 2 (tiny here), which must not pass for differenced encoder speeds.
    env = make(b2=2e-4)
    obs, _ = env.reset(seed=0, options={"initial_state": [0.3, 0.9, 0.0, 0.2], "target": [0.3, 0.9]})
    front = SensorFrontEnd()
    front.reset()
    for _ in range(600):
        z = decode_observation(obs)[0]
        np.testing.assert_array_equal(front.observe(z), z)
        front.commanded(0.0)
        obs, *_ = env.step(np.zeros(1, dtype=np.float32))
    assert front.in_use == "exact"


def float32_decoded(angles: np.ndarray) -> np.ndarray:
    """Angles ``(..., 2)`` as ``decode_observation`` gives them back from the env's float32 cos/sin pairs."""
    c = np.cos(angles).astype(np.float32).astype(np.float64)
    s = np.sin(angles).astype(np.float32).astype(np.float64)
    return np.arctan2(s, c)


def coarsest_fitting_count(counts_read: np.ndarray, counts: int) -> int:
    """The coarsest of ``ENCODER_COUNTS`` whose grid holds the readings ``k q`` (integers ``k``), in integers.

    ``k / counts = j / M`` for a whole ``j`` exactly when ``counts / gcd(counts, k1, k2)`` divides ``M``.
    """
    needed = counts // math.gcd(counts, *(int(k) for k in counts_read))
    return min(m for m in ENCODER_COUNTS if m % needed == 0)


@pytest.mark.parametrize("counts", [4096, 1024])
def test_front_end_recognises_an_encoder_at_rest_from_its_first_reading(counts: int) -> None:
    quantum = 2 * math.pi / counts
    env = EncoderQuantization(make(), counts)
    coarse_seeds = []
    for seed in range(12):
        obs, info = env.reset(seed=seed)
        read = info["perturbation"]["encoder"]["counts"]
        front = SensorFrontEnd()
        x = front.observe(decode_observation(obs)[0])
        assert front.in_use == "encoder", f"seed {seed}"
        # From one reading the count is known up to the readings' common factors (a quarter of readings
        # fit half the count too): the coarsest candidate that holds both, by integer arithmetic.
        expected = coarsest_fitting_count(read, counts)
        assert front.quantum == pytest.approx(2 * math.pi / expected, rel=1e-12)
        if expected < counts:
            coarse_seeds.append(seed)
        assert np.all(front.resolution.position >= front.quantum * (1 - 1e-9))  # the dead band from the start
        # The reading is the last count edge passed: the estimate is within a count of the true angle.
        assert np.all(np.abs(wrap(x[:2] - info["state"][:2])) <= front.quantum)
    # Every reading in motion must fit too: the count narrows to the encoder's own, and the filter follows
    # without taking the move of its readings' reference for measured speeds.
    assert coarse_seeds, "no reading at rest that fits a coarser count among the seeds"
    front = SensorFrontEnd()
    outputs, _, truth = drive(env, front, smooth_torques(150, 6, 1.5), seed=coarse_seeds[0])
    assert front.in_use == "encoder"
    assert front.quantum == pytest.approx(quantum, rel=1e-12)
    assert front.estimator is not None and front.estimator.angle_noise == pytest.approx(quantum / math.sqrt(12.0))
    assert not front.estimator.speeds_used
    e = state_error(np.array(outputs)[50:], np.array(truth)[50:])
    assert np.abs(e[:, :2]).max() <= 2 * quantum
    assert rms(e[:, 2:]) < 0.1


def test_front_end_told_the_count_recognises_it_at_rest() -> None:
    env = EncoderQuantization(make(), 1024)
    obs, _ = env.reset(seed=11)
    told = SensorFrontEnd(counts=1024)
    told.observe(decode_observation(obs)[0])
    assert told.in_use == "encoder" and told.quantum == 2 * math.pi / 1024
    # Told another count, the same reading is no evidence (1024 counts lie on the 4096 grid, not the 1000 one).
    other = SensorFrontEnd(counts=1000)
    other.observe(decode_observation(obs)[0])
    assert other.in_use == "exact"


def test_exact_random_states_are_not_taken_for_an_encoder() -> None:
    rng = np.random.default_rng(2024)
    angles = rng.uniform(-math.pi, math.pi, (20_000, 2))
    # An exact angle fits one of the candidates' grids with probability ~1.6e-3, so both ~2.6e-6:
    # about 0.05 expected in 20 000 draws; a tolerance ten times too loose would give ~5.
    for raw, decoded in zip(angles, float32_decoded(angles), strict=True):
        assert grid_counts(raw) == () and grid_counts(decoded) == (), f"{raw} fits a grid"
    env = make()
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        front = SensorFrontEnd()
        z = decode_observation(obs)[0]
        np.testing.assert_array_equal(front.observe(z), z)
        assert front.in_use == "exact"


@pytest.mark.parametrize("angles", [(0.0, 0.0), (math.pi / 2, 0.0), (-math.pi / 6, math.pi / 4), (math.pi, -math.pi)])
def test_designed_angles_are_no_evidence_of_an_encoder(angles: tuple[float, float]) -> None:
    # On the grid of every count divisible by 12 or by 8, yet set by hand on exact sensors.
    assert grid_counts(float32_decoded(np.array(angles))) == ()
    front = SensorFrontEnd()
    front.observe(np.array([*angles, 0.0, 0.0]))
    assert front.in_use == "exact"


def test_exact_angles_that_fit_a_grid_by_chance_are_exact_again_at_the_first_move() -> None:
    # 0.071 rad is 226 counts of 20 000 to 6e-9 rad (355 / 113 is pi to 3e-7), and 0 is on every grid.
    start = [0.0, 0.071, 0.0, 0.0]
    assert grid_counts(float32_decoded(np.array(start[:2]))) != ()
    env = make()
    obs, _ = env.reset(seed=0, options={"initial_state": start, "target": [0.5, 0.8]})
    front = SensorFrontEnd()
    front.observe(decode_observation(obs)[0])
    assert front.in_use == "encoder"
    front.commanded(0.0)
    moved = False
    for tau in smooth_torques(60, 7, 1.5):
        a, applied = action(tau)
        obs, *_ = env.step(a)
        z = decode_observation(obs)[0]
        out = front.observe(z)
        front.commanded(applied)
        moved = moved or bool(np.any(np.abs(z[:2] - start[:2]) > 1e-6))
        if moved:
            assert front.in_use == "exact"
            np.testing.assert_array_equal(out, z)
    assert moved
