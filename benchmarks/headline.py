"""The README's headline results table, generated from the results files it quotes.

The table sits in README.md between the markers ``<!-- headline:start -->`` and
``<!-- headline:end -->``. Its expert rows come from ``results/expert.json``
(``benchmarks/expert.py``, paper cases in the demo's format); its paper-scheme and agent rows from
``results/comparison.json`` (``baselines/compare.py``), formatted exactly as their
Markdown tables are, so every number reads the same in the README and in its file.

Usage::

    python benchmarks/headline.py           # rewrite the table in README.md
    python benchmarks/headline.py --check   # exit 1 if README.md's table is not the generated one
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
RESULTS = ROOT / "benchmarks" / "results"
START, END = "<!-- headline:start -->", "<!-- headline:end -->"
EXPERT_COMMAND = "`python benchmarks/expert.py`"
COMPARE_COMMAND = "`python baselines/compare.py`"
AGENT_NAMES = {
    "paper_scheme_printed": "paper's scheme, printed coefficients",
    "ppo": "PPO",
    "ppo_log": "PPO, log-distance reward",
    "sac": "SAC",
    "td3": "TD3",
    "tqc": "TQC",
    "her": "SAC + HER",
    "residual": "residual SAC on the expert",
    "bc_cycle": "BC, cycle level",
    "dagger_cycle": "DAgger, cycle level",
    "apg_cycle": "gradient through the cycle, cycle level",
    "apg_ppo_cycle": "the same, PPO fine-tuned",
    "loop_cycle": "loop steering (loop, gain and cloned residual), cycle level",
}

sys.path.insert(0, str(ROOT / "baselines"))
import compare  # noqa: E402  (baselines/compare.py: the comparison's own aggregation and formatting)


def three_significant(value: float) -> str:
    """The expert benchmark's format of its suite summaries (``benchmarks/expert.py``: ``format(v, ".3g")``)."""
    return format(value, ".3g")


def expert_rows(expert: dict[str, Any]) -> list[str]:
    link = "[expert.md](benchmarks/results/expert.md)"
    rows = []
    for i, row in enumerate(expert["paper"], start=1):
        rows.append(
            f"| expert | paper case {i} | {row['success']} | {row['convergence_time']:.2f} "
            f"| {row['final_error']:.2e} | {link} | {EXPERT_COMMAND} |"
        )
    random = expert["summaries"]["random"]
    rows.append(
        f"| expert | random suite, {int(random['n'])} tasks (median) | {random['success_rate']:.3f} "
        f"| {three_significant(random['convergence_time_median'])} | {three_significant(random['final_error_median'])} "
        f"| {link} | {EXPERT_COMMAND} |"
    )
    return rows


def comparison_rows(comparison: dict[str, Any]) -> list[str]:
    link = "[comparison.md](benchmarks/results/comparison.md)"
    rows = []
    aggregated = {agg["policy"]: agg for agg in compare.aggregate(comparison["rows"]) if agg["suite"] == "random100"}
    for policy, name in AGENT_NAMES.items():
        if policy not in aggregated:
            continue
        agg = aggregated[policy]
        rows.append(
            f"| {name} | random suite, 100 tasks (median) | {compare.plus_minus(agg, 'success_rate', '.0%')} "
            f"| {compare.plus_minus(agg, 'convergence_time_median', '.2f')} "
            f"| {compare.plus_minus(agg, 'final_error_median', '.2e')} | {link} | {COMPARE_COMMAND} |"
        )
    return rows


def table() -> str:
    expert = json.loads((RESULTS / "expert.json").read_text())
    comparison = json.loads((RESULTS / "comparison.json").read_text())
    lines = [
        "| policy | suite | success | convergence time (s) | final error (rad) | results file | command |",
        "|---|---|---:|---:|---:|---|---|",
        *expert_rows(expert),
        *comparison_rows(comparison),
    ]
    return "\n".join(lines)


def with_table(readme: str, generated: str) -> str:
    head, rest = readme.split(START, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{START}\n{generated}\n{END}{tail}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only compare; exit 1 when README.md differs")
    args = parser.parse_args(argv)
    readme = README.read_text()
    if START not in readme or END not in readme:
        print(f"README.md lacks the markers {START} ... {END}", file=sys.stderr)
        return 2
    updated = with_table(readme, table())
    if args.check:
        if updated != readme:
            print("README.md's headline table differs from the results files: run python benchmarks/headline.py")
            return 1
        return 0
    README.write_text(updated)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
