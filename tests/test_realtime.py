"""Real-time planning of the reference expert: bounded work per call, determinism, agreement with the synchronous path."""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import underactuated2r  # noqa: F401  (registers the env)
from underactuated2r import SteeringExpert
from underactuated2r.control import expert as expert_module
from underactuated2r.control.planner import (
    ITERATION_OVERHEAD_WORK,
    CyclePlan,
    CyclePlanner,
    PlannerConfig,
    PlanningWork,
    ShootingProblem,
    basis_matrix,
    default_library,
    with_H,
)
from underactuated2r.model import ArmParameters, rollout_acceleration_polynomial_zoh
from underactuated2r.tasks import Task, paper_cases, random_suite

PARAMS = ArmParameters()
CASE1 = paper_cases()[0]
# A tuning task (seed < 10_000) whose first plans stop at intermediate targets on the exact model.
VIA_TASK = random_suite(39, 3000)[38]
# The most work one call may add beyond its budget: one kernel call of one row, and one iteration's algebra.
EXACT = ShootingProblem(PARAMS, 0.01, 4, 8, 1.0)
OVERSHOOT = EXACT.call_cost + EXACT.row_cost + ITERATION_OVERHEAD_WORK


def drive(
    expert: SteeringExpert,
    task: Task,
    steps: int,
    env_kwargs: dict[str, Any] | None = None,
    inspect: Any = None,
) -> dict[str, Any]:
    """Run ``steps`` steps; returns the states (steps + 1, 4), torques, modes and the work of every call."""
    env = gym.make("Underactuated2R-v0", **(env_kwargs or {}))
    obs, info = env.reset(seed=0, options=task.options())
    expert.reset()
    states, torques, modes, work = [info["state"]], [], [], []
    for k in range(steps):
        action, _ = expert.predict(obs)
        assert np.isfinite(action[0]) and abs(float(action[0])) <= 1.0
        modes.append(expert.diagnostics["mode"])
        work.append(expert.diagnostics["step_work"])
        if inspect is not None:
            inspect(k, expert)
        obs, _, _, _, info = env.step(action)
        states.append(info["state"])
        torques.append(info["torque"])
    env.close()
    return {"states": np.asarray(states), "torques": np.asarray(torques), "modes": modes, "work": np.asarray(work)}


def make_expert(**kwargs: Any) -> SteeringExpert:
    """The real-time expert unless ``realtime=False`` is passed (synchronous is the default)."""
    return SteeringExpert(params=PARAMS, horizon_steps=1000, **{"realtime": True, **kwargs})


def test_an_incremental_plan_is_the_synchronous_plan() -> None:
    library = default_library(PARAMS.H)
    budget = 2e5
    starts = [
        (np.array([0.0, 1.1, 0.0, 0.0]), np.array([0.5, 0.8])),
        (np.array([0.3, -0.7, 0.2, -0.4]), np.array([-0.2, 0.4])),
        (np.array([1.0, 2.9, 0.0, 0.0]), np.array([1.0005, 2.8996])),
    ]
    for seed, (x0, target) in enumerate(starts):
        reference = CyclePlanner(PARAMS, 0.01, 5.0, library=library, seed=seed).plan(x0, target)
        work = PlanningWork(budget)
        steps = CyclePlanner(PARAMS, 0.01, 5.0, library=library, seed=seed).plan_steps(x0, target, work=work)
        while True:
            work.start_call()
            try:
                next(steps)
            except StopIteration as stop:
                plan = stop.value
                break
        assert work.calls >= 5, "the plan was not spread over calls"
        assert work.peak <= budget + OVERSHOOT
        assert plan.success == reference.success and plan.reason == reference.reason
        for name in ("coefficients", "states", "torques"):
            assert np.array_equal(getattr(plan, name), getattr(reference, name)), name
        assert (plan.iterations, plan.candidates, plan.period) == (
            reference.iterations,
            reference.candidates,
            reference.period,
        )


