"""Physics checks of the model against invariants and independent computations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from underactuated2r import model
from underactuated2r.model import ArmParameters
from underactuated2r.model._kernels import _shifted_by_series

from reference_dynamics import paper_matrices, rk4_step

P = ArmParameters()
RNG_STATES = np.random.default_rng(7).uniform([-3, -3, -4, -4], [3, 3, 4, 4], size=(6, 4))


@pytest.mark.parametrize("x", RNG_STATES)
def test_forward_dynamics_solves_equation_1(x: np.ndarray) -> None:
    tau = 0.37
    M, h = paper_matrices(P, x)
    expected = np.linalg.solve(M, np.array([tau, 0.0]) - h)
    np.testing.assert_allclose(model.accelerations(P, x, tau), expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(model.mass_matrix(P, x[1]), M, rtol=1e-14)


def test_passive_joint_obeys_equation_2b_exactly() -> None:
    H = P.H
    taus = np.linspace(-3, 3, len(RNG_STATES))
    acc = model.accelerations(P, RNG_STATES, taus)
    q2, dq1 = RNG_STATES[:, 1], RNG_STATES[:, 2]
    expected = -(1 + H * np.cos(q2)) * acc[:, 0] - H * np.sin(q2) * dq1**2
    np.testing.assert_allclose(acc[:, 1], expected, rtol=0, atol=1e-12)


def test_feedback_linearisation_round_trip() -> None:
    u = np.linspace(-50, 50, len(RNG_STATES))
    tau = model.torque_for_acceleration(P, RNG_STATES, u)
    np.testing.assert_allclose(model.accelerations(P, RNG_STATES, tau)[:, 0], u, atol=1e-10)
    np.testing.assert_allclose(
        model.passive_acceleration(P, RNG_STATES, u), model.accelerations(P, RNG_STATES, tau)[:, 1], atol=1e-10
    )


def test_H_and_affine_fields_match_equation_3() -> None:
    assert P.H == pytest.approx(P.m2 * P.l1 * P.lc2 / (P.I2 + P.m2 * P.lc2**2))
    assert P.H == pytest.approx(1.5)
    f, g = model.affine_fields(P, RNG_STATES)
    q2, dq1, dq2 = RNG_STATES[:, 1], RNG_STATES[:, 2], RNG_STATES[:, 3]
    np.testing.assert_allclose(f, np.stack([dq1, dq2, 0 * dq1, -P.H * np.sin(q2) * dq1**2], 1), atol=1e-12)
    np.testing.assert_allclose(g, np.stack([0 * q2, 0 * q2, 1 + 0 * q2, -(1 + P.H * np.cos(q2))], 1), atol=1e-14)
    # f + g u is the state derivative under the torque that realises u.
    u = 2.5
    tau = model.torque_for_acceleration(P, RNG_STATES, u)
    np.testing.assert_allclose(f + g * u, model.state_derivative(P, RNG_STATES, tau), atol=1e-10)


@pytest.mark.parametrize("x0", RNG_STATES[:3])
def test_energy_and_momentum_conserved_at_zero_torque(x0: np.ndarray) -> None:
    traj = model.simulate(P, x0, np.zeros(1000), dt=0.01, substeps=8)  # 10 s at the env default
    energy = model.kinetic_energy(P, traj)
    momentum = model.angular_momentum(P, traj)
    assert np.max(np.abs(energy / energy[0] - 1)) <= 1e-8
    assert np.max(np.abs(momentum / momentum[0] - 1)) <= 1e-8
    assert np.ptp(traj[:, 1]) > 0.1  # the arm really moved


def test_energy_balance_under_torque() -> None:
    """Work done by the torque equals the change of kinetic energy (independent of the integrator's form)."""
    dt, n = 0.001, 3000
    taus = 0.4 * np.sin(np.arange(n) * dt * 4.0)
    traj = model.simulate(P, np.array([0.1, 0.7, 0.0, 0.0]), taus, dt=dt, substeps=4)
    energy = model.kinetic_energy(P, traj)
    # Power tau * dq1 integrated with the trapezoid rule over each held step.
    work = np.cumsum(taus * 0.5 * (traj[:-1, 2] + traj[1:, 2]) * dt)
    assert np.max(np.abs(energy[1:] - energy[0] - work)) < 1e-5 * max(1.0, energy.max())


def test_agrees_with_solve_ivp_under_torque_profile() -> None:
    dt, n = 0.01, 500  # 5 s
    taus = 0.8 * np.sin(np.arange(n) * dt * 3.0) + 0.3 * np.cos(np.arange(n) * dt * 7.0)
    x0 = np.array([0.2, 0.6, 0.5, -1.0])
    traj = model.simulate(P, x0, taus, dt=dt, substeps=8)

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        k = min(int(t / dt + 1e-9), n - 1)
        return model.state_derivative(P, x, taus[k])

    reference = [x0]
    x = x0
    for k in range(n):  # restart at each torque switch so the reference sees no discontinuity
        sol = solve_ivp(rhs, (k * dt, (k + 1) * dt), x, method="DOP853", rtol=1e-10, atol=1e-12)
        x = sol.y[:, -1]
        reference.append(x)
    assert np.max(np.abs(np.asarray(reference)[:, :2] - traj[:, :2])) <= 1e-6


def test_damping_never_adds_energy() -> None:
    damped = P.replace(b1=0.01, b2=0.02, coulomb2=0.01)
    traj = model.simulate(damped, np.array([0.0, 0.5, 3.0, -2.0]), np.zeros(500), dt=0.01)
    energy = model.kinetic_energy(damped, traj)
    assert np.all(np.diff(energy) <= 1e-12)
    assert energy[-1] < 0.5 * energy[0]


def test_batch_equals_single_calls() -> None:
    taus = np.linspace(-2, 2, len(RNG_STATES))
    batch = model.step(P, RNG_STATES, taus, dt=0.01, substeps=4)
    singles = np.array([model.step(P, x, t, dt=0.01, substeps=4) for x, t in zip(RNG_STATES, taus, strict=True)])
    assert np.array_equal(batch, singles)
    acc_batch = model.accelerations(P, RNG_STATES, taus)
    assert np.array_equal(
        acc_batch, np.array([model.accelerations(P, x, t) for x, t in zip(RNG_STATES, taus, strict=True)])
    )
    out = np.empty(4)
    model.step_into(P.coefficients(), RNG_STATES[0].copy(), float(taus[0]), 0.01, 4, out)
    assert np.array_equal(out, batch[0])


def test_step_into_carries_a_torque_on_the_passive_joint() -> None:
    x, tau1, tau2 = np.array([0.3, 0.9, 1.5, -2.0]), 0.4, -0.15
    expected = rk4_step(P, x, tau1, tau2, 0.01, 8)
    out = np.empty(4)
    model.step_into(P.coefficients(), x, tau1, 0.01, 8, out, passive_torque=tau2)
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-12)
    # Without the passive torque the step differs by far more than rounding.
    assert np.max(np.abs(out - rk4_step(P, x, tau1, 0.0, 0.01, 8))) > 1e-4
    with pytest.warns(DeprecationWarning, match="step_into"):
        deprecated = model.step_generalized_into
    moved = np.empty(4)
    deprecated(P.coefficients(), x, tau1, tau2, 0.01, 8, moved)
    np.testing.assert_allclose(moved, expected, rtol=0, atol=1e-12)


