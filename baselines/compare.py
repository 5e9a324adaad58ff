"""The comparison table: the reference expert, the paper's scheme and every trained agent.

    python baselines/compare.py                 # from the committed models; regenerates table and figures
    python baselines/compare.py --quick         # one task per suite, for a smoke run
    python baselines/compare.py --executor ray  # the episodes on a Ray cluster (--workers N: local processes)
    python baselines/compare.py --only loop_cycle  # rescore one row; the others are kept from the results file

Every policy runs through ``underactuated2r.evaluation.evaluate_policy`` on identical
suites: the paper's three cases and ``random_suite(100, seed=10_000)``, whose seeds are
disjoint from training (training evaluates on ``random_suite(., seed=1000)``). Same
horizon (10 s) and env (tolerance 0.01 rad, 0.05 rad/s) for all. Every agent folder
``baselines/models/<algo>/seed<k>/`` that ``SB3Agent.load`` loads is a row, cycle-level
agents included; the folder's parent names the row.

From the same episodes, each (policy, suite) row reports:

* success and median convergence time at the tolerances of ``TOLERANCES``, from the
  shared metrics (``inside_tolerance``, ``convergence_time``);
* the final error against the start error (``error_reduction``): whether a policy moves the
  arm towards the target at all;
* the interquartile mean (IQM) of the final error, and of success at 0.1 and 0.01 rad,
  over all (seed, episode) pairs, with 95 % stratified bootstrap intervals from
  ``rliable`` (see ``iqm_with_intervals``);
* the training budget from each agent's ``config.yml``: env steps, wall time and CPU time
  ("not recorded" for folders trained before CPU time was recorded);
* the number of seeds, flagged when below ``MIN_SEEDS``;
* the commit each row was scored at (``scored_at``). With ``--only``, only the named policies
  are scored again; every other row, its episodes included, is kept from the existing JSON,
  and the table lists the commits when they differ.

Writes ``benchmarks/results/comparison.{md,csv,json}`` (the JSON keeps every episode's
final error and tolerance outcomes per policy and seed, so the intervals can be
recomputed), ``learning_curves.png`` (development-suite success and final error
against env steps and against training wall time) and ``comparison_overlay.png``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from underactuated2r.evaluation import EVALUATION_SEED, EvaluationResult, evaluate_policy, paper_cases, random_suite  # noqa: E402
from underactuated2r.evaluation.agents import SB3Agent  # noqa: E402
from underactuated2r.evaluation.executors import (  # noqa: E402
    Executor,
    add_executor_arguments,
    describe_executor,
    executor_from_options,
)
from underactuated2r.metrics import convergence_time, final_error, inside_tolerance  # noqa: E402
from underactuated2r.tasks import Task  # noqa: E402

from common import RESULTS, git_revision, write_results  # noqa: E402  (benchmarks/common.py)

MODELS = ROOT / "baselines" / "models"
#: (position rad, speed rad/s) tolerances, loosest first (a common robustness-benchmark tolerance), then tighter to the env's.
TOLERANCES: tuple[tuple[float, float], ...] = ((0.35, 1.0), (0.1, 0.2), (0.05, 0.1), (0.01, 0.05))
#: Position tolerances whose success gets an IQM with a bootstrap interval.
IQM_SUCCESS_TOLERANCES = (0.1, 0.01)
#: Fewer training seeds than this and a row is flagged.
MIN_SEEDS = 5
#: Seeds whose env steps differ by at most this fraction were trained at one budget (whole rollouts apart).
SAME_BUDGET_SPREAD = 1e-3
BOOTSTRAP_REPS = 2000
#: Resamples of a ``--quick`` smoke run, whose one-episode suites have degenerate intervals anyway.
QUICK_BOOTSTRAP_REPS = 200
BOOTSTRAP_SEED = 0
CONFIDENCE = 0.95
#: The learned-policy target on the random suite: success at (position tolerance, minimum rate).
ACCEPTANCE = ((0.01, 0.5), (0.1, 0.8))


def success_key(pos_tol: float) -> str:
    return f"success_rate_{pos_tol:g}rad"


def convergence_key(pos_tol: float) -> str:
    return f"convergence_time_median_{pos_tol:g}rad"


COLUMNS = (
    "policy",
    "algo",
    "seed",
    "suite",
    "n",
    "success_rate",
    "convergence_time_median",
    "convergence_time_p90",
    "final_error_median",
    "final_error_max",
    "peak_torque_median",
    "effort_median",
    "final_abs_e1_median",
    "final_abs_e2_median",
    "passive_turns_median",
    *(key for pos, _ in TOLERANCES for key in (success_key(pos), convergence_key(pos))),
    "env_steps",
    "cycle_env_steps",
    "wall_time_s",
    "cpu_time_s",
    "scored_at",
)


def behaviour(result: EvaluationResult) -> dict[str, float]:
    """What a policy does besides succeeding: which joint it fixes, whether it spins the passive link."""
    e1, e2, turns = [], [], []
    for record in result.records:
        states, target = record.states, np.asarray(record.task.target)
        err = np.abs(np.mod(target - states[-1, :2] + np.pi, 2 * np.pi) - np.pi)
        e1.append(err[0])
        e2.append(err[1])
        turns.append(abs(states[-1, 1] - states[0, 1]) / (2 * np.pi))
    return {
        "final_abs_e1_median": float(np.median(e1)),
        "final_abs_e2_median": float(np.median(e2)),
        "passive_turns_median": float(np.median(turns)),
    }


def episodes(result: EvaluationResult) -> dict[str, list[float]]:
    """Per episode: the final error, and success and convergence time at every tolerance of ``TOLERANCES``."""
    out: dict[str, list[float]] = {"final_error": [float(r.metrics.final_error) for r in result.records]}
    for pos_tol, vel_tol in TOLERANCES:
        successes, times = [], []
        for record in result.records:
            inside = inside_tolerance(record.states, record.task.target, pos_tol, vel_tol)
            t_conv = convergence_time(record.times, np.atleast_1d(inside))
            successes.append(float(not math.isnan(t_conv)))
            times.append(t_conv)
        out[f"success_{pos_tol:g}rad"] = successes
        out[f"convergence_time_{pos_tol:g}rad"] = times
    return out


def tolerance_summary(per_episode: dict[str, list[float]]) -> dict[str, float]:
    """Success rate and median convergence time (over successes) at every tolerance."""
    out = {}
    for pos_tol, _ in TOLERANCES:
        ok = np.asarray(per_episode[f"success_{pos_tol:g}rad"], dtype=bool)
        times = np.asarray(per_episode[f"convergence_time_{pos_tol:g}rad"])[ok]
        out[success_key(pos_tol)] = float(ok.mean()) if ok.size else math.nan
        out[convergence_key(pos_tol)] = float(np.median(times)) if times.size else math.nan
    return out


def discover_agents() -> list[tuple[str, int, Path]]:
    found = []
    for model in sorted(MODELS.glob("*/seed*/model.zip")):
        algo, seed = model.parent.parent.name, int(model.parent.name.removeprefix("seed"))
        found.append((algo, seed, model.parent))
    return found


def reference_policies() -> list[tuple[str, Callable[[Any], Any] | Any, str]]:
    policies: list[tuple[str, Any, str]] = []
    from underactuated2r import SteeringExpert

    policies.append(("expert", SteeringExpert.from_env, "Underactuated2R-v0"))
    try:
        from underactuated2r.control.paper_scheme import PaperSchemeController
    except ImportError:  # the analysis extra is optional
        return policies
    policies.append(("paper_scheme_printed", PaperSchemeController.from_env, "Underactuated2R-v0"))
    return policies


#: The ``config.yml`` budget entries a row carries: torque-level env steps, cycle-env steps, wall and CPU time.
BUDGET_KEYS = ("env_steps", "cycle_env_steps", "wall_time_s", "cpu_time_s")


def budget_fields(budget: dict[str, Any]) -> dict[str, Any]:
    """Env steps (torque-level or cycle-level), wall and CPU time of a ``config.yml`` budget; ``""`` where it records none."""
    return {key: "" if budget.get(key) is None else budget[key] for key in BUDGET_KEYS}


def score(
    name: str,
    algo: str,
    seed: int | str,
    policy: Any,
    env_id: str,
    budget: dict[str, Any],
    suite: str,
    tasks: list[Task],
    max_steps: int | None = None,
    executor: Executor = None,
) -> dict[str, Any]:
    """One (policy, seed, suite) row: the harness's summary, behaviour, tolerances, budget and the episodes."""
    result = evaluate_policy(
        policy, tasks, env_id=env_id, max_steps=max_steps, keep_trajectories=True, executor=executor
    )
    per_episode = episodes(result)
    row = {"policy": name, "algo": algo, "seed": seed, "suite": suite, **result.summary, **behaviour(result)}
    row.update(tolerance_summary(per_episode))
    row.update(budget_fields(budget))
    revision = git_revision()
    row["scored_at"] = revision["commit"] + ("+dirty" if revision["dirty"] else "")
    row["episodes"] = per_episode
    return row


