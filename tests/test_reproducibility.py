"""The same seed gives the same benchmark numbers across two runs, on a small suite."""

from __future__ import annotations

import dataclasses


def small_run(robustness) -> list[dict]:
    tasks = robustness.suite(1)[2:]  # paper case 3 and one evaluation-seed random task
    # The perturbed end points only: that is where the seeds matter.
    wanted = ("measurement noise", "torque noise", "mismatch m2")
    cats = [dataclasses.replace(c, values=c.values[-1:]) for c in robustness.categories(quick=True) if c.name in wanted]
    policies = {name: p for name, p in robustness.controllers(include_agents=False).items() if "paper" not in name}
    rows = robustness.run(cats, tasks, policies, progress=False)
    return [{k: v for k, v in row.items() if k not in ("wall_s", "cpu_s")} for row in rows]


def test_the_robustness_benchmark_is_reproducible(robustness) -> None:
    first, second = small_run(robustness), small_run(robustness)
    assert first == second
    assert len(first) == 6
    # The perturbed points really are perturbed: the noise costs some precision.
    by_key = {(r["controller"], r["category"]): r for r in first}
    assert by_key[("expert (H identification)", "measurement noise")]["final_error_median"] > 1e-4


def test_a_different_seed_gives_different_noise(robustness) -> None:
    tasks = robustness.suite(0)[:1]
    point = robustness.Point(wrappers={"torque_sigma": 0.05})
    policy = robustness.controllers(include_agents=False)["expert (H identification)"]
    a = robustness.evaluate_point(policy, point, tasks, seed=10_000)
    b = robustness.evaluate_point(policy, point, tasks, seed=10_001)
    assert a["final_error_median"] != b["final_error_median"]