def test_acceleration_polynomial_matches_torque_integration() -> None:
    """The planner's PFL integrator agrees with torque-driven RK4 under the torque that realises u(t)."""
    coeffs = np.array([0.0, 30.0, -60.0, 25.0])
    x0 = np.array([0.0, 0.5, 0.2, 0.0])
    final = model.integrate_acceleration_polynomial(P, x0, coeffs, period=1.0, n_steps=4000)
    x, dt = x0.copy(), 1e-4
    for k in range(10000):
        s = (k + 0.5) * dt
        u = np.polyval(coeffs[::-1], s)
        # Realise u with the PFL map at the midpoint state estimate: second order, accurate at this dt.
        mid = x + 0.5 * dt * model.state_derivative(P, x, model.torque_for_acceleration(P, x, u))
        x = model.step(P, x, model.torque_for_acceleration(P, mid, u), dt=dt, substeps=1)
    np.testing.assert_allclose(final, x, atol=2e-5)
    batch = model.integrate_acceleration_polynomial(P, np.stack([x0, x0]), np.stack([coeffs, 2 * coeffs]), 1.0, 400)
    assert batch.shape == (2, 4)
    samples = model.integrate_acceleration_polynomial(P, x0, coeffs, 1.0, 400, record_every=4)
    assert samples.shape == (101, 4)
    np.testing.assert_array_equal(samples[0], x0)


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("m1", 0.0, "m1"),
        ("m2", -1.0, "m2"),
        ("l1", math.nan, "l1"),
        ("lc2", 0.5, "lc2"),
        ("I2", 0.0, "I2"),
        ("I1", 1.0, "I1"),
        ("b2", -0.1, "b2"),
        ("coulomb2", math.inf, "coulomb2"),
    ],
)
def test_invalid_parameters_are_rejected(field: str, value: float, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        P.replace(**{field: value})


def test_integration_settings_are_validated() -> None:
    with pytest.raises(ValueError, match="dt"):
        model.step(P, np.zeros(4), 0.0, dt=0.0)
    with pytest.raises(ValueError, match="substeps"):
        model.step(P, np.zeros(4), 0.0, dt=0.01, substeps=0)
    with pytest.raises(ValueError, match="state"):
        model.step(P, np.zeros(3), 0.0, dt=0.01)


def test_uniform_rods_and_scaling() -> None:
    rods = ArmParameters.uniform_rods(m1=1.0, m2=0.4, l1=0.4, l2=0.25)
    assert rods.I2 == pytest.approx(0.4 * 0.25**2 / 12)
    assert rods.lc1 == pytest.approx(0.2)
    scaled = P.scaled(m2=1.1, I2=0.9)
    assert scaled.m2 == pytest.approx(0.55) and scaled.I2 == pytest.approx(P.I2 * 0.9)
    with pytest.raises(ValueError, match="unknown"):
        P.scaled(mass=2.0)


# --- The block integrator: RK4 itself, with the stage angles' sin and cos carried -------


@pytest.mark.parametrize(
    ("params", "tau2", "dt", "substeps", "speed"),
    [
        (P, 0.0, 0.01, 8, 4.0),  # the env's default: every shift inside the series' range
        (P.replace(b1=0.02, b2=0.01, coulomb2=0.02, coulomb_velocity=0.5), 0.0, 0.01, 8, 4.0),
        (P, 0.05, 0.01, 8, 4.0),  # a torque on the passive joint (perturbation wrappers)
        (P, 0.0, 0.2, 1, 8.0),  # shifts of up to 1.6 rad: the libm fallback
        (P, 0.0, 0.5, 1000, 8.0),  # the longest chain of carried sin and cos (1000 substeps)
    ],
)
def test_block_integrator_is_rk4(params: ArmParameters, tau2: float, dt: float, substeps: int, speed: float) -> None:
    rng = np.random.default_rng(7)
    for _ in range(20):
        x = np.concatenate([rng.uniform(-np.pi, np.pi, 2), rng.uniform(-speed, speed, 2)])
        tau = float(rng.uniform(-0.5, 0.5))
        expected = rk4_step(params, x, tau, tau2, dt, substeps)
        got = model.step_generalized(params, x, tau, tau2, dt, substeps)
        # Both are RK4 on Eq. (1); they differ only by rounding (the carried sin/cos are within
        # a few ulp, and the reference solves M ddq = rhs where the kernel eliminates ddq2).
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12 * max(1.0, float(np.abs(expected).max())))