def kept_rows(path: Path, rescored: set[str]) -> list[dict[str, Any]]:
    """The rows of the results JSON at ``path`` whose policy is not in ``rescored`` (``scored_at`` filled in).

    Rows written before rows recorded their commit take the file's commit.
    """
    if not path.is_file():
        raise ValueError(f"--only needs the earlier results file {path}; run compare.py without --only first")
    data = json.loads(path.read_text())
    revision = data.get("machine", {}).get("git", {})
    fallback = str(revision.get("commit", "unknown")) + ("+dirty" if revision.get("dirty") else "")
    return [
        {**row, "scored_at": row.get("scored_at", fallback)} for row in data["rows"] if row["policy"] not in rescored
    ]


def policy_names() -> list[str]:
    """The row names compare.py scores: the reference policies, then the agent folders' names."""
    names = [name for name, _, _ in reference_policies()]
    return names + sorted({algo for algo, _, _ in discover_agents()})


def run(quick: bool, executor: Executor = None, only: set[str] | None = None) -> list[dict[str, Any]]:
    """Score every policy (or, with ``only``, just those) on both suites, one row per (policy, seed, suite)."""
    suites = {name: suite_tasks(name) for name in ("paper", "random100")}
    if quick:
        suites = {name: tasks[:1] for name, tasks in suites.items()}
    max_steps = 100 if quick else None
    rows: list[dict[str, Any]] = []
    entries: list[tuple[str, str, int | str, Any, str, dict[str, Any]]] = []
    for name, policy, env_id in reference_policies():
        if only is None or name in only:
            entries.append((name, name, "", policy, env_id, {}))
    for algo, seed, folder in discover_agents():
        if only is not None and algo not in only:
            continue
        agent = SB3Agent.load(folder)
        entries.append((f"{algo}", algo, seed, agent, agent.env_id, agent.config.get("budget", {})))
    for name, algo, seed, policy, env_id, budget in entries:
        for suite, tasks in suites.items():
            row = score(name, algo, seed, policy, env_id, budget, suite, tasks, max_steps, executor)
            rows.append(row)
            print(f"{name:>22} seed {seed!s:>2} {suite:>9}: success {row['success_rate']:.2f}", flush=True)
    return rows


