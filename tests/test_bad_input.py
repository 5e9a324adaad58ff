"""Bad input anywhere in the package raises ``ValueError`` whose message names the field and what is allowed."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import underactuated2r  # noqa: F401  (registers the env)
from underactuated2r import SteeringExpert, model
from underactuated2r.control import PaperSchemeController
from underactuated2r.model import ArmParameters

TASK = {"initial_state": [0.0, 1.1], "target": [0.5, 0.8]}


@pytest.fixture
def env() -> gym.Env:
    e = gym.make("Underactuated2R-v0")
    e.reset(seed=0, options=TASK)
    return e


@pytest.mark.parametrize(
    ("action", "message"),
    [
        (np.array([np.nan]), r"action must be finite \(nominal range \[-1, 1\]\), got nan"),
        (np.array([np.inf]), r"action must be finite .* got inf"),
        (np.array([-np.inf], dtype=np.float32), r"action must be finite .* got -inf"),
        (np.zeros(2), r"action must have shape \(1,\), got shape \(2,\)"),
        (np.zeros((1, 1)), r"action must have shape \(1,\), got shape \(1, 1\)"),
        (np.float32(0.3), r"action must have shape \(1,\), got shape \(\)"),
        ("left", r"action must be a numeric array of shape \(1,\)"),
        (None, r"action must (be a numeric array|have shape)"),
    ],
)
def test_bad_actions_name_the_problem_and_leave_the_state(env: gym.Env, action: object, message: str) -> None:
    before = env.unwrapped.state
    with pytest.raises(ValueError, match=message):
        env.step(action)
    np.testing.assert_array_equal(env.unwrapped.state, before)


def test_bad_vector_actions_name_the_envs() -> None:
    vec = gym.make_vec("Underactuated2R-v0", num_envs=3, vectorization_mode="vector_entry_point")
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"env\(s\) \[1\] are not"):
        vec.step(np.array([[0.0], [np.nan], [0.0]]))
    with pytest.raises(ValueError, match=r"actions must have shape \(3, 1\), got \(3,\)"):
        vec.step(np.zeros(3))


@pytest.mark.parametrize(
    "obs",
    [np.zeros(11), np.zeros(13), np.zeros((1, 11)), np.zeros((12, 1)), np.zeros(0), np.zeros((1, 1, 12))],
)
def test_observations_of_the_wrong_shape_name_the_shape(obs: np.ndarray) -> None:
    expert = SteeringExpert()
    shape = str(obs.shape).replace("(", r"\(").replace(")", r"\)")
    with pytest.raises(ValueError, match=rf"observation must have shape \(12,\) or \(1, 12\), got {shape}$"):
        expert.predict(obs)
    with pytest.raises(ValueError, match=r"(observation must have shape|batch of \d+ observations)"):
        PaperSchemeController(ArmParameters(), 0.01, 5.0).predict(obs)


def test_a_batch_of_several_observations_is_refused_by_the_stateful_expert() -> None:
    with pytest.raises(ValueError, match="stateful and drives one env; got a batch of 2 observations"):
        SteeringExpert().predict(np.zeros((2, 12)))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"m2": 0.0}, r"ArmParameters.m2 must be > 0, got 0.0"),
        ({"m1": -1.0}, r"ArmParameters.m1 must be > 0"),
        ({"l1": math.nan}, r"ArmParameters.l1 must be finite, got nan"),
        ({"I2": math.inf}, r"ArmParameters.I2 must be finite"),
        ({"lc2": 0.5}, r"ArmParameters.lc2 must lie in \[0, l2\] = \[0, 0.3\], got 0.5"),
        ({"lc2": 0.0}, r"ArmParameters.lc2 must be > 0"),
        ({"I1": 1.0}, r"ArmParameters.I1 must lie in \(0, m1 \* max\(lc1, l1 - lc1\)\^2\]"),
        ({"I2": 0.0}, r"ArmParameters.I2 must lie in \(0,"),
        ({"b2": -0.1}, r"ArmParameters.b2 must be >= 0, got -0.1"),
        ({"coulomb2": -1e-3}, r"ArmParameters.coulomb2 must be >= 0"),
        ({"coulomb_velocity": 0.0}, r"ArmParameters.coulomb_velocity must be > 0"),
        ({"m2": "heavy"}, r"ArmParameters.m2 must be a real number, got 'heavy'"),
        ({"m2": True}, r"ArmParameters.m2 must be a real number, got True"),
    ],
)
def test_bad_parameters_name_the_field_and_range(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ArmParameters(**kwargs)
    with pytest.raises(ValueError, match=message):
        gym.make("Underactuated2R-v0", **kwargs)


def test_bad_scale_factors_name_the_field() -> None:
    with pytest.raises(ValueError, match=r"unknown field\(s\) \['mass'\]"):
        ArmParameters().scaled(mass=1.1)
    with pytest.raises(ValueError, match=r"ArmParameters.m2 must be > 0"):
        ArmParameters().scaled(m2=-1.0)
    with pytest.raises(ValueError, match=r"ArmParameters.l1 must be finite"):
        ArmParameters().scaled(l1=math.nan)


def test_friction_too_stiff_for_the_integrator_is_rejected_with_a_remedy() -> None:
    with pytest.raises(ValueError, match=r"too stiff for RK4 .* use substeps >= \d+"):
        gym.make("Underactuated2R-v0", b2=50.0)
    gym.make("Underactuated2R-v0", b2=50.0, substeps=200)  # the remedy the message names works
    with pytest.raises(ValueError, match="too stiff"):
        gym.make("Underactuated2R-v0").unwrapped.set_params(ArmParameters(b1=500.0))


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (
            {"goal": [0.0, 1.0]},
            r"unknown reset option\(s\) \['goal'\]; allowed: \['allow_singular', 'initial_state', 'target'\]",
        ),
        ({"seed": 3}, r"unknown reset option\(s\) \['seed'\]"),
        ([("target", [0.5, 0.8])], r"reset options must be a dict, got list"),
        ({"target": [0.0, math.pi / 2]}, r"target theta2 = 1.5708 rad lies within singular_margin = 0.2 rad"),
        (
            {"target": [0.0, -math.pi + 0.1]},
            r"singular set theta2 = k\*pi/2; allowed: distance to k\*pi/2 >= singular_margin",
        ),
        ({"target": [0.0, np.nan]}, r"target must be finite"),
        ({"target": [0.0, 1.0, 2.0]}, r"target must have 2 elements, got 3"),
        ({"initial_state": [0.0, 1.0, math.inf, 0.0]}, r"initial_state must be finite"),
        ({"initial_state": [0.0, 1.0, 1e3, 0.0]}, r"initial_state speeds must lie in \[-100.0, 100.0\] rad/s"),
    ],
)
def test_bad_reset_options_name_the_key(options: object, message: str) -> None:
    env = gym.make("Underactuated2R-v0")
    with pytest.raises(ValueError, match=message):
        env.reset(seed=0, options=options)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"dt": 0.0}, r"dt must be a finite number in \(0, 1\], got 0.0"),
        ({"dt": -0.01}, r"dt must be a finite number in \(0, 1\], got -0.01"),
        ({"dt": math.inf}, r"dt must be a finite number in \(0, 1\]"),
        ({"substeps": 0}, r"substeps must be an integer in \[1, 1000\], got 0"),
        ({"substeps": -4}, r"substeps must be an integer in \[1, 1000\], got -4"),
        ({"substeps": 2.5}, r"substeps must be an integer in \[1, 1000\], got 2.5"),
    ],
)
def test_bad_integration_settings_name_the_field(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        gym.make("Underactuated2R-v0", **kwargs)
    with pytest.raises(ValueError, match=message):
        model.step(ArmParameters(), np.zeros(4), 0.0, kwargs.get("dt", 0.01), kwargs.get("substeps", 8))


@pytest.mark.parametrize(
    ("state", "message"),
    [(np.zeros(3), r"state must have shape \(4,\) or \(N, 4\), got \(3,\)"), (np.zeros((2, 2, 4)), r"got \(2, 2, 4\)")],
)
def test_bad_model_states_name_the_shape(state: np.ndarray, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        model.accelerations(ArmParameters(), state, 0.0)


def test_an_unknown_policy_path_in_the_cli_exits_2_and_names_it(capsys: pytest.CaptureFixture[str], tmp_path) -> None:
    from underactuated2r import cli

    if "rollout" not in cli.build_parser()._subparsers._group_actions[0].choices:  # type: ignore[union-attr]
        pytest.skip("the CLI has no rollout subcommand")
    missing = tmp_path / "no_such_agent" / "model.zip"
    assert cli.main(["rollout", "--policy", str(missing), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert str(missing) in err and "no such file" in err
