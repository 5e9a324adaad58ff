"""Planner, tracking and identification of the reference expert: exact-model checks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from underactuated2r import model as model_module
from underactuated2r.control.identification import HEstimator, InertiaEstimator, integral_regressors
from underactuated2r.control.planner import (
    CyclePlanner,
    PlannerConfig,
    basis_matrix,
    default_library,
    paper_family_coefficients,
    with_inertias,
)
from underactuated2r.model import ArmParameters, integrate_acceleration_polynomial, rollout_acceleration_polynomial_zoh
from underactuated2r.tasks import random_suite

PARAMS = ArmParameters()


@pytest.fixture(scope="module")
def planner() -> CyclePlanner:
    return CyclePlanner(PARAMS, 0.01, 5.0, library=default_library(PARAMS.H))


def test_basis_keeps_paper_boundary_conditions() -> None:
    m = basis_matrix(8)
    s = np.linspace(0.0, 1.0, 11)
    values = np.polynomial.polynomial.polyval(s, m.T)
    assert np.allclose(values[:, 0], 0.0) and np.allclose(values[:, -1], 0.0)
    assert np.linalg.matrix_rank(m) == 8
    # The paper's Eq. (33) has u(0) = u(1) = 0 and zero mean.
    c = paper_family_coefficients(1.0, -2.0, 3.0)
    assert abs(np.polynomial.polynomial.polyval(1.0, c)) < 1e-12
    assert abs(np.polynomial.polynomial.polyval(1.0, np.polynomial.polynomial.polyint(c))) < 1e-12


def test_one_cycle_rest_to_rest_on_exact_model(planner: CyclePlanner) -> None:
    x0 = np.array([0.0, 1.1, 0.0, 0.0])
    plan = planner.plan(x0, np.array([0.5, 0.8]))
    assert plan.success, plan.reason
    assert plan.peak_torque <= 0.95 * 5.0 + 1e-9
    # Re-execute the plan independently, at the env's own integration (8 substeps).
    coeffs = plan.coefficients @ basis_matrix(8) / plan.period**2
    states, _ = rollout_acceleration_polynomial_zoh(PARAMS, x0, coeffs, plan.period, 0.01, 8)
    end = states[-1]
    assert np.max(np.abs(end[:2] - [0.5, 0.8])) < 1e-6
    assert np.max(np.abs(end[2:])) < 1e-5
    # The continuous flow with the same acceleration lands within the ZOH discretisation error,
    # which is first order in dt / T: a shorter period has fewer control steps per cycle.
    cont = integrate_acceleration_polynomial(PARAMS, x0, coeffs, plan.period, 2000)
    assert np.max(np.abs(cont[:2] - [0.5, 0.8])) < 0.05 / plan.period


def test_residual_start_speed_is_removed(planner: CyclePlanner) -> None:
    x0 = np.array([0.5, 0.8, 0.02, -0.03])
    plan = planner.plan(x0, np.array([0.5, 0.8]))
    assert plan.success, plan.reason
    assert np.max(np.abs(plan.states[-1] - [0.5, 0.8, 0.0, 0.0])) < 1e-6


def test_eta_contracts_errors() -> None:
    pl = CyclePlanner(PARAMS, 0.01, 5.0, eta=0.5, library=default_library(PARAMS.H))
    x0 = np.array([0.0, 0.5, 0.0, 0.0])
    plan = pl.plan(x0, np.array([0.5, 0.8]))
    assert plan.success
    assert np.allclose(plan.states[-1, :2], [0.25, 0.65], atol=1e-6)


def test_period_is_stretched_under_a_small_torque_limit() -> None:
    pl = CyclePlanner(PARAMS, 0.01, 1.0, library=default_library(PARAMS.H))
    plan = pl.plan(np.array([0.0, 1.1, 0.0, 0.0]), np.array([0.5, 0.8]))
    assert plan.success and plan.period > 1.0
    assert plan.peak_torque <= 0.95 + 1e-9


def _lands_on_target(plan, x0: np.ndarray, target: np.ndarray) -> None:
    """Independently of the planner: the plan, executed at the env's integration, lands at rest on ``target``."""
    coeffs = plan.coefficients @ basis_matrix(8) / plan.period**2
    states, torques = rollout_acceleration_polynomial_zoh(PARAMS, x0, coeffs, plan.period, 0.01, 8)
    assert np.max(np.abs(np.cos(states[-1, :2] - target) - 1.0)) < 1e-10
    assert np.max(np.abs(states[-1, 2:])) < 1e-5
    assert np.max(np.abs(torques)) <= 5.0