def test_predict_never_runs_a_whole_plan(monkeypatch: pytest.MonkeyPatch) -> None:
    rt = make_expert()

    def synchronous(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("the real-time expert ran a whole plan in one call")

    monkeypatch.setattr(rt.planner, "plan", synchronous)
    run = drive(rt, CASE1, 130)
    budget = rt.planning_budget * 1e6
    assert run["work"].max() <= budget + OVERSHOOT
    assert rt.diagnostics["max_step_work"] == run["work"].max()
    first = rt.diagnostics["cycles"][0]
    assert first["success"] and first["plan_steps"] >= 3 and first["plan_work"] >= 2 * budget
    delay = round(first["start_time"] / rt.dt)
    assert run["modes"][:delay] == ["plan"] * delay and run["modes"][delay] == "steer"
    assert np.all(run["torques"][:delay] == 0.0)  # the arm starts at rest and is held there


def test_the_gains_of_a_long_plan_are_spread_over_calls() -> None:
    # At 0.5 N m the period stretches to about 2 s: the Riccati recursion alone is several budgets of work.
    rt = SteeringExpert(params=PARAMS, horizon_steps=1000, realtime=True, torque_limit=0.5)
    run = drive(rt, CASE1, 400, env_kwargs={"torque_limit": 0.5})
    first = rt.diagnostics["cycles"][0]
    assert first["success"] and first["period"] >= 1.5
    budget = rt.planning_budget * 1e6
    steps = round(first["period"] / rt.dt)
    assert steps * expert_module.RICCATI_STEP_WORK > 2 * budget
    linearisation = steps * 40.0 * 4 * expert_module.BLOCK_EVALUATION_NS
    # One kernel call of one row at the longest period solved (the plan's own: the re-solves run at or below it).
    long_row = ShootingProblem(PARAMS, 0.01, 4, 8, first["period"])
    overshoot = long_row.call_cost + long_row.row_cost + ITERATION_OVERHEAD_WORK
    assert run["work"].max() <= budget + max(overshoot, expert_module.RICCATI_STEP_WORK, linearisation)


def test_the_first_cycle_is_the_synchronous_cycle_delayed() -> None:
    sync = drive(make_expert(realtime=False), CASE1, 101)
    rt_expert = make_expert()
    rt = drive(rt_expert, CASE1, 220)
    delay = round(rt_expert.diagnostics["cycles"][0]["start_time"] / rt_expert.dt)
    assert delay > 0
    assert np.all(rt["states"][: delay + 1] == rt["states"][0])
    assert np.array_equal(rt["states"][delay : delay + 102], sync["states"])
    assert np.array_equal(rt["torques"][delay : delay + 101], sync["torques"])
    assert sync["modes"][0] == "steer" and not sync["work"].any()


def test_the_trajectory_does_not_depend_on_timing(monkeypatch: pytest.MonkeyPatch) -> None:
    first = drive(make_expert(), CASE1, 150)
    advance = expert_module._PlanJob.advance

    def slow(self: Any) -> None:
        time.sleep(0.002)  # a slow or busy machine
        advance(self)

    monkeypatch.setattr(expert_module._PlanJob, "advance", slow)
    second = drive(make_expert(), CASE1, 150)
    assert np.array_equal(first["states"], second["states"])
    assert np.array_equal(first["torques"], second["torques"])


def test_the_next_cycle_is_planned_ahead_and_starts_on_time() -> None:
    rt = make_expert()
    starts: dict[int, Any] = {}

    def keep_plans(k: int, e: SteeringExpert) -> None:
        if e.diagnostics["mode"] == "steer" and e._k == 1:
            starts[len(e.diagnostics["cycles"])] = (e._plan, e._cycle_states[0].copy(), e.model())

    run = drive(rt, VIA_TASK, 400, inspect=keep_plans)
    cycles = rt.diagnostics["cycles"]
    assert len(cycles) >= 2 and cycles[0]["via"]
    second = cycles[1]
    assert second["planned_ahead"] and second["refined"]
    assert second["start_time"] == pytest.approx(cycles[0]["start_time"] + cycles[0]["period"], abs=1e-9)
    # Independently: the refined plan, executed on the model from the measured state, lands on its goal.
    plan, measured, model = starts[2]
    x0 = plan.states[0]
    assert np.allclose(np.cos(x0[:2] - measured[:2]), 1.0) and np.array_equal(x0[2:], measured[2:])
    coefficients = plan.coefficients @ basis_matrix(plan.coefficients.size) / plan.period**2
    states, torques = rollout_acceleration_polynomial_zoh(model, x0, coefficients, plan.period, 0.01, 4)
    end = states[-1] - plan.goal
    end[2:] *= plan.period
    assert np.linalg.norm(end) <= rt.refine_tolerance
    assert np.max(np.abs(torques)) <= 5.0
    assert np.all(np.isfinite(run["states"]))


def test_a_plan_made_ahead_uses_the_H_identified_at_the_cycle_end() -> None:
    plant = with_H(PARAMS, 1.02 * PARAMS.H)
    rt = make_expert(eta=0.5)
    seen: list[float] = []

    def estimate_at_start(k: int, e: SteeringExpert) -> None:
        if e.diagnostics["mode"] == "steer" and e._k == 1 and len(e.diagnostics["cycles"]) == 2:
            seen.append(e.H_estimate)

    drive(rt, CASE1, 260, env_kwargs={"params": plant}, inspect=estimate_at_start)
    first, second = rt.diagnostics["cycles"][:2]
    assert first["H_used"] == PARAMS.H  # the plan ahead was requested on this H
    assert second["planned_ahead"] and second["refined"]
    assert second["H_used"] == pytest.approx(seen[0], rel=1e-12) and seen[0] != PARAMS.H
    assert abs(second["H_used"] / plant.H - 1.0) < 0.01  # refined on the cycle-end identification


def test_holding_discards_the_plan_made_ahead(monkeypatch: pytest.MonkeyPatch) -> None:
    rt = make_expert(eta=0.5)

    def hold_at_the_cycle_end(k: int, e: SteeringExpert) -> None:
        if e._job is not None and e._plan is not None and e._k == e._plan.torques.size - 1:
            monkeypatch.setattr(e, "_should_hold", lambda state, target: True)

    run = drive(rt, CASE1, 160, inspect=hold_at_the_cycle_end)
    assert rt.diagnostics["plans_discarded"] == 1 and rt._job is None
    assert len(rt.diagnostics["cycles"]) == 1 and run["modes"][-1] == "hold"


def test_a_failed_plan_made_ahead_leaves_the_decision_to_the_measured_state(monkeypatch: pytest.MonkeyPatch) -> None:
    rt = make_expert(eta=0.5)
    plan_steps = rt.planner.plan_steps
    calls = []

    def second_fails(*args: Any, **kwargs: Any) -> Any:
        calls.append(1)
        if len(calls) == 2:  # the plan made ahead, from the first plan's predicted end state
            return iter_failed(rt.planner.plan(*args, **{k: v for k, v in kwargs.items() if k != "work"}))
        return plan_steps(*args, **kwargs)

    def iter_failed(plan: CyclePlan) -> Any:
        return dataclasses.replace(plan, success=False, reason="forced failure")
        yield

    monkeypatch.setattr(rt.planner, "plan_steps", second_fails)
    drive(rt, CASE1, 160)
    first, second = rt.diagnostics["cycles"][:2]
    assert len(calls) >= 3 and rt.diagnostics["plans_discarded"] == 1
    assert second["success"] and not second["planned_ahead"] and rt.diagnostics["planner_failures"] == 0
    assert second["start_time"] > first["start_time"] + first["period"]  # it waited for its own plan


def test_a_moving_arm_is_planned_for_where_it_will_be() -> None:
    rt = make_expert()
    moving = Task((0.0, 1.1, 0.3, -0.2), (0.5, 0.8), "moving")
    drive(rt, moving, 150)
    first = rt.diagnostics["cycles"][0]
    assert first["success"] and first["refined"]
    # The plan was made for the state predicted one lead ahead, and the cycle started then.
    assert first["start_time"] == pytest.approx(rt.lead_steps * rt.dt, abs=1e-9)


def test_failed_plans_brake_and_never_raise() -> None:
    rt = SteeringExpert(
        params=PARAMS, library=None, planner_config=PlannerConfig(max_iterations=1, n_random=1), realtime=True
    )
    run = drive(rt, Task((0.0, 0.5, 0.3, 0.0), (1.0, 1.3), "hard"), 150)
    assert rt.diagnostics["planner_failures"] >= 1
    assert "planner failed" in rt.diagnostics["last_fault"]
    assert "brake" in run["modes"]
    assert abs(run["states"][-1][2]) < 0.3  # joint 1 braked from 0.3 rad/s


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"realtime": "yes"}, "realtime"),
        ({"realtime": None}, "realtime"),
        ({"planning_budget": 0.0}, "planning_budget"),
        ({"planning_budget": math.nan}, "planning_budget"),
        ({"refine_iterations": -1}, "refine_iterations"),
        ({"refine_iterations": 2.5}, "refine_iterations"),
        ({"refine_tolerance": 0.0}, "refine_tolerance"),
        ({"max_catch_ups": -1}, "max_catch_ups"),
        ({"planning_lead": -0.1}, "planning_lead"),
    ],
)
def test_bad_real_time_settings_name_the_field(kwargs: dict[str, Any], field: str) -> None:
    with pytest.raises(ValueError, match=field):
        SteeringExpert(library=None, **kwargs)