def fmt(value: Any, spec: str) -> str:
    if value == "" or value is None:
        return "—"
    if isinstance(value, float) and math.isnan(value):
        return "—"
    return format(value, spec)


def groups(rows: list[dict[str, Any]]) -> dict[tuple[str, str], list[dict[str, Any]]]:
    """Rows by (policy, suite), in first-seen order."""
    out: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for row in rows:
        out.setdefault((row["policy"], row["suite"]), []).append(row)
    return out


def recorded(members: list[dict[str, Any]], key: str) -> list[float]:
    return [float(m[key]) for m in members if m.get(key, "") not in ("", None)]


def budget_text(members: list[dict[str, Any]]) -> str:
    """Mean env steps, wall time and CPU time over the seeds; says which are not recorded, and each budget where they differ."""
    steps, cycles, walls, cpus = (recorded(members, k) for k in BUDGET_KEYS)
    if not (steps or cycles or walls or cpus):
        return "—"

    def partial(values: list[float]) -> str:
        return "" if len(values) == len(members) else f" ({len(values)} of {len(members)} seeds)"

    if steps and len(set(steps)) > 1 and max(steps) <= (1 + SAME_BUDGET_SPREAD) * min(steps):
        # One budget: a run stops at the first whole rollout past it, and a resumed run's rollouts fall elsewhere.
        parts = [f"{int(min(steps)):,}-{int(max(steps)):,} steps{partial(steps)}"]
    elif len(set(steps)) > 1:
        # Seeds trained at different budgets: say each, a mean would describe none of them.
        counts = {value: steps.count(value) for value in sorted(set(steps), reverse=True)}
        mixed = ", ".join(f"{int(value):,} ({n} seed{'s' if n > 1 else ''})" for value, n in counts.items())
        parts = [f"mixed budgets: {mixed} steps{partial(steps)}"]
    elif steps:
        parts = [f"{int(np.mean(steps)):,} steps{partial(steps)}"]
    elif cycles:
        # Imitation on the cycle env counts the cycles its data collection ran; episodes end at the tolerance.
        span = f"{int(min(cycles)):,}" if min(cycles) == max(cycles) else f"{int(min(cycles)):,}-{int(max(cycles)):,}"
        parts = [f"{span} cycle-env steps{partial(cycles)}"]
    else:
        parts = ["env steps not recorded"]
    parts.append(f"{np.mean(walls) / 60:.1f} min wall{partial(walls)}" if walls else "wall time not recorded")
    parts.append(f"{np.mean(cpus) / 60:.1f} min CPU{partial(cpus)}" if cpus else "CPU time not recorded")
    return ", ".join(parts)


