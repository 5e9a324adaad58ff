"""The robustness benchmark's grid points: what the plant gets, and what the experts are told."""

from __future__ import annotations

import dataclasses

import cloudpickle
import pytest

from underactuated2r.envs.perturbations import ActionDelay, EncoderQuantization


def category(robustness, name: str):
    return next(c for c in robustness.categories() if c.name == name)


def wrappers_of(env) -> list[type]:
    found = []
    while hasattr(env, "env"):
        found.append(type(env))
        env = env.env
    return found


def test_the_bench_rig_point_builds_the_whole_rig_and_tells_only_the_delay(robustness) -> None:
    point = category(robustness, "bench rig").point(0.95)
    assert not point.nominal
    env = point.make_env()
    try:
        kinds = wrappers_of(env)
        assert ActionDelay in kinds and EncoderQuantization in kinds
        plant = env.unwrapped
        env.reset(seed=0)
        assert plant.params.m2 == pytest.approx(0.95 * robustness.NOMINAL.m2)
        assert (plant.params.b2, plant.params.coulomb2) == (1e-3, 1e-3)
    finally:
        env.close()
    built = robustness.expert(True).tell(point.told)(point.make_env())
    assert built.delay_steps == robustness.RIG_DELAY
    assert built.params == robustness.NOMINAL  # told the delay, never the plant


def test_a_told_delay_reaches_the_expert_and_an_untold_one_is_identified(robustness) -> None:
    point = category(robustness, "action delay, told").point(3)
    untold = robustness.Point(wrappers=point.wrappers)
    tasks = robustness.suite(0)[2:]  # paper case 3
    fixed = robustness.ExpertFactory(True, {"identify_delay": False})
    told = robustness.evaluate_point(fixed, point, tasks)
    blind = robustness.evaluate_point(fixed, untold, tasks)
    assert told["success"] == 1.0
    assert blind["success"] == 0.0
    assert blind["final_error_median"] > 10 * told["final_error_median"]
    default = robustness.controllers(include_agents=False)["expert (H identification)"]
    assert robustness.evaluate_point(default, untold, tasks)["success"] == 1.0


def test_the_nominal_point_of_each_new_category_is_the_shared_one(robustness) -> None:
    for name, value in (("action delay, told", 0), ("bearing friction", 0.0)):
        assert category(robustness, name).point(value).nominal
    assert not any(category(robustness, "encoder resolution").point(v).nominal for v in (1024, 16384))


def test_quick_grids_are_subsets_of_the_full_grids(robustness) -> None:
    full = {c.name: set(c.values) for c in robustness.categories()}
    for cat in robustness.categories(quick=True):
        assert set(cat.values) <= full[cat.name]


def test_a_parallel_run_is_compared_with_the_serial_run_row_for_row(robustness, tmp_path) -> None:
    import json

    rows = [
        {"controller": "a", "category": "c", "value": 1.0, "n": 2, "success": 0.5,
         "final_error_median": 1e-3, "convergence_time_median": float("nan"), "wall_s": 3.0},
        {"controller": "a", "category": "c", "value": 2.0, "n": 2, "success": 1.0,
         "final_error_median": 2e-3, "convergence_time_median": 1.0, "wall_s": 4.0},
    ]  # fmt: skip
    tasks = robustness.suite(0)
    serial = {
        "machine": {"git": {"commit": "abc", "dirty": False}},
        "tasks": [t.name for t in tasks],
        "rows": rows,
        "wall_s": 60.0,
        "runs": [{"executor": {"executor": "serial", "workers": 1}, "commit": {"commit": "abc", "dirty": False}}],
    }
    path = tmp_path / "robustness.json"
    path.write_text(json.dumps(serial))
    again = [dict(r, wall_s=0.1) for r in rows]  # wall time is no result
    reference = robustness.serial_reference(path, tasks, again)
    assert reference == {"wall_s": 60.0, "commit": "abc", "rows": 2, "identical_rows": 2}
    changed = [dict(rows[0]), dict(rows[1], final_error_median=2.0000001e-3)]
    assert robustness.serial_reference(path, tasks, changed)["identical_rows"] == 1
    assert robustness.serial_reference(path, tasks, rows[:1]) is None  # another grid is no reference
    serial["runs"][0]["executor"] = {"executor": "ray", "workers": 2}
    path.write_text(json.dumps(serial))
    assert robustness.serial_reference(path, tasks, rows) is None  # only a serial run is the reference


