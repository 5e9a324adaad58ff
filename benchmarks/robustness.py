"""Robustness benchmark: one perturbation at a time, every controller on the same seeded suite.

Usage::

    .venv/bin/python benchmarks/robustness.py            # full grids, 3 paper cases + 7 random tasks
    .venv/bin/python benchmarks/robustness.py --quick    # grid end points only, 3 paper cases + 2 random tasks
    .venv/bin/python benchmarks/robustness.py --executor ray   # each grid point's episodes on a Ray cluster
    .venv/bin/python benchmarks/robustness.py --resume         # go on from a stopped run's partial file
    .venv/bin/python benchmarks/robustness.py --render         # rewrite the .md, .csv and .png from the .json

For every category (model mismatch in m2, l1, lc2 and I2; measurement noise; torque
noise; actuator lag; action and observation delay; an impulse on the passive joint after
the controllers have settled; viscous and Coulomb friction on the passive joint; encoder
resolution with differenced speeds; an action delay the experts are told of; both
bearing frictions at once; the combined bench rig of ``realistic_rig``),
each grid point runs every controller on the same seeded task suite (the paper's three
cases and ``random_suite(n, seed=10_003)``: evaluation seeds) through the shared
harness, and reports the success fraction and the median final error. Episode ``i`` is
reset with seed ``10_000 + i``, which also seeds the noise of the perturbation
wrappers, so every controller meets the same noise. The controllers always keep the
nominal model: a perturbation is what they are not told about. The one exception is a
known loop delay: in "action delay, told" and "bench rig" the experts get
``delay_steps`` as a user of a real rig would give it (``Point.told``); the other rows
cannot be told anything.

The robustness score of a controller is the mean over categories of its mean success
fraction over that category's grid.

Rows: the reference expert with and without H identification, the paper's scheme (as
printed) and, when ``baselines/models/<algo>/seed<k>/model.zip`` exist, the best seed of
each algorithm by its last training-time evaluation (development seeds, never these).

Writes ``benchmarks/results/robustness.md``, ``.csv``, ``.json`` and ``.png``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import underactuated2r  # noqa: F401  (registers the env)
from underactuated2r import ENV_ID, GOAL_ENV_ID, SteeringExpert
from underactuated2r.control import PaperSchemeController
from underactuated2r.envs.perturbations import apply_perturbations
from underactuated2r.evaluation import evaluate_policy
from underactuated2r.evaluation.executors import (
    Executor,
    add_executor_arguments,
    describe_executor,
    executor_from_options,
)
from underactuated2r.model import ArmParameters
from underactuated2r.tasks import EVALUATION_SEED, Task, paper_cases, random_suite

from common import RESULTS, git_revision, machine_record, write_results

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "baselines" / "models"
REWARD_ARGUMENTS = {"reward_type", "position_weight", "velocity_weight", "torque_weight", "success_bonus"}
NOMINAL = ArmParameters()
SUITE_SEED = 10_003
IMPULSE_TIME = 3.0
# The combined rig of ``realistic_rig`` and ``benchmarks/rig.py``: encoder, friction and a known delay.
RIG_COUNTS, RIG_DELAY, RIG_FRICTION = 4096, 3, {"b2": 1e-3, "coulomb2": 1e-3}
RIG_TEXT = "a 4096-count encoder, b2 = coulomb2 = 1e-3 and a 3-step delay told"


@dataclass(frozen=True)
class Point:
    """One grid point: plant scale factors, env kwargs (friction), wrapper kwargs, and what an expert is told."""

    scales: dict[str, float] = field(default_factory=dict)
    env_kwargs: dict[str, float] = field(default_factory=dict)
    wrappers: dict[str, Any] = field(default_factory=dict)
    told: dict[str, Any] = field(default_factory=dict)  # SteeringExpert keyword arguments, e.g. delay_steps

    @property
    def nominal(self) -> bool:
        return (
            all(v == 1.0 for v in self.scales.values())
            and not any(self.env_kwargs.values())
            and not any(v for v in self.wrappers.values() if v is not None)
            and not self.told
        )

    def make_env(self, env_id: str = ENV_ID) -> gym.Env:
        env = gym.make(env_id, params=NOMINAL.scaled(**self.scales), **self.env_kwargs)
        return apply_perturbations(env, **self.wrappers)


@dataclass(frozen=True)
class Category:
    name: str
    label: str  # x-axis label of the plot
    values: tuple[float, ...]
    point: Callable[[float], Point]


def categories(quick: bool = False) -> list[Category]:
    def pick(values: tuple[float, ...]) -> tuple[float, ...]:
        # The quick grid keeps the nominal point and the far end, so its numbers are a subset of the full run's.
        return (values[0], values[-1]) if quick else values

    factors = (0.75, 0.875, 1.0, 1.125, 1.25)
    quick_factors = (0.75, 1.0, 1.25)
    out = [
        Category(f"mismatch {name}", f"{name} scale factor (plant / model)", quick_factors if quick else factors,
                 lambda v, name=name: Point(scales={name: v}))
        for name in ("m2", "l1", "lc2", "I2")
    ]  # fmt: skip
    out += [
        Category(
            "measurement noise",
            "σ of the angles (rad); speeds get 10 σ (rad/s)",
            pick((0.0, 1e-4, 1e-3, 1e-2)),
            lambda v: Point(wrappers={"angle_sigma": v, "speed_sigma": 10.0 * v}),
        ),
        Category("torque noise", "torque noise σ (N m)", pick((0.0, 0.01, 0.05, 0.2)),
                 lambda v: Point(wrappers={"torque_sigma": v})),
        Category("actuator lag", "first-order time constant (s)", pick((0.0, 0.01, 0.03, 0.1)),
                 lambda v: Point(wrappers={"time_constant": v or None})),
        Category("action delay", "delay (control steps of 10 ms)", pick((0, 1, 2, 3, 4, 5)),
                 lambda v: Point(wrappers={"action_delay": int(v)})),
        Category("observation delay", "delay (control steps of 10 ms)", pick((0, 1, 2, 3, 4, 5)),
                 lambda v: Point(wrappers={"observation_delay": int(v)})),
        Category("impulse on joint 2", f"angular impulse on the passive joint at t = {IMPULSE_TIME:g} s (N m s)",
                 pick((0.0, 0.01, 0.03, 0.1, 0.3)),
                 lambda v: Point(wrappers={"disturbance": _impulse(v)})),
        Category("viscous friction", "passive-joint b2 (N m s/rad)", pick((0.0, 1e-4, 1e-3, 1e-2)),
                 lambda v: Point(env_kwargs={"b2": v})),
        Category("Coulomb friction", "passive-joint coulomb2 (N m)", pick((0.0, 1e-4, 1e-3, 1e-2)),
                 lambda v: Point(env_kwargs={"coulomb2": v})),
        Category("encoder resolution", "encoder counts per turn (speeds differenced)",
                 pick((16384, 8192, 4096, 2048, 1024)),
                 lambda v: Point(wrappers={"encoder_counts": int(v)})),
        Category("action delay, told", "delay (control steps of 10 ms), told to the experts", pick((0, 1, 2, 3, 4, 5)),
                 lambda v: Point(wrappers={"action_delay": int(v)}, told={"delay_steps": int(v)} if v else {})),
        Category("bearing friction", "passive-joint b2 (N m s/rad) = coulomb2 (N m)", pick((0.0, 1e-4, 3e-4, 1e-3)),
                 lambda v: Point(env_kwargs={"b2": v, "coulomb2": v})),
        Category("bench rig", f"m2 scale factor, with {RIG_TEXT}", pick((0.95, 1.0, 1.05)),
                 lambda v: Point(scales={"m2": v}, env_kwargs=dict(RIG_FRICTION),
                                 wrappers={"action_delay": RIG_DELAY, "encoder_counts": RIG_COUNTS},
                                 told={"delay_steps": RIG_DELAY})),
    ]  # fmt: skip
    return out


def _impulse(magnitude: float) -> dict[str, Any] | None:
    # An impulse disturbance after the controllers have settled.
    return {"joint": 2, "magnitude": magnitude, "start": IMPULSE_TIME, "kind": "impulse"} if magnitude else None


def suite(n_random: int) -> list[Task]:
    return paper_cases() + (random_suite(n_random, SUITE_SEED) if n_random else [])


# ------------------------------------------------------------------------------ controllers


@dataclass(frozen=True)
class ExpertFactory:
    """``SteeringExpert.from_env`` on the nominal model; ``told`` adds what a grid point tells the expert."""

    identify: bool
    told: dict[str, Any] = field(default_factory=dict)

    def __call__(self, env: gym.Env) -> SteeringExpert:
        return SteeringExpert.from_env(env, params=NOMINAL, identify=self.identify, **self.told)

    def tell(self, told: dict[str, Any]) -> ExpertFactory:
        return ExpertFactory(self.identify, {**self.told, **told})


def expert(identify: bool) -> ExpertFactory:
    return ExpertFactory(identify)


def paper_scheme(env: gym.Env) -> Any:
    return PaperSchemeController.from_env(env, params=NOMINAL)


def last_evaluation(folder: Path) -> tuple[float, float]:
    """``(success_rate, -final_error_median)`` of the last training-time evaluation (development seeds)."""
    path = folder / "evaluations.csv"
    if not path.is_file():
        return (-math.inf, -math.inf)
    with path.open() as handle:
        rows = list(csv.DictReader(handle))
    if not rows:
        return (-math.inf, -math.inf)
    last = rows[-1]

    def value(key: str, sign: float = 1.0) -> float:
        v = float(last.get(key) or "nan")
        return -math.inf if math.isnan(v) else sign * v

    return (value("success_rate"), value("final_error_median", -1.0))


def discover_agents(models: Path = MODELS) -> dict[str, Path]:
    """The best seed of each algorithm: ``name -> agent folder``; empty when none are trained yet."""
    best: dict[str, tuple[tuple[float, float], Path]] = {}
    for model_zip in sorted(models.glob("*/seed*/model.zip")):
        folder = model_zip.parent
        algo = folder.parent.name
        score = last_evaluation(folder)
        if algo not in best or score > best[algo][0]:
            best[algo] = (score, folder)
    return {f"{algo.upper()} ({folder.name})": folder for algo, (_, folder) in sorted(best.items())}


def controllers(include_agents: bool = True) -> dict[str, Any]:
    out: dict[str, Any] = {
        "expert (H identification)": expert(True),
        "expert (no identification)": expert(False),
        "paper scheme (printed)": paper_scheme,
    }
    if include_agents and discover_agents():
        import torch

        from underactuated2r.evaluation.agents import SB3Agent

        # One thread: per-step inference of a small MLP is all overhead, and on a shared 2-core machine a
        # multi-threaded torch spins against the other jobs (measured: 73 ms/step with 2 threads, 0.8 with 1).
        torch.set_num_threads(1)

        for name, folder in discover_agents().items():
            try:
                agent = SB3Agent.load(folder)
            except Exception as exc:  # a half-written or incompatible model must not stop the benchmark
                print(f"skipping {name}: {type(exc).__name__}: {exc}", file=sys.stderr)
                continue
            plant_kwargs = set(agent.env_kwargs) - REWARD_ARGUMENTS  # a training reward does not change the arm
            if agent.env_id not in (ENV_ID, GOAL_ENV_ID) or plant_kwargs:
                print(
                    f"skipping {name}: trained on {agent.env_id} {agent.env_kwargs}, not the default env",
                    file=sys.stderr,
                )
                continue
            out[name] = nominal_residual(agent) if callable(agent) else agent
    return out


def nominal_residual(agent: Any) -> Callable[[gym.Env], Any]:
    """A residual agent's policy with its expert on the nominal model.

    ``ResidualAgent(env)`` builds its expert with ``from_env``, which would read the
    perturbed plant's parameters; like every other row, it must not be told them.
    """
    from underactuated2r.control.residual import DEFAULT_RESIDUAL_SCALE, ResidualPolicy

    scale = float(agent.config.get("residual_scale", DEFAULT_RESIDUAL_SCALE))
    return lambda env: ResidualPolicy(
        SteeringExpert.from_env(env, params=NOMINAL), agent.model, agent.normalizer, scale
    )


# ------------------------------------------------------------------------------ running


def evaluate_point(
    policy: Any, point: Point, tasks: Sequence[Task], seed: int = EVALUATION_SEED, executor: Executor = None
) -> dict[str, float]:
    started = time.perf_counter()
    if point.told and isinstance(policy, ExpertFactory):
        policy = policy.tell(point.told)
    env_id = getattr(policy, "env_id", ENV_ID)  # a HER agent runs on the goal-conditioned twin of the env
    result = evaluate_policy(
        policy, tasks, env_factory=lambda i, task: point.make_env(env_id), seed=seed, executor=executor
    )
    summary = result.summary
    return {
        "success": summary["success_rate"],
        "final_error_median": summary["final_error_median"],
        "convergence_time_median": summary["convergence_time_median"],
        "wall_s": time.perf_counter() - started,
        "cpu_s": result.cpu_s,
    }


def run(
    cats: Sequence[Category],
    tasks: Sequence[Task],
    policies: dict[str, Any],
    progress: bool = True,
    executor: Executor = None,
) -> list[dict[str, Any]]:
    """One row per (controller, category, grid value). The nominal point is run once per controller and shared."""
    rows: list[dict[str, Any]] = []
    for name, policy in policies.items():
        nominal: dict[str, float] | None = None
        for cat in cats:
            for value in cat.values:
                point = cat.point(value)
                if point.nominal and nominal is not None:
                    metrics = dict(nominal, wall_s=0.0, cpu_s=0.0)
                else:
                    metrics = evaluate_point(policy, point, tasks, executor=executor)
                    if point.nominal:
                        nominal = metrics
                rows.append({"controller": name, "category": cat.name, "value": value, "n": len(tasks), **metrics})
                if progress:
                    print(
                        f"{name:28s} {cat.name:18s} {value:<8g} success {metrics['success']:.2f} "
                        f"final error {metrics['final_error_median']:.2e} ({metrics['wall_s']:.1f} s)",
                        flush=True,
                    )
    return rows


def _grids(cats: Sequence[Category]) -> dict[str, list[float]]:
    return {cat.name: [float(v) for v in cat.values] for cat in cats}


def load_partial(path: Path, cats: Sequence[Category], tasks: Sequence[Task]) -> dict[str, Any] | None:
    """The stopped run saved at ``path``, or None if there is none; a ``SystemExit`` if it cannot be resumed here.

    Its rows are only valid for the code, grids and suite that measured them, so any of the
    three differing is refused rather than mixed into one table.
    """
    if not path.is_file():
        return None
    saved = json.loads(path.read_text())
    if not isinstance(saved, dict) or "done" not in saved:
        raise SystemExit(f"--resume: {path} is from an older robustness.py; run again without --resume")
    here = git_revision()
    problems = []
    if saved["commit"] != here or here["dirty"] is not False:
        problems.append(f"commit {saved['commit']} (this checkout: {here})")
    if saved["tasks"] != [t.name for t in tasks]:
        problems.append("task suite")
    if saved["grids"] != _grids(cats):
        problems.append("grids")
    if problems:
        raise SystemExit(f"--resume: {path} differs in " + ", ".join(problems) + "; run again without --resume")
    return saved


def measure(
    cats: Sequence[Category],
    tasks: Sequence[Task],
    policies: dict[str, Any],
    partial: Path,
    resume: bool = False,
    executor: Executor = None,
) -> tuple[list[dict[str, Any]], float, float]:
    """Rows, wall and CPU seconds of ``policies``, saving ``partial`` after every controller.

    With ``resume``, the controllers already in ``partial`` keep their rows and time and are
    not run again, so a run stopped after hours loses at most the controller it was on.
    """
    saved = load_partial(partial, cats, tasks) if resume else None
    if resume and saved is None:
        print(f"--resume: no {partial.name}; starting from the first controller", flush=True)
    done: list[str] = [] if saved is None else [name for name in saved["done"] if name in policies]
    rows: list[dict[str, Any]] = [] if saved is None else [r for r in saved["rows"] if r["controller"] in done]
    wall, cpu = (0.0, 0.0) if saved is None else (saved["wall_s"], saved["cpu_s"])
    if done:
        print(f"--resume: {len(done)} controllers kept from {partial.name}: {', '.join(done)}", flush=True)
    measured_by = {"commit": git_revision(), "tasks": [t.name for t in tasks], "grids": _grids(cats)}
    for name, policy in policies.items():
        if name in done:
            continue
        started, cpu_started = time.perf_counter(), time.process_time()
        measured = run(cats, tasks, {name: policy}, executor=executor)
        rows += measured
        wall += time.perf_counter() - started
        cpu += time.process_time() - cpu_started
        if executor is not None:  # the episodes ran in workers, whose CPU time this process does not see
            cpu += sum(r["cpu_s"] for r in measured)
        done.append(name)
        record = {**measured_by, "done": done, "rows": rows, "wall_s": wall, "cpu_s": cpu}
        partial.write_text(json.dumps(record, indent=1, default=float))
    return rows, wall, cpu


def scores(rows: Sequence[dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Per controller: the mean success over each category's grid, and their mean (the robustness score)."""
    out: dict[str, dict[str, float]] = {}
    for name in dict.fromkeys(r["controller"] for r in rows):
        per_category: dict[str, list[float]] = {}
        for r in rows:
            if r["controller"] == name:
                per_category.setdefault(r["category"], []).append(r["success"])
        means = {cat: float(np.mean(v)) for cat, v in per_category.items()}
        out[name] = {**means, "score": float(np.mean(list(means.values())))}
    return out