# Development tasks (seed 501) near the folded arm, |theta2| > 2.3 rad, where the coarse search converges slowly.
FOLDED = random_suite(315, 501)


def test_the_search_extension_solves_what_the_plain_search_misses() -> None:
    task = FOLDED[314]
    x0, target = np.asarray(task.initial_state, float), np.asarray(task.target, float)
    library = default_library(PARAMS.H)
    plain = CyclePlanner(PARAMS, 0.01, 5.0, config=PlannerConfig(extension_iterations=0), library=library)
    extended = CyclePlanner(PARAMS, 0.01, 5.0, library=library)  # the default extension
    assert not plain.plan(x0, target).success
    plan = extended.plan(x0, target)
    assert plan.success and not plan.via, plan.reason
    _lands_on_target(plan, x0, target)


def test_a_retry_searches_longer_and_solves_what_the_first_search_missed() -> None:
    task = FOLDED[93]
    x0, target = np.asarray(task.initial_state, float), np.asarray(task.target, float)
    library = default_library(PARAMS.H)
    # Fresh planners draw the same random starts: only the retry's longer search differs.
    assert not CyclePlanner(PARAMS, 0.01, 5.0, library=library).plan(x0, target).success
    plan = CyclePlanner(PARAMS, 0.01, 5.0, library=library).plan(x0, target, retry=1)
    assert plan.success, plan.reason
    _lands_on_target(plan, x0, plan.goal[:2])


def test_retry_and_extension_are_validated() -> None:
    pl = CyclePlanner(PARAMS, 0.01, 5.0, library=None)
    with pytest.raises(ValueError, match="retry"):
        pl.plan(np.zeros(4), np.array([0.5, 0.8]), retry=-1)
    with pytest.raises(ValueError, match="extension_iterations"):
        PlannerConfig(extension_iterations=-1)


def test_solver_failure_is_reported_not_raised() -> None:
    cfg = PlannerConfig(max_iterations=1, n_random=2)
    pl = CyclePlanner(PARAMS, 0.01, 5.0, config=cfg, library=None)
    plan = pl.plan(np.array([0.0, 0.5, 0.0, 0.0]), np.array([1.0, 1.3]))
    assert not plan.success and plan.reason
    assert np.all(np.isnan(plan.coefficients))