def test_a_stopped_run_resumes_without_running_its_finished_controllers_again(
    robustness, tmp_path, monkeypatch
) -> None:
    cats = [c for c in robustness.categories(quick=True) if c.name == "mismatch m2"]
    tasks = robustness.suite(0)
    calls: list[str] = []

    def fake_run(cats, tasks, policies, executor=None):
        (name,) = policies
        if name == "stops here" and len(calls) < 2:
            calls.append(name)
            raise KeyboardInterrupt
        calls.append(name)
        return [{"controller": name, "category": c.name, "value": v, "success": 1.0} for c in cats for v in c.values]

    commit = {"commit": "abc", "dirty": False}
    monkeypatch.setattr(robustness, "run", fake_run)
    monkeypatch.setattr(robustness, "git_revision", lambda: commit)
    partial = tmp_path / "robustness_partial.json"
    policies = {"first": None, "stops here": None, "last": None}
    with pytest.raises(KeyboardInterrupt):
        robustness.measure(cats, tasks, policies, partial)
    assert calls == ["first", "stops here"]
    rows, wall, _ = robustness.measure(cats, tasks, policies, partial, resume=True)
    assert calls == ["first", "stops here", "stops here", "last"]  # "first" is not run again
    per_controller = len(cats[0].values)
    assert [r["controller"] for r in rows] == [n for n in policies for _ in range(per_controller)]
    assert wall >= 0.0

    # Rows measured by other code, on another suite or on other grids are refused, not mixed in.
    monkeypatch.setattr(robustness, "git_revision", lambda: {"commit": "def", "dirty": False})
    with pytest.raises(SystemExit, match="commit"):
        robustness.measure(cats, tasks, policies, partial, resume=True)
    monkeypatch.setattr(robustness, "git_revision", lambda: {"commit": "abc", "dirty": True})
    with pytest.raises(SystemExit, match="commit"):
        robustness.measure(cats, tasks, policies, partial, resume=True)
    monkeypatch.setattr(robustness, "git_revision", lambda: commit)
    with pytest.raises(SystemExit, match="task suite"):
        robustness.measure(cats, robustness.suite(1), policies, partial, resume=True)
    other_grid = [c for c in robustness.categories(quick=True) if c.name == "mismatch l1"]
    with pytest.raises(SystemExit, match="grids"):
        robustness.measure(other_grid, tasks, policies, partial, resume=True)


def test_a_parallel_run_counts_the_cpu_time_of_its_worker_processes(robustness, tmp_path) -> None:
    (cat,) = [c for c in robustness.categories(quick=True) if c.name == "torque noise"]
    cats = [dataclasses.replace(cat, values=cat.values[-1:])]
    policies = {"paper scheme (printed)": robustness.controllers(include_agents=False)["paper scheme (printed)"]}
    # Imported by a test, not run as a script, its closures must be told to travel by value.
    cloudpickle.register_pickle_by_value(robustness)
    try:
        rows, _, cpu = robustness.measure(cats, robustness.suite(1), policies, tmp_path / "partial.json", executor=2)
    finally:
        cloudpickle.unregister_pickle_by_value(robustness)
    # The episodes ran in two worker processes: this process's own CPU time does not include them.
    assert all(r["cpu_s"] > 0 for r in rows)
    assert cpu >= sum(r["cpu_s"] for r in rows)