# ------------------------------------------------------------------------------ output


def fmt(v: float, spec: str) -> str:
    return "—" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


def markdown(
    rows: list[dict[str, Any]],
    cats: Sequence[Category],
    tasks: Sequence[Task],
    wall: float,
    cpu: float,
    quick: bool,
    runs: Sequence[dict[str, Any]] = (),
    rendered: dict[str, Any] | None = None,
) -> str:
    names = list(dict.fromkeys(r["controller"] for r in rows))
    score = scores(rows)
    lines = [
        "# Robustness benchmark",
        "",
        f"One perturbation at a time; {len(tasks)} tasks per grid point (the paper's 3 cases"
        + (f" + `random_suite({len(tasks) - 3}, seed={SUITE_SEED})`" if len(tasks) > 3 else "")
        + f"), 10 s episodes, episode i reset with seed {EVALUATION_SEED} + i (which also seeds the noise)."
        f" Success: |e| ≤ 0.01 rad and |θ̇| ≤ 0.05 rad/s held to the end. Controllers keep the nominal model."
        f" Wall time {wall / 60:.1f} min, CPU time {cpu / 60:.1f} min{' (--quick)' if quick else ''}"
        f"{uncounted_note(runs)} over the runs below (the machine is shared, so wall time depends on its load).",
        "",
        "## Robustness score (mean over categories of the mean success over each grid)",
        "",
        "| controller | " + " | ".join(c.name for c in cats) + " | **score** |",
        "|---|" + "---:|" * (len(cats) + 1),
    ]
    for name in names:
        cells = [fmt(score[name][c.name], ".2f") for c in cats]
        lines.append(f"| {name} | " + " | ".join(cells) + f" | **{score[name]['score']:.2f}** |")
    lines += ["", "## Per grid point: success fraction / median final error (rad)", ""]
    for cat in cats:
        lines += [
            f"### {cat.name}: {cat.label}",
            "",
            "| controller | " + " | ".join(f"{v:g}" for v in cat.values) + " |",
        ]
        lines.append("|---|" + "---:|" * len(cat.values))
        for name in names:
            cells = []
            for v in cat.values:
                r = next(r for r in rows if r["controller"] == name and r["category"] == cat.name and r["value"] == v)
                cells.append(f"{r['success']:.2f} / {fmt(r['final_error_median'], '.1e')}")
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        lines.append("")
    lines += ["Plot: `robustness.png` (success fraction against each grid, one line per controller)."]
    if runs:
        lines += [
            "",
            "## Runs",
            "",
            "The rows come from these runs; a parallel run of the same controllers, grids and suite as the serial"
            " run before it is compared with it row for row (success, median final error and convergence time).",
            "",
            "| controllers | commit | executor | wall (min) | CPU (min) | against the serial run |",
            "|---|---|---|---:|---:|---|",
        ]
        for record in runs:
            commit = record["commit"]["commit"][:10] + (" (dirty)" if record["commit"]["dirty"] else "")
            reference = record.get("serial_reference")
            against = (
                "—"
                if not reference
                else f"{reference['identical_rows']} of {reference['rows']} rows identical; serial wall"
                f" {reference['wall_s'] / 60:.1f} min (commit {reference['commit'][:10]}), speed-up"
                f" {reference['wall_s'] / record['wall_s']:.2f}x"
            )
            lines.append(
                f"| {', '.join(record['controllers'])} | `{commit}` | {executor_text(record['executor'], counts_workers(record))} |"
                f" {record['wall_s'] / 60:.1f} | {record['cpu_s'] / 60:.1f} | {against} |"
            )
    if rendered:
        lines += [
            "",
            f"Written again from `robustness.json` by `{rendered['command']}` at commit"
            f" `{rendered['commit'][:10]}` ({rendered['date']}), measuring nothing; the machine record below is"
            " that of the last measuring run.",
        ]
    return "\n".join(lines)


