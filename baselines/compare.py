"""The comparison table: the reference expert, the paper's scheme and every trained agent.

    python baselines/compare.py                 # from the committed models; regenerates table and figures
    python baselines/compare.py --quick         # one task per suite, for a smoke run

Every policy runs through ``underactuated2r.evaluation.evaluate_policy`` on identical
suites: the paper's three cases and ``random_suite(100, seed=10_000)``, whose seeds are
disjoint from training (training evaluates on ``random_suite(., seed=1000)``). Same
horizon (10 s) and tolerance (0.01 rad, 0.05 rad/s) for all. Writes
``benchmarks/results/comparison.{md,csv}``, ``learning_curves.png`` and
``comparison_overlay.png``.
"""

from __future__ import annotations

import argparse
import csv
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

from common import RESULTS, write_results  # noqa: E402  (benchmarks/common.py)

MODELS = ROOT / "baselines" / "models"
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
    "env_steps",
    "wall_time_s",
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


def run(quick: bool) -> list[dict[str, Any]]:
    suites = {"paper": paper_cases(), "random100": random_suite(100, seed=EVALUATION_SEED)}
    if quick:
        suites = {name: tasks[:1] for name, tasks in suites.items()}
    max_steps = 100 if quick else None
    rows: list[dict[str, Any]] = []
    entries: list[tuple[str, str, int | str, Any, str, dict[str, Any]]] = []
    for name, policy, env_id in reference_policies():
        entries.append((name, name, "", policy, env_id, {}))
    for algo, seed, folder in discover_agents():
        agent = SB3Agent.load(folder)
        entries.append((f"{algo}", algo, seed, agent, agent.env_id, agent.config.get("budget", {})))
    for name, algo, seed, policy, env_id, budget in entries:
        for suite, tasks in suites.items():
            result = evaluate_policy(policy, tasks, env_id=env_id, max_steps=max_steps, keep_trajectories=True)
            row = {"policy": name, "algo": algo, "seed": seed, "suite": suite, **result.summary, **behaviour(result)}
            row["env_steps"] = budget.get("env_steps", "")
            row["wall_time_s"] = budget.get("wall_time_s", "")
            rows.append(row)
            print(f"{name:>22} seed {seed!s:>2} {suite:>9}: success {row['success_rate']:.2f}", flush=True)
    return rows


def fmt(value: Any, spec: str) -> str:
    if value == "" or value is None:
        return "—"
    if isinstance(value, float) and math.isnan(value):
        return "—"
    return format(value, spec)


def aggregate(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Mean and std over seeds per (policy, suite)."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault((row["policy"], row["suite"]), []).append(row)
    out = []
    for (policy, suite), members in groups.items():
        agg: dict[str, Any] = {"policy": policy, "suite": suite, "seeds": len(members)}
        for key in ("success_rate", "convergence_time_median", "final_error_median", "final_error_max"):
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
        steps = [m["env_steps"] for m in members if m["env_steps"] != ""]
        walls = [m["wall_time_s"] for m in members if m["wall_time_s"] != ""]
        agg["budget"] = f"{int(np.mean(steps)):,} steps, {np.mean(walls) / 60:.1f} min" if steps else "—"
        out.append(agg)
    return out


def plus_minus(agg: dict[str, Any], key: str, spec: str) -> str:
    std = agg.get(key + "_std", math.nan)
    text = fmt(agg[key], spec)
    return text if math.isnan(std) or text == "—" else f"{text} ± {format(std, spec)}"


def markdown(rows: list[dict[str, Any]]) -> str:
    lines = [
        "# Expert, paper's scheme and RL agents on identical suites",
        "",
        "Suites: the paper's three cases (`paper`) and `random_suite(100, seed=10000)` (`random100`). Horizon 10 s,",
        "tolerance |e| <= 0.01 rad and |dq| <= 0.05 rad/s. Agents: mean ± std over training seeds. Convergence time",
        "is over successful episodes only; `—` means no episode succeeded.",
        "",
        "| policy | suite | seeds | success | conv. time median (s) | final error median (rad) | final error max (rad) "
        "| peak torque (N m) | effort (N² m² s) | final abs e1 / e2 (rad) | passive-link turns | budget |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---|---:|---|",
    ]
    for agg in aggregate(rows):
        lines.append(
            f"| {agg['policy']} | {agg['suite']} | {agg['seeds']} | {plus_minus(agg, 'success_rate', '.0%')} "
            f"| {plus_minus(agg, 'convergence_time_median', '.2f')} | {plus_minus(agg, 'final_error_median', '.2e')} | {plus_minus(agg, 'final_error_max', '.2e')} "
            f"| {fmt(agg['peak_torque_median'], '.2f')} | {fmt(agg['effort_median'], '.2f')} "
            f"| {fmt(agg['final_abs_e1_median'], '.3f')} / {fmt(agg['final_abs_e2_median'], '.3f')} "
            f"| {fmt(agg['passive_turns_median'], '.2f')} | {agg['budget']} |"
        )
    return "\n".join(lines)


def plot_learning_curves(path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_s, ax_e) = plt.subplots(1, 2, figsize=(11, 4))
    for algo_dir in sorted(MODELS.glob("*")):
        for k, curve in enumerate(sorted(algo_dir.glob("seed*/evaluations.csv"))):
            with curve.open() as handle:
                data = list(csv.DictReader(handle))
            if not data:
                continue
            steps = [int(float(r["timesteps"])) for r in data]
            label = algo_dir.name if k == 0 else None
            color = f"C{sorted(p.name for p in MODELS.glob('*')).index(algo_dir.name)}"
            ax_s.plot(steps, [float(r["success_rate"]) for r in data], color=color, alpha=0.8, label=label)
            ax_e.semilogy(steps, [float(r["final_error_median"]) for r in data], color=color, alpha=0.8, label=label)
    # Log steps: PPO's 1e6-step budget would otherwise squeeze the 5e4-1e5-step off-policy curves into a corner.
    ax_s.set(xlabel="env steps", ylabel="success rate (dev suite)", ylim=(-0.05, 1.05), xscale="log")
    ax_e.set(xlabel="env steps", ylabel="median final error (rad, dev suite)", xscale="log")
    for ax in (ax_s, ax_e):
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend()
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
    parser.add_argument("--quick", action="store_true", help="one task per suite, 100 steps (smoke run)")
    parser.add_argument("--name", default="comparison", help="result file stem under benchmarks/results/")
    args = parser.parse_args(argv)
    rows = run(args.quick)
    RESULTS.mkdir(parents=True, exist_ok=True)
    with (RESULTS / f"{args.name}.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(COLUMNS), extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    if not args.quick:
        plot_learning_curves(RESULTS / "learning_curves.png")
        plot_overlay(rows, RESULTS / "comparison_overlay.png")
    write_results(
        args.name,
        markdown(rows),
        {
            "rows": rows,
            "configs": {
                f"{a}/seed{s}": yaml.safe_load((f / "config.yml").read_text()) for a, s, f in discover_agents()
            },
        },
        folder=RESULTS,
    )
    print((RESULTS / f"{args.name}.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
