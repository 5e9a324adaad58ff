"""The MPC baseline: the shared harness scores it like any policy, and it reaches the target."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("casadi")

from underactuated2r import ENV_ID
from underactuated2r.control.mpc import MPCController, MPCWeights
from underactuated2r.evaluation import evaluate_policy
from underactuated2r.tasks import paper_cases

CASE2 = paper_cases()[1]


def test_mpc_reaches_paper_case2_through_the_harness() -> None:
    # 0.8 s covers T* (0.40 s) with margin; the default weights converge there in about 0.45 s.
    result = evaluate_policy(MPCController.from_env, [CASE2], max_steps=80)
    record = result.records[0]
    assert record.metrics.success, record.metrics
    assert record.metrics.convergence_time < 0.7
    assert record.metrics.peak_torque <= 5.0 + 1e-6
    d = record.diagnostics
    assert d["solve_times"] and all(t > 0 for t in d["solve_times"])
    assert np.isfinite(d["initial_plan_time"]) and d["initial_plan_status"]
    assert sum(d["statuses"].values()) == len(d["solve_times"])


def test_predict_interface_and_reset() -> None:
    env = gym.make(ENV_ID)
    controller = MPCController.from_env(env)
    assert controller.n_intervals == 50 and controller.horizon == pytest.approx(1.0)
    obs, _ = env.reset(options=CASE2.options())
    action, state = controller.predict(obs[None], episode_start=np.array([True]))
    assert action.shape == (1, 1) and action.dtype == np.float32 and state is None
    assert -1.0 <= float(action[0, 0]) <= 1.0
    assert len(controller.diagnostics["solve_times"]) == 1
    # Inside the hold band there is nothing to solve: zero torque, no new solve.
    at_target, _ = env.reset(options={"initial_state": [*CASE2.target, 0.0, 0.0], "target": list(CASE2.target)})
    controller.reset()
    action, _ = controller.predict(at_target)
    assert float(action[0]) == 0.0
    assert controller.diagnostics["solve_times"] == [] and controller.diagnostics["hold_steps"] == 1
    env.close()


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"horizon": 0.0}, "horizon"),
        ({"interval_steps": 0}, "interval_steps"),
        ({"replan_every": 3}, "replan_every"),
        ({"horizon": 0.02, "replan_every": 8}, "horizon"),
        ({"terminal": "soft"}, "terminal"),
        ({"hold_position_tolerance": -1.0}, "hold_position_tolerance"),
        ({"params": "arm"}, "params"),
        ({"torque_limit": 0.0}, "torque_limit"),
    ],
)
def test_bad_arguments_raise_value_error_naming_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        MPCController(**kwargs)


def test_weights_are_validated() -> None:
    with pytest.raises(ValueError, match=r"MPCWeights\.torque"):
        MPCWeights(torque=-1.0)