def counts_workers(run: dict[str, Any]) -> bool:
    """Whether a run's CPU time includes its worker processes' (a serial run has none)."""
    executor = run.get("executor")
    return executor is None or executor["executor"] == "serial" or bool(run.get("cpu_counts_workers", False))


def uncounted_note(runs: Sequence[dict[str, Any]]) -> str:
    """What the CPU total leaves out: the workers of runs recorded before their CPU time was counted."""
    missing = sum(not counts_workers(run) for run in runs)
    return f" (without the worker processes of {missing} of the {len(runs)} runs)" if missing else ""


def executor_text(executor: dict[str, Any] | None, workers_counted: bool = True) -> str:
    """Where the episodes ran; ``workers_counted`` False for a run whose CPU time left out its workers'."""
    if executor is None or executor["executor"] == "serial":
        return "one process"
    where = (
        f"{executor['workers']} local processes"
        if executor["executor"] == "processes"
        else f"Ray, {executor['workers']} CPUs on {executor['nodes']} node(s)"
    )
    return where if workers_counted else f"{where}; CPU time is the driver's only"


#: What a parallel run must reproduce of a serial one, per row.
COMPARED = ("controller", "category", "value", "n", "success", "final_error_median", "convergence_time_median")


def same_row(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Equal in every compared field, NaN equal to NaN."""
    for key in COMPARED:
        x, y = a.get(key), b.get(key)
        both_nan = isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y)
        if x != y and not both_nan:
            return False
    return True


def serial_reference(path: Path, tasks: Sequence[Task], rows: Sequence[dict[str, Any]]) -> dict[str, Any] | None:
    """The serial run of the same grids, suite and controllers in ``path``, compared row for row; else None."""
    if not path.is_file():
        return None
    previous = json.loads(path.read_text())
    # A results file from before run records carries one run: its executor and its machine record's commit.
    runs = previous.get("runs") or [
        {"executor": previous.get("executor", {"executor": "serial"}), "commit": previous["machine"]["git"]}
    ]
    serial = len(runs) == 1 and runs[0]["executor"]["executor"] == "serial"
    key = lambda r: (r["controller"], r["category"], r["value"])  # noqa: E731
    before = {key(r): r for r in previous.get("rows", [])}
    if not serial or previous.get("tasks") != [t.name for t in tasks] or set(before) != {key(r) for r in rows}:
        return None
    return {
        "wall_s": float(previous["wall_s"]),
        "commit": runs[0].get("commit", {}).get("commit", "unknown"),
        "rows": len(rows),
        "identical_rows": sum(same_row(before[key(r)], r) for r in rows),
    }


def plot(rows: list[dict[str, Any]], cats: Sequence[Category], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(r["controller"] for r in rows))
    ncols = 5
    nrows = math.ceil(len(cats) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.2 * ncols, 2.8 * nrows), squeeze=False)
    for ax, cat in zip(axes.flat, cats, strict=False):
        for k, name in enumerate(names):
            pts = [(r["value"], r["success"]) for r in rows if r["controller"] == name and r["category"] == cat.name]
            xs = np.arange(len(pts))  # evenly spaced: the grids are log-like with a zero
            ax.plot(xs, [p[1] for p in pts], marker="os^vDP"[k % 6], label=name)
            ax.set_xticks(xs, [f"{p[0]:g}" for p in pts], fontsize=7)
        ax.set_title(cat.name, fontsize=9)
        ax.set_xlabel(cat.label, fontsize=7)
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
    for ax in axes.flat[len(cats) :]:
        ax.axis("off")
    axes[0, 0].set_ylabel("success fraction")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(names), fontsize=8)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _row_family(name: str) -> str:
    """An agent row is replaced by any seed of its algorithm (the best seed can change); others by name."""
    match = re.fullmatch(r"(\w+) \(seed\d+\)", name)
    return match.group(1) if match else name


def run_totals(runs: Sequence[dict[str, Any]]) -> tuple[float, float]:
    """Wall and CPU seconds summed over the runs a results file lists."""
    return sum(r["wall_s"] for r in runs), sum(r["cpu_s"] for r in runs)


def write_all(
    rows: list[dict[str, Any]],
    cats: Sequence[Category],
    tasks: Sequence[Task],
    wall: float,
    cpu: float,
    quick: bool,
    runs: Sequence[dict[str, Any]],
    executor: dict[str, Any] | None,
    record: dict[str, Any] | None = None,
    rendered: dict[str, Any] | None = None,
) -> None:
    """``robustness.csv``, ``.png``, ``.md`` and ``.json`` in ``RESULTS``."""
    with (RESULTS / "robustness.csv").open("w", newline="") as handle:
        # Rows kept by --append from an older run may lack a newer column (cpu_s): it stays empty there.
        writer = csv.DictWriter(handle, fieldnames=list(dict.fromkeys(k for r in rows for k in r)))
        writer.writeheader()
        writer.writerows(rows)
    plot(rows, cats, RESULTS / "robustness.png")
    data = {
        "rows": rows,
        "scores": scores(rows),
        "tasks": [t.name for t in tasks],
        "wall_s": wall,
        "cpu_s": cpu,
        "executor": executor,
        "runs": list(runs),
    }
    if rendered:
        data["rendered"] = rendered
    write_results("robustness", markdown(rows, cats, tasks, wall, cpu, quick, runs, rendered), data, record=record)


def render() -> None:
    """Write ``robustness.md``, ``.csv`` and ``.png`` again from ``robustness.json``, totals from its runs."""
    saved = json.loads((RESULTS / "robustness.json").read_text())
    rows, runs = saved["rows"], saved.get("runs", [])
    grid = {(r["category"], r["value"]) for r in rows}
    for quick in (False, True):
        cats = [c for c in categories(quick) if any(r["category"] == c.name for r in rows)]
        if grid == {(c.name, v) for c in cats for v in c.values}:
            break
    else:
        raise SystemExit("--render: the rows of results/robustness.json match neither the full nor the quick grids")
    tasks = suite(len(saved["tasks"]) - 3)
    if [t.name for t in tasks] != saved["tasks"]:
        raise SystemExit("--render: results/robustness.json was run on another task suite")
    wall, cpu = run_totals(runs) if runs else (saved["wall_s"], saved["cpu_s"])
    now = machine_record()
    rendered = {"command": now["command"], "commit": now["git"]["commit"], "date": now["date"]}
    write_all(rows, cats, tasks, wall, cpu, quick, runs, saved.get("executor"), saved["machine"], rendered)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="grid end points, 2 random tasks")
    parser.add_argument("--n-random", type=int, default=None, help="random tasks besides the paper's 3 (default 7)")
    parser.add_argument("--no-agents", action="store_true", help="skip trained RL agents")
    parser.add_argument("--only", default=None, help="run only controllers whose name contains this")
    parser.add_argument(
        "--append",
        action="store_true",
        help="keep the other controllers' rows of results/robustness.json (same grids and suite) and replace these",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="go on from results/robustness_partial.json, written after each controller of a stopped run"
        " (same commit, grids and suite); its controllers are not run again",
    )
    parser.add_argument(
        "--render",
        action="store_true",
        help="measure nothing: write the .md, .csv and .png again from results/robustness.json",
    )
    add_executor_arguments(parser)
    args = parser.parse_args(argv)
    if args.render:
        render()
        print(f"wrote {RESULTS / 'robustness.md'} from {RESULTS / 'robustness.json'}")
        return 0
    executor = executor_from_options(args.executor, args.workers)
    n_random = args.n_random if args.n_random is not None else (2 if args.quick else 7)
    cats, tasks = categories(args.quick), suite(n_random)
    RESULTS.mkdir(parents=True, exist_ok=True)
    policies = controllers(include_agents=not args.no_agents)
    if args.only:
        policies = {k: v for k, v in policies.items() if args.only in k}
    partial = RESULTS / "robustness_partial.json"
    rows, wall, cpu = measure(cats, tasks, policies, partial, resume=args.resume, executor=executor)
    this_run_wall = wall
    partial.unlink(missing_ok=True)
    ran_on = describe_executor(executor)
    record = {
        "controllers": list(policies),
        "commit": git_revision(),
        "executor": ran_on,
        "wall_s": wall,
        "cpu_s": cpu,
        "cpu_counts_workers": True,
        "serial_reference": (
            None if executor is None or args.append else serial_reference(RESULTS / "robustness.json", tasks, rows)
        ),
    }
    runs = [record]
    if args.append and (RESULTS / "robustness.json").is_file():
        previous = json.loads((RESULTS / "robustness.json").read_text())
        if previous.get("tasks") != [t.name for t in tasks]:
            raise SystemExit("--append: results/robustness.json was run on another task suite")
        replaced = {_row_family(name) for name in policies}
        rows = [r for r in previous["rows"] if _row_family(r["controller"]) not in replaced] + rows
        kept = []
        for old in previous.get("runs", []):
            left = [name for name in old["controllers"] if _row_family(name) not in replaced]
            if left:
                kept.append({**old, "controllers": left})
        runs = kept + runs
        # The totals of the runs the table lists, not of runs whose rows were all replaced.
        wall, cpu = run_totals(runs)
    write_all(rows, cats, tasks, wall, cpu, args.quick, runs, ran_on)
    print(f"wrote {RESULTS / 'robustness.md'} ({this_run_wall:.0f} s of measuring)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