@pytest.mark.parametrize(
    ("kwargs", "field"), [({"period": 0.0}, "period"), ({"eta": 1.0}, "eta"), ({"eta": -0.1}, "eta")]
)
def test_bad_planner_arguments(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(ValueError, match=field):
        CyclePlanner(PARAMS, 0.01, 5.0, **kwargs)


def _one_cycle(plant: ArmParameters) -> tuple[np.ndarray, np.ndarray]:
    pl = CyclePlanner(PARAMS, 0.01, 5.0, library=default_library(PARAMS.H))
    x0 = np.array([0.0, 0.5, 0.0, 0.0])
    plan = pl.plan(x0, np.array([0.5, 0.8]))
    coeffs = plan.coefficients @ basis_matrix(8) / plan.period**2
    return rollout_acceleration_polynomial_zoh(plant, x0, coeffs, plan.period, 0.01, 8)


def test_H_identification_from_one_noiseless_cycle() -> None:
    plant = PARAMS.scaled(m2=1.08, l1=0.93, lc2=1.05, I2=0.95)
    states, torques = _one_cycle(plant)
    y, g = integral_regressors(states, 0.01)
    assert np.allclose(y, -plant.H * g, atol=0.05 * np.max(np.abs(y)))
    est = HEstimator(PARAMS.H)
    assert abs(est.update(states, 0.01) / plant.H - 1.0) < 0.01
    inertia = InertiaEstimator(*PARAMS.coefficients()[[0, 2]])
    fit = inertia.update(states, torques, 0.01, plant.H)
    assert fit is not None and np.allclose(fit, plant.coefficients()[[0, 2]], rtol=0.01)
    model = with_inertias(PARAMS, plant.H, *fit)
    assert np.allclose(model.coefficients()[:3], plant.coefficients()[:3], rtol=0.01)


@pytest.mark.parametrize(("b2", "coulomb2"), [(1e-3, 1e-3), (1e-3, 0.0), (0.0, 1e-3), (3e-3, 5e-4)])
def test_passive_friction_identified_with_H_from_noiseless_cycles(b2: float, coulomb2: float) -> None:
    # The plans ignore the friction; the plant has it. Three 1 s cycles, as the expert with the
    # effort objective runs them (the estimator is under test here, not the choice of period).
    plant = PARAMS.replace(b2=b2, coulomb2=coulomb2)
    d = PARAMS.coefficients()[2]
    config = PlannerConfig(objective="effort")
    planner = CyclePlanner(PARAMS, 0.01, 5.0, config=config, library=default_library(PARAMS.H, objective="effort"))
    est = HEstimator(PARAMS.H, friction=True, coulomb_velocity=PARAMS.coulomb_velocity)
    for x0, target in [((0.0, 0.5), (0.5, 0.8)), ((0.3, -0.9), (-0.2, -0.4)), ((1.0, 2.0), (1.4, 1.2))]:
        start = np.array([*x0, 0.0, 0.0])
        plan = planner.plan(start, np.array(target))
        coefficients = plan.coefficients @ basis_matrix(8) / plan.period**2
        states, _ = rollout_acceleration_polynomial_zoh(plant, start, coefficients, plan.period, 0.01, 8)
        est.update(states, 0.01, plan.states, PARAMS.H, (0.0, 0.0))
    assert est.estimate == pytest.approx(plant.H, rel=1e-3)
    beta, gamma = est.friction_estimate
    assert beta == pytest.approx(b2 / d, abs=0.1 * 0.0667)
    assert gamma == pytest.approx(coulomb2 / d, abs=0.1 * 0.0667)


def test_friction_fit_is_off_by_default_and_implausible_friction_is_rejected() -> None:
    states, _ = _one_cycle(PARAMS.replace(b2=0.05))  # beta = 3.3 /s: beyond max_friction = 2
    plain = HEstimator(PARAMS.H)
    plain.update(states, 0.01)
    assert plain.friction_estimate == (0.0, 0.0)
    est = HEstimator(PARAMS.H, friction=True)
    est.update(states, 0.01)
    assert est.friction_estimate == (0.0, 0.0) and "implausible" in est.last_fault
    with pytest.raises(ValueError, match="max_friction"):
        HEstimator(PARAMS.H, friction=True, max_friction=0.0)


def test_H_estimator_rejects_nonsense() -> None:
    est = HEstimator(PARAMS.H)
    states, _ = _one_cycle(PARAMS.scaled(l1=4.0, lc2=1.0))  # H four times nominal: outside the clamp
    est.update(states, 0.01)
    assert est.estimate == PARAMS.H and "nominal" in est.last_fault


def test_library_cache_key_covers_version_and_source(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    import underactuated2r
    from underactuated2r.control import planner as planner_module

    files = planner_module.library_source_files()
    model_file = Path(model_module.__file__).resolve()
    assert Path(planner_module.__file__).resolve() in [f.resolve() for f in files]
    assert model_file in [f.resolve() for f in files]
    key = planner_module.library_cache_key(1.5, 8, 60)
    assert key == planner_module.library_cache_key(1.5, 8, 60)
    assert key != planner_module.library_cache_key(1.5 * 1.01, 8, 60)
    monkeypatch.setattr(underactuated2r, "__version__", underactuated2r.__version__ + ".post1")
    assert planner_module.library_cache_key(1.5, 8, 60) != key
    monkeypatch.undo()
    assert planner_module.library_cache_key(1.5, 8, 60) == key
    # Stand-in copies of the hashed sources: editing one byte of one of them changes the key.
    copies = []
    for i, f in enumerate(files):
        copy = tmp_path / f"{i}_{f.name}"
        copy.write_bytes(f.read_bytes())
        copies.append(copy)
    monkeypatch.setattr(planner_module, "library_source_files", lambda: copies)
    before = planner_module.library_cache_key(1.5, 8, 60)
    copies[-1].write_bytes(copies[-1].read_bytes() + b"\n# changed\n")
    assert planner_module.library_cache_key(1.5, 8, 60) != before
    monkeypatch.setattr(planner_module, "LIBRARY_SCHEMA", planner_module.LIBRARY_SCHEMA + 1)
    assert planner_module.library_cache_key(1.5, 8, 60) != before


@pytest.mark.parametrize(
    ("variables", "expected"),
    [
        ({"UNDERACTUATED2R_CACHE": "{tmp}/explicit", "XDG_CACHE_HOME": "{tmp}/xdg"}, "{tmp}/explicit"),
        ({"XDG_CACHE_HOME": "{tmp}/xdg"}, "{tmp}/xdg/underactuated2r"),
        ({"XDG_CACHE_HOME": "relative/xdg"}, "{home}/.cache/underactuated2r"),
        ({}, "{home}/.cache/underactuated2r"),
    ],
)
def test_library_cache_root_follows_the_environment(
    variables: dict[str, str], expected: str, monkeypatch: pytest.MonkeyPatch, tmp_path
) -> None:
    from underactuated2r.control.planner import library_cache_path, library_cache_root

    home = tmp_path / "home"
    monkeypatch.setenv("HOME", str(home))
    for name in ("UNDERACTUATED2R_CACHE", "XDG_CACHE_HOME"):
        monkeypatch.delenv(name, raising=False)
    for name, value in variables.items():
        monkeypatch.setenv(name, value.format(tmp=tmp_path))
    want = Path(expected.format(tmp=tmp_path, home=home))
    assert library_cache_root() == want
    assert library_cache_path("abc").parent == want and "abc" in library_cache_path("abc").name


def test_a_library_build_says_so_once_and_the_next_call_loads_it(
    monkeypatch: pytest.MonkeyPatch, tmp_path, capsys: pytest.CaptureFixture[str]
) -> None:
    from underactuated2r.control import planner as planner_module

    monkeypatch.setenv("UNDERACTUATED2R_CACHE", str(tmp_path / "cache"))
    builds = []

    def tiny_build(params: ArmParameters, **kwargs: object) -> planner_module.SolutionLibrary:
        builds.append(params.H)
        rng = np.random.default_rng(0)
        grid = np.linspace(0.0, np.pi, 3), np.linspace(-1.0, 1.0, 3)
        return planner_module.SolutionLibrary(params.H, *grid, rng.normal(size=(3, 3, 3, 8)))

    monkeypatch.setattr(planner_module, "build_library", tiny_build)
    build_once = planner_module.default_library.__wrapped__  # past the in-memory cache: the disk cache only
    first = build_once(1.25, 8, 60)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "building" in err[0]
    path = planner_module.library_cache_path(planner_module.library_cache_key(1.25, 8, 60))
    assert str(path) in err[0] and path.is_file()
    second = build_once(1.25, 8, 60)
    assert capsys.readouterr().err == "" and builds == [pytest.approx(1.25)]
    np.testing.assert_array_equal(second.coefficients, first.coefficients)
