"""Property-based tests of the physics and the error wrapping, with hypothesis.

Two envelopes of valid parameter sets. The wide one (masses 0.05-5 kg, lengths 0.05-1 m,
centres of mass anywhere in [0.1, 0.9] of the link, inertias from 2 % of their upper
bound, friction up to what the env's stiffness check accepts) is for finiteness. The lab
one (each mass and length 0.5-2x the default arm, centres of mass in [0.25, 0.75] of the
link, inertias from 20 % of their bound) is for the conservation laws: in the wide one, a
tiny first link under a long second one has internal modes fast enough that RK4's
truncation error at the env's 1.25 ms substep, not the physics, sets the drift.
Runs are derandomized, with no example database, so the suite is deterministic.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import underactuated2r  # noqa: F401  (registers the env)
from underactuated2r import model
from underactuated2r.metrics import joint_errors, wrap_angle
from underactuated2r.model import ArmParameters

SETTINGS = settings(
    max_examples=60, deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow]
)
DT, SUBSTEPS = 0.01, 8


@st.composite
def arms(draw: st.DrawFn, friction: bool = False, wide: bool = False) -> ArmParameters:
    masses, lengths = ((0.05, 5.0), (0.05, 1.0)) if wide else ((0.25, 1.0), (0.15, 0.6))
    com, inertia = ((0.1, 0.9), (0.02, 1.0)) if wide else ((0.25, 0.75), (0.2, 1.0))
    m1, m2 = draw(st.floats(*masses)), draw(st.floats(*masses))
    l1, l2 = draw(st.floats(*lengths)), draw(st.floats(*lengths))
    lc1, lc2 = l1 * draw(st.floats(*com)), l2 * draw(st.floats(*com))
    inertia1 = m1 * max(lc1, l1 - lc1) ** 2 * draw(st.floats(*inertia))
    inertia2 = m2 * max(lc2, l2 - lc2) ** 2 * draw(st.floats(*inertia))
    params = ArmParameters(m1=m1, m2=m2, l1=l1, l2=l2, lc1=lc1, lc2=lc2, I1=inertia1, I2=inertia2)
    if not friction:
        return params
    # Friction as a fraction of what RK4 tolerates at the env's substep, so every draw is one the env accepts.
    unit = model.friction_stiffness(params.replace(b1=1.0, b2=1.0, coulomb2=0.01), DT, SUBSTEPS)
    scale = draw(st.floats(0.0, 1.0)) * model.RK4_STIFFNESS_LIMIT / unit
    return params.replace(
        b1=scale * draw(st.floats(0.0, 1.0)),
        b2=scale * draw(st.floats(0.0, 1.0)),
        coulomb2=0.01 * scale * draw(st.floats(0.0, 1.0)),
    )


angles = st.floats(-1e3, 1e3)
speeds = st.floats(-20.0, 20.0)
states = st.tuples(angles, angles, speeds, speeds).map(np.array)


def fine_substeps(params: ArmParameters, x0: np.ndarray) -> int:
    """RK4 substeps per 10 ms for which the integrator's own error is far below the tolerances below.

    The conservation laws are the physics' property; the integrator only approximates
    them, with an error ~ (h omega)^4. The fastest rate is bounded through the conserved
    energy: no speed exceeds sqrt(2 E / lambda_min(M)), and the passive link turns at up
    to (2 + H) times that.
    """
    m = model.mass_matrix(params, np.arccos(np.linspace(-1.0, 1.0, 201)))
    lam = float(np.min(np.linalg.eigvalsh(m)[:, 0]))
    speed = math.sqrt(2.0 * float(model.kinetic_energy(params, x0)) / lam) + 1.0
    return int(np.clip(math.ceil(DT * (2.0 + params.H) * speed / 0.02), SUBSTEPS, 1000))


def max_torque(params: ArmParameters) -> float:
    """A torque that gives at most ~200 rad/s^2 on joint 1: a strong motor for this arm, whatever its size."""
    a, b, d = params.coefficients()[:3]
    return 200.0 * (a - d - b * b / d)


@SETTINGS
@given(
    params=arms(friction=True, wide=True), x0=states, actions=st.lists(st.floats(-1.0, 1.0), min_size=1, max_size=100)
)
def test_valid_parameters_states_and_actions_never_give_a_non_finite_state(params, x0, actions) -> None:
    model.validate_friction_stiffness(params, DT, SUBSTEPS)
    tau = max_torque(params) * np.asarray(actions)
    trajectory = model.simulate(params, x0, tau, DT, SUBSTEPS)
    assert np.all(np.isfinite(trajectory))
    np.testing.assert_array_equal(trajectory[0], x0)


@SETTINGS
@given(params=arms(), x0=states)
def test_without_torque_or_friction_energy_and_momentum_are_conserved(params, x0) -> None:
    # 1 s; relative to the energy and momentum scales of the state.
    trajectory = model.simulate(params, x0, np.zeros(100), DT, fine_substeps(params, x0))
    energy = model.kinetic_energy(params, trajectory)
    momentum = model.angular_momentum(params, trajectory)
    scale_e = max(float(energy[0]), 1e-12)
    scale_l = max(
        float(np.max(np.abs(momentum))), float(np.sum(params.coefficients()[:3]) * np.max(np.abs(x0[2:]))), 1e-12
    )
    assert np.max(np.abs(energy - energy[0])) <= 1e-6 * scale_e
    assert np.max(np.abs(momentum - momentum[0])) <= 1e-7 * scale_l


@SETTINGS
@given(params=arms(friction=True), x0=states)
def test_with_friction_kinetic_energy_never_increases_at_zero_torque(params, x0) -> None:
    trajectory = model.simulate(params, x0, np.zeros(100), DT, fine_substeps(params, x0))
    energy = model.kinetic_energy(params, trajectory)
    # Per step: dissipation, up to the integrator's conservation error of the frictionless case.
    assert np.all(np.diff(energy) <= 1e-7 * max(float(energy[0]), 1e-12))


@SETTINGS
@given(params=arms(wide=True), x0=states, tau=st.floats(-1.0, 1.0))
def test_the_env_step_is_the_model_step(params, x0, tau) -> None:
    # The batched, single and generalised kernels are one physics.
    t = max_torque(params) * tau
    single = model.step(params, x0, t, DT, SUBSTEPS)
    np.testing.assert_array_equal(model.step(params, x0[None], t, DT, SUBSTEPS)[0], single)
    np.testing.assert_array_equal(model.step_generalized(params, x0, t, 0.0, DT, SUBSTEPS), single)


finite_angles = st.floats(allow_nan=False, allow_infinity=False, min_value=-1e12, max_value=1e12)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(angle=finite_angles)
def test_wrapping_lands_in_range_and_differs_by_whole_turns(angle: float) -> None:
    wrapped = wrap_angle(angle)
    assert isinstance(wrapped, float) and -math.pi <= wrapped < math.pi
    turns = (angle - wrapped) / (2 * math.pi)
    # Exact up to the rounding of the angle itself (a 1e12 rad angle carries ~1e-4 rad of it).
    assert abs(turns - round(turns)) <= 1e-15 * max(1.0, abs(angle)) * 10
    array = wrap_angle(np.array([angle, angle]))
    assert isinstance(array, np.ndarray) and np.all(array == wrapped)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(target=st.floats(-50.0, 50.0), theta=st.floats(-50.0, 50.0), turns=st.integers(-5, 5))
def test_joint_errors_are_the_shortest_way_round_and_ignore_whole_turns(target, theta, turns) -> None:
    e = joint_errors([theta, theta, 0.0, 0.0], [target, target])
    assert np.all((-math.pi <= e) & (e < math.pi))
    assert math.isclose(math.cos(e[0]), math.cos(target - theta), abs_tol=1e-9)
    assert math.isclose(math.sin(e[0]), math.sin(target - theta), abs_tol=1e-9)
    shifted = joint_errors([theta + 2 * math.pi * turns, theta, 0.0, 0.0], [target, target])
    assert abs(math.remainder(shifted[0] - e[0], 2 * math.pi)) <= 1e-9