@pytest.mark.parametrize(("kwargs", "field"), [({"budget": 0.0}, "budget"), ({"chunk": -1.0}, "chunk")])
def test_bad_work_accounts_name_the_field(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(ValueError, match=field):
        PlanningWork(**kwargs)


def test_the_latency_report_lists_each_real_time_miss_beside_the_synchronous_run(latency_benchmark) -> None:
    from types import SimpleNamespace

    tasks = random_suite(2, seed=1234)
    failed_sync = {"cycles": [{"success": False, "plan_steps": None}, {"success": True, "plan_steps": None}]}
    failed_rt = {"cycles": [{"success": False, "plan_steps": 240}, {"success": False, "plan_steps": 544},
                            {"success": True, "plan_steps": 30}]}  # fmt: skip
    fine = {"cycles": [{"success": True, "plan_steps": 12}]}
    results = {
        "sync": {"metrics": [SimpleNamespace(success=True, convergence_time=2.5, final_error=1e-6)] * 2,
                 "diagnostics": [failed_sync, fine]},
        "realtime": {"metrics": [SimpleNamespace(success=False, convergence_time=math.nan, final_error=0.27),
                                 SimpleNamespace(success=True, convergence_time=0.9, final_error=1e-6)],
                     "diagnostics": [failed_rt, fine]},
    }  # fmt: skip
    assert latency_benchmark.searches(failed_rt, 0.01) == (2, pytest.approx(7.84))
    assert latency_benchmark.searches(failed_sync, 0.01) == (1, 0.0)
    rows = [
        line for line in latency_benchmark.missed_rows(tasks, results, 0.01) if line.startswith(f"| {tasks[0].name}")
    ]
    assert rows == [f"| {tasks[0].name} | {tasks[0].target[1]:+.2f} | 1, 2.50 | 2, 7.84 | 0.27 |"]
    assert not any(tasks[1].name in line for line in latency_benchmark.missed_rows(tasks, results, 0.01))
    results["realtime"]["metrics"][0] = SimpleNamespace(success=True, convergence_time=3.0, final_error=1e-6)
    assert latency_benchmark.missed_rows(tasks, results, 0.01) == ["The real-time expert converges on every task."]