def test_shifted_sine_and_cosine_match_libm() -> None:
    rng = np.random.default_rng(3)
    q = rng.uniform(-50.0, 50.0, 20000)
    d = rng.uniform(-model.TRIG_SHIFT_LIMIT, model.TRIG_SHIFT_LIMIT, q.size)
    got = np.array([_shifted_by_series(math.sin(a), math.cos(a), b) for a, b in zip(q, d, strict=True)])
    # The reference angle q + d is itself rounded (half an ulp of 50 is 3.6e-15).
    assert np.max(np.abs(got[:, 0] - np.sin(q + d))) < 1e-14
    assert np.max(np.abs(got[:, 1] - np.cos(q + d))) < 1e-14


def test_block_lanes_are_independent() -> None:
    # A block mixes arms inside and beyond the series' range (fast and slow passive links);
    # each arm's result must not depend on its neighbours, its block or its lane.
    rng = np.random.default_rng(11)
    n = 300  # several blocks and a remainder
    x = np.concatenate([rng.uniform(-np.pi, np.pi, (n, 2)), rng.uniform(-2.0, 2.0, (n, 2))], axis=1)
    x[::7, 3] = rng.uniform(300.0, 600.0, len(x[::7]))  # |h dq2| > TRIG_SHIFT_LIMIT at h = 1.25 ms
    tau = rng.uniform(-1.0, 1.0, n)
    batch = model.step(P, x, tau, 0.01, 8)
    reversed_batch = model.step(P, x[::-1], tau[::-1], 0.01, 8)[::-1]
    singles = np.array([model.step(P, xi, ti, 0.01, 8) for xi, ti in zip(x, tau, strict=True)])
    assert np.array_equal(batch, singles)
    assert np.array_equal(reversed_batch, singles)


def test_without_friction_one_acceleration_plan_traces_one_path_at_every_period() -> None:
    # u(s) = p(s) / T^2 in s = t / T: the arm has no gravity and no time scale of its own, so the
    # path in s is the same at every T and the speeds scale as 1 / T. Passive-joint friction has a
    # time scale (b2 dq2 against inertia ddq2), and the identity must break with it.
    rng = np.random.default_rng(11)
    coefficients = rng.uniform(-12.0, 12.0, 6)
    x0 = np.array([0.3, 1.1, 0.0, 0.0])

    def paths(params: ArmParameters) -> dict[float, np.ndarray]:
        return {
            T: model.integrate_acceleration_polynomial(params, x0, coefficients / T**2, T, 400, record_every=4)
            for T in (0.8, 2.0)
        }

    free = paths(ArmParameters())
    assert np.ptp(free[0.8][:, 1]) > 0.1  # the passive joint really moves
    np.testing.assert_allclose(free[0.8][:, :2], free[2.0][:, :2], rtol=0, atol=1e-9)
    np.testing.assert_allclose(0.8 * free[0.8][:, 2:], 2.0 * free[2.0][:, 2:], rtol=0, atol=1e-9)
    rubbing = paths(ArmParameters().replace(b2=0.02))
    assert np.max(np.abs(rubbing[0.8][:, 1] - rubbing[2.0][:, 1])) > 1e-4