def aggregate(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Mean and std over seeds per (policy, suite); tolerance and budget keys where the rows have them."""
    out = []
    for (policy, suite), members in groups(rows).items():
        agg: dict[str, Any] = {"policy": policy, "suite": suite, "seeds": len(members)}
        keys = ["success_rate", "convergence_time_median", "final_error_median", "final_error_max"]
        keys += [key for pos, _ in TOLERANCES for key in (success_key(pos), convergence_key(pos)) if key in members[0]]
        for key in keys:
            values = np.array([float(m[key]) for m in members])
            finite = values[np.isfinite(values)]
            agg[key] = float(finite.mean()) if finite.size else math.nan
            agg[key + "_std"] = float(finite.std()) if finite.size > 1 else math.nan
        for key in (
            "peak_torque_median",
            "effort_median",
            "final_abs_e1_median",
            "final_abs_e2_median",
            "passive_turns_median",
        ):
            agg[key] = float(np.mean([float(m[key]) for m in members]))
        for key in BUDGET_KEYS:
            values = recorded(members, key)
            agg[key] = float(np.mean(values)) if values else ""
        agg["budget"] = budget_text(members)
        out.append(agg)
    return out


def plus_minus(agg: dict[str, Any], key: str, spec: str) -> str:
    std = agg.get(key + "_std", math.nan)
    text = fmt(agg[key], spec)
    return text if math.isnan(std) or text == "—" else f"{text} ± {format(std, spec)}"


def iqm_with_intervals(
    scores: np.ndarray, reps: int = BOOTSTRAP_REPS, seed: int = BOOTSTRAP_SEED
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """IQM of ``scores`` and its 95 % stratified bootstrap interval, by ``rliable``.

    ``scores`` has shape ``(n_episodes, n_seeds)``, or ``(n_episodes, n_seeds, n_metrics)``
    for several metrics under the same resamples. The IQM (25 % trimmed mean) pools all
    (seed, episode) pairs; the bootstrap resamples episodes within each seed, so the
    interval states how much the number depends on which tasks were drawn, and it exists
    for a deterministic reference with one "seed" as well. rliable draws its resamples
    from NumPy's global generator (it ignores its ``random_state`` argument), so each
    metric's call starts from ``np.random.seed(seed)``: the intervals are reproducible,
    every metric sees the same resamples, and the caller's global state is restored.
    Returns the estimates, lower and upper bounds, each of shape ``(n_metrics,)``
    (``(1,)`` for a 2-D ``scores``).
    """
    from rliable import library as rly
    from rliable import metrics

    data = np.asarray(scores, dtype=np.float64)
    if data.ndim == 2:
        data = data[:, :, None]
    if data.ndim != 3 or min(data.shape) < 1:
        raise ValueError(f"scores must have shape (n_episodes, n_seeds[, n_metrics]), got {np.shape(scores)}")

    def iqm(sample: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_iqm(sample)])

    point, low, high = (np.empty(data.shape[-1]) for _ in range(3))
    saved = np.random.get_state()  # noqa: NPY002  (rliable resamples from the legacy global generator)
    try:
        for k in range(data.shape[-1]):
            np.random.seed(seed)  # noqa: NPY002
            estimate, interval = rly.get_interval_estimates(
                {"scores": data[..., k]}, iqm, reps=reps, confidence_interval_size=CONFIDENCE
            )
            point[k], (low[k], high[k]) = estimate["scores"][0], interval["scores"][:, 0]
    finally:
        np.random.set_state(saved)  # noqa: NPY002
    return point, low, high


def iqm_rows(rows: list[dict[str, Any]], reps: int = BOOTSTRAP_REPS) -> list[dict[str, Any]]:
    """Per (policy, suite): IQM of the final error and of success at ``IQM_SUCCESS_TOLERANCES``, with intervals."""
    names = ["final_error", *(f"success_{pos:g}rad" for pos in IQM_SUCCESS_TOLERANCES)]
    out = []
    for (policy, suite), members in groups(rows).items():
        if not all("episodes" in m for m in members):
            continue
        matrix = np.stack([np.column_stack([m["episodes"][name] for m in members]) for name in names], axis=-1)
        point, low, high = iqm_with_intervals(matrix, reps=reps)
        entry: dict[str, Any] = {"policy": policy, "suite": suite, "seeds": len(members), "episodes": matrix.shape[0]}
        entry["bootstrap_reps"] = reps
        for k, name in enumerate(names):
            entry[f"{name}_iqm"] = float(point[k])
            entry[f"{name}_iqm_ci"] = [float(low[k]), float(high[k])]
        out.append(entry)
    return out


def suite_tasks(suite: str) -> list[Task]:
    """The tasks of a suite name of the results file, in the order its episodes are stored."""
    if suite == "paper":
        return paper_cases()
    if suite == "random100":
        return random_suite(100, seed=EVALUATION_SEED)
    raise ValueError(f"suite must be 'paper' or 'random100', got {suite!r}")


def error_reduction(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (policy, suite), over all (seed, episode) pairs: how the final error compares with the start error.

    The start error is ``final_error`` (the larger wrapped joint error) of the task's initial
    state, so the ratio is 1 for a policy that leaves the arm where it started. Returns the
    share of episodes that end closer than they started, the share that end within a tenth
    of it, and the median and 90th percentile of the ratio.
    """
    out = []
    for (policy, suite), members in groups(rows).items():
        if not all("episodes" in m for m in members):
            continue
        start = np.array([final_error(task.initial_state, task.target) for task in suite_tasks(suite)])
        # A --quick run stores the first episodes of each suite only.
        ratio = np.concatenate(
            [np.asarray(m["episodes"]["final_error"]) / start[: len(m["episodes"]["final_error"])] for m in members]
        )
        out.append(
            {
                "policy": policy,
                "suite": suite,
                "episodes": int(ratio.size),
                "closer": float(np.mean(ratio < 1.0)),
                "within_a_tenth": float(np.mean(ratio < 0.1)),
                "ratio_median": float(np.median(ratio)),
                "ratio_p90": float(np.quantile(ratio, 0.9)),
            }
        )
    return out


def seeds_text(agg: dict[str, Any], references: set[str]) -> str:
    if agg["policy"] in references:
        return "1 (deterministic)"
    seeds = int(agg["seeds"])
    return f"{seeds} (fewer than {MIN_SEEDS})" if seeds < MIN_SEEDS else str(seeds)


def acceptance_text(agg: dict[str, Any]) -> str:
    """Whether a random-suite row meets ``ACCEPTANCE``, with the rates it has."""
    if agg["suite"] != "random100" or success_key(ACCEPTANCE[0][0]) not in agg:
        return "—"
    rates = [(pos, agg[success_key(pos)], need) for pos, need in ACCEPTANCE]
    verdict = "meets" if all(rate >= need for _, rate, need in rates) else "fails"
    return verdict + " (" + ", ".join(f"{rate:.0%} at {pos:g} rad" for pos, rate, _ in rates) + ")"


def markdown(
    rows: list[dict[str, Any]],
    intervals: list[dict[str, Any]] | None = None,
    reduction: list[dict[str, Any]] | None = None,
) -> str:
    references = {str(r["policy"]) for r in rows if r["seed"] == ""}
    aggregated = aggregate(rows)
    lines = [
        "# Expert, paper's scheme and RL agents on identical suites",
        "",
        "Suites: the paper's three cases (`paper`) and `random_suite(100, seed=10000)` (`random100`). Horizon 10 s,",
        "tolerance |e| <= 0.01 rad and |dq| <= 0.05 rad/s. Agents: mean ± std over training seeds. Convergence time",
        "is over successful episodes only; `—` means no episode succeeded.",
        f"Rows with fewer than {MIN_SEEDS} training seeds say so in the seeds column. The budget is the mean over",
        "seeds of each agent's `config.yml`: env steps, training wall time and CPU time (user plus system,",
        "where the folder records it).",
        "",
        "| policy | suite | seeds | success | conv. time median (s) | final error median (rad) | final error max (rad) "
        "| peak torque (N m) | effort (N² m² s) | final abs e1 / e2 (rad) | passive-link turns | budget |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---|---:|---|",
    ]
    for agg in aggregated:
        lines.append(
            f"| {agg['policy']} | {agg['suite']} | {seeds_text(agg, references)} "
            f"| {plus_minus(agg, 'success_rate', '.0%')} "
            f"| {plus_minus(agg, 'convergence_time_median', '.2f')} | {plus_minus(agg, 'final_error_median', '.2e')} | {plus_minus(agg, 'final_error_max', '.2e')} "
            f"| {fmt(agg['peak_torque_median'], '.2f')} | {fmt(agg['effort_median'], '.2f')} "
            f"| {fmt(agg['final_abs_e1_median'], '.3f')} / {fmt(agg['final_abs_e2_median'], '.3f')} "
            f"| {fmt(agg['passive_turns_median'], '.2f')} | {agg['budget']} |"
        )
    if all(success_key(TOLERANCES[0][0]) in agg for agg in aggregated):
        header = " | ".join(f"success, conv. time (s) at {pos:g} rad, {vel:g} rad/s" for pos, vel in TOLERANCES)
        need = " and ".join(f"≥ {rate:.0%} at {pos:g} rad" for pos, rate in ACCEPTANCE)
        lines += [
            "",
            "## Success at several tolerances",
            "",
            "The same episodes, scored at looser tolerances (position rad, speed rad/s): success rate and median",
            f"convergence time over successes, mean ± std over seeds. Target for a learned policy on `random100`: {need}.",
            "",
            f"| policy | suite | seeds | {header} | target |",
            "|---|---|---|" + "---:|" * len(TOLERANCES) + "---|",
        ]
        for agg in aggregated:
            cells = " | ".join(
                f"{plus_minus(agg, success_key(pos), '.0%')}, {plus_minus(agg, convergence_key(pos), '.2f')}"
                for pos, _ in TOLERANCES
            )
            lines.append(
                f"| {agg['policy']} | {agg['suite']} | {seeds_text(agg, references)} | {cells} | {acceptance_text(agg)} |"
            )
    if intervals:
        successes = " | ".join(f"IQM success at {pos:g} rad [95 % CI]" for pos in IQM_SUCCESS_TOLERANCES)
        lines += [
            "",
            "## Interquartile means with bootstrap intervals",
            "",
            "IQM (25 % trimmed mean) over all (seed, episode) pairs, with 95 % stratified bootstrap intervals",
            f"(rliable, {intervals[0]['bootstrap_reps']} resamples of the episodes within each seed, seed {BOOTSTRAP_SEED}).",
            "The IQM of success (0 or 1 per episode) is the success rate of the middle half of the sorted outcomes.",
            "",
            f"| policy | suite | seeds × episodes | IQM final error (rad) [95 % CI] | {successes} |",
            "|---|---|---:|---:|" + "---:|" * len(IQM_SUCCESS_TOLERANCES),
        ]
        for entry in intervals:
            low, high = entry["final_error_iqm_ci"]
            cells = [f"{entry['final_error_iqm']:.2e} [{low:.2e}, {high:.2e}]"]
            for pos in IQM_SUCCESS_TOLERANCES:
                key = f"success_{pos:g}rad"
                low, high = entry[f"{key}_iqm_ci"]
                cells.append(f"{entry[f'{key}_iqm']:.0%} [{low:.0%}, {high:.0%}]")
            lines.append(
                f"| {entry['policy']} | {entry['suite']} | {entry['seeds']} × {entry['episodes']} | "
                + " | ".join(cells)
                + " |"
            )
    if reduction:
        lines += [
            "",
            "## Final error against the start error",
            "",
            "Over all (seed, episode) pairs: the final error divided by the start error (the larger wrapped joint",
            "error of the task's initial state). A ratio of 1 leaves the arm as far from the target as it started.",
            "",
            "| policy | suite | episodes | ended closer | within a tenth of the start error | ratio median | ratio p90 |",
            "|---|---|---:|---:|---:|---:|---:|",
        ]
        for entry in reduction:
            lines.append(
                f"| {entry['policy']} | {entry['suite']} | {entry['episodes']} | {entry['closer']:.0%} "
                f"| {entry['within_a_tenth']:.0%} | {entry['ratio_median']:.2g} | {entry['ratio_p90']:.2g} |"
            )
    commits = sorted({str(r.get("scored_at", "")) for r in rows} - {""})
    if len(commits) > 1:
        lines += ["", "## Commits the rows were scored at", "", "| policy | commits |", "|---|---|"]
        for policy in dict.fromkeys(str(r["policy"]) for r in rows):
            at = sorted({str(r.get("scored_at", "")) for r in rows if r["policy"] == policy})
            lines.append(f"| {policy} | {', '.join(f'`{c[:7]}{c[40:]}`' for c in at)} |")
    return "\n".join(lines)


#: A learning curve's quantities and the ``evaluations.csv`` columns that may hold them, first match wins:
#: ``train.py`` writes the first names, the imitation trainers the second.
CURVE_COLUMNS = {
    "timesteps": ("timesteps", "env_steps"),
    "success_rate": ("success_rate", "dev_success_rate"),
    "final_error_median": ("final_error_median", "dev_final_error_median"),
}


def learning_curve(folder: Path) -> dict[str, np.ndarray] | None:
    """One agent's development-suite curve: env steps, training wall time (s), success rate, median final error.

    The wall time is the ``wall_time_s`` column. Curves written before that column
    existed have only the absolute clock ``wall_time``; their elapsed time is counted
    back from the last evaluation, which ``train.py`` writes right after training ends,
    using the ``config.yml`` budget's ``wall_time_s`` (or, where that does not fit, from
    the pace of the first two evaluations): an estimate to within one evaluation's
    duration. None if the folder has no curve, or one without these columns.
    """
    path = folder / "evaluations.csv"
    if not path.is_file():
        return None
    with path.open() as handle:
        data = list(csv.DictReader(handle))
    if not data:
        return None
    curve = {}
    for key, names in CURVE_COLUMNS.items():
        name = next((n for n in names if n in data[0]), None)
        if name is None:
            return None
        curve[key] = np.array([float(r[name]) for r in data])
    if all(r.get("wall_time_s") not in (None, "") for r in data):
        curve["wall_time_s"] = np.array([float(r["wall_time_s"]) for r in data])
    elif "wall_time" in data[0]:
        clock = np.array([float(r["wall_time"]) for r in data])
        config_path = folder / "config.yml"
        config = yaml.safe_load(config_path.read_text()) if config_path.is_file() else {}
        total = (config.get("budget") or {}).get("wall_time_s")
        start = clock[-1] - float(total) if total is not None else math.inf
        if start >= clock[0] and clock.size > 1:
            # No budget, or one shorter than the curve's own span (a resumed run's pause): extrapolate
            # back to step 0 at the pace of the first two evaluations instead.
            steps = curve["timesteps"]
            start = clock[0] - (clock[1] - clock[0]) * steps[0] / max(steps[1] - steps[0], 1.0)
        curve["wall_time_s"] = np.maximum(clock - min(start, clock[0]), 0.0)
    else:
        return None
    return curve


def plot_learning_curves(path: Path) -> None:
    """Success rate and median final error on the development suite, against env steps and against wall time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    algos = sorted(p.name for p in MODELS.glob("*") if p.is_dir())
    for algo in algos:
        color = f"C{algos.index(algo) % 10}"
        for k, folder in enumerate(sorted((MODELS / algo).glob("seed*"))):
            curve = learning_curve(folder)
            if curve is None:
                continue
            label = algo if k == 0 else None
            for row, x in enumerate((curve["timesteps"], curve["wall_time_s"] / 60)):
                axes[row, 0].plot(x, curve["success_rate"], color=color, alpha=0.8, label=label)
                axes[row, 1].semilogy(x, curve["final_error_median"], color=color, alpha=0.8, label=label)
    # Log x: budgets differ by orders of magnitude across algorithms (1e5 off-policy steps, 1e6+ PPO steps).
    for row, xlabel in enumerate(("env steps", "training wall time (min)")):
        axes[row, 0].set(xlabel=xlabel, ylabel="success rate (dev suite)", ylim=(-0.05, 1.05), xscale="log")
        axes[row, 1].set(xlabel=xlabel, ylabel="median final error (rad, dev suite)", xscale="log")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_overlay(rows: list[dict[str, Any]], path: Path) -> None:
    """Expert vs the best agent (highest random-suite success, then lowest final error) on paper case 1."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from underactuated2r import SteeringExpert

    agents = [r for r in rows if r["suite"] == "random100" and r["seed"] != ""]
    task = paper_cases()[0]
    runs = [("expert", SteeringExpert.from_env, "Underactuated2R-v0")]
    if agents:
        best = max(agents, key=lambda r: (r["success_rate"], -float(r["final_error_median"])))
        agent = SB3Agent.load(MODELS / best["algo"] / f"seed{best['seed']}")
        runs.append((f"{best['algo']} seed {best['seed']}", agent, agent.env_id))
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for k, (label, policy, env_id) in enumerate(runs):
        record = evaluate_policy(policy, [task], env_id=env_id, keep_trajectories=True).records[0]
        t, x = record.times, record.states
        err = np.mod(np.asarray(task.target) - x[:, :2] + np.pi, 2 * np.pi) - np.pi
        style = "-" if k == 0 else "--"
        axes[0].plot(t, err[:, 0], f"C0{style}", label=f"e1 {label}")
        axes[0].plot(t, err[:, 1], f"C1{style}", label=f"e2 {label}")
        axes[1].plot(t, x[:, 2], f"C0{style}", label=f"dq1 {label}")
        axes[1].plot(t, x[:, 3], f"C1{style}", label=f"dq2 {label}")
        axes[2].plot(t[1:], record.torques, f"C2{style}", label=f"tau {label}")
    axes[0].set_ylabel("error (rad)")
    axes[1].set_ylabel("speed (rad/s)")
    axes[2].set(ylabel="torque (N m)", xlabel="time (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    fig.suptitle(f"Paper case 1 ({task.name}): expert vs best agent")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick",
        action="store_true",
        help=f"one task per suite, 100 steps, {QUICK_BOOTSTRAP_REPS} bootstrap resamples (smoke run)",
    )
    parser.add_argument("--name", default="comparison", help="result file stem under benchmarks/results/")
    parser.add_argument(
        "--only", nargs="+", default=None, metavar="POLICY",
        help="score only these rows (reference names or agent folders); keep the others from the results JSON",
    )  # fmt: skip
    add_executor_arguments(parser)
    args = parser.parse_args(argv)
    only = None if args.only is None else set(args.only)
    kept: list[dict[str, Any]] = []
    if only is not None:
        unknown = sorted(only - set(policy_names()))
        if unknown:
            parser.error(f"--only: unknown policies {unknown}; choose from {policy_names()}")
        try:
            kept = kept_rows(RESULTS / f"{args.name}.json", only)
        except ValueError as error:
            parser.error(str(error))
    executor = executor_from_options(args.executor, args.workers)
    rows = run(args.quick, executor, only)
    if only is not None:
        order = policy_names()
        rows = sorted([*kept, *rows], key=lambda r: order.index(r["policy"]) if r["policy"] in order else len(order))
    RESULTS.mkdir(parents=True, exist_ok=True)
    with (RESULTS / f"{args.name}.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(COLUMNS), extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    if not args.quick:
        plot_learning_curves(RESULTS / "learning_curves.png")
        plot_overlay(rows, RESULTS / "comparison_overlay.png")
    reps = QUICK_BOOTSTRAP_REPS if args.quick else BOOTSTRAP_REPS
    intervals = iqm_rows(rows, reps=reps)
    reduction = error_reduction(rows)
    write_results(
        args.name,
        markdown(rows, intervals, reduction),
        {
            "rows": rows,
            "iqm": intervals,
            "error_reduction": reduction,
            "statistics": {
                "tolerances": [list(pair) for pair in TOLERANCES],
                "bootstrap_reps": reps,
                "bootstrap_seed": BOOTSTRAP_SEED,
                "confidence": CONFIDENCE,
                "iqm_scores": "rows[*].episodes: one value per episode, in suite order, per policy and seed",
            },
            "configs": {
                f"{a}/seed{s}": yaml.safe_load((f / "config.yml").read_text()) for a, s, f in discover_agents()
            },
            "executor": describe_executor(executor),
        },
        folder=RESULTS,
    )
    print((RESULTS / f"{args.name}.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