def test_an_appended_run_totals_the_runs_it_keeps_not_the_ones_it_replaces(robustness, tmp_path, monkeypatch) -> None:
    import json

    import common

    monkeypatch.setattr(robustness, "RESULTS", tmp_path)
    monkeypatch.setattr(common, "RESULTS", tmp_path)
    cats, tasks = robustness.categories(quick=True), robustness.suite(0)
    kept = [
        {"controller": "KEPT (seed0)", "category": c.name, "value": v, "n": len(tasks), "success": 0.0,
         "final_error_median": 1.0, "convergence_time_median": float("nan"), "wall_s": 1.0}
        for c in cats for v in c.values
    ]  # fmt: skip
    commit = {"commit": "abc", "dirty": False}
    runs = [
        {"controllers": ["paper scheme (printed)"], "commit": commit, "executor": None, "wall_s": 6000.0, "cpu_s": 5000.0},
        {"controllers": ["KEPT (seed0)"], "commit": commit, "executor": None, "wall_s": 60.0, "cpu_s": 50.0},
    ]  # fmt: skip
    previous = {"tasks": [t.name for t in tasks], "rows": kept, "runs": runs, "wall_s": 6060.0, "cpu_s": 5050.0}
    (tmp_path / "robustness.json").write_text(json.dumps(previous))

    robustness.main(["--quick", "--n-random", "0", "--no-agents", "--only", "paper", "--append"])
    written = json.loads((tmp_path / "robustness.json").read_text())
    assert [r["controllers"] for r in written["runs"]] == [["KEPT (seed0)"], ["paper scheme (printed)"]]
    this_run = written["runs"][-1]
    # The replaced paper run's 6000 s are gone from the totals; the kept run's 60 s stay.
    assert written["wall_s"] == pytest.approx(60.0 + this_run["wall_s"])
    assert written["cpu_s"] == pytest.approx(50.0 + this_run["cpu_s"])
    assert {r["controller"] for r in written["rows"]} == {"KEPT (seed0)", "paper scheme (printed)"}


def test_render_rewrites_the_tables_from_the_json_with_the_totals_of_its_runs(
    robustness, tmp_path, monkeypatch
) -> None:
    import json

    import common

    monkeypatch.setattr(robustness, "RESULTS", tmp_path)
    monkeypatch.setattr(common, "RESULTS", tmp_path)
    robustness.main(["--quick", "--n-random", "0", "--no-agents", "--only", "paper"])
    measured = json.loads((tmp_path / "robustness.json").read_text())
    older = {
        "controllers": ["OLDER (seed0)"], "commit": {"commit": "abc", "dirty": False},
        "executor": {"executor": "processes", "workers": 2}, "wall_s": 120.0, "cpu_s": 6.0,
    }  # fmt: skip
    # A header total that disagrees with the runs, as an --append before the fix wrote it.
    stale = {**measured, "runs": [older, *measured["runs"]], "wall_s": 99_999.0, "cpu_s": 99_999.0}
    (tmp_path / "robustness.json").write_text(json.dumps(stale))

    assert robustness.main(["--render"]) == 0
    written = json.loads((tmp_path / "robustness.json").read_text())
    text = (tmp_path / "robustness.md").read_text()
    wall = 120.0 + measured["runs"][0]["wall_s"]
    assert written["wall_s"] == pytest.approx(wall)
    assert f"Wall time {wall / 60:.1f} min" in text
    assert "without the worker processes of 1 of the 2 runs" in text
    assert written["rows"] == measured["rows"]
    # The machine record stays the measuring run's; the rewrite is recorded beside it.
    assert written["machine"] == measured["machine"]
    assert set(written["rendered"]) == {"command", "commit", "date"}
    assert f"at commit `{written['rendered']['commit'][:10]}`" in text


def test_render_refuses_a_json_whose_rows_fit_no_grid(robustness, tmp_path, monkeypatch) -> None:
    import json

    import common

    monkeypatch.setattr(robustness, "RESULTS", tmp_path)
    monkeypatch.setattr(common, "RESULTS", tmp_path)
    row = {"controller": "X", "category": "torque noise", "value": 123.0, "success": 0.0}
    (tmp_path / "robustness.json").write_text(json.dumps({"rows": [row], "tasks": [], "runs": [], "machine": {}}))
    with pytest.raises(SystemExit, match="neither the full nor the quick grids"):
        robustness.main(["--render"])
