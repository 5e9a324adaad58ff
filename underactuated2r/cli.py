"""The ``underactuated2r`` command line.

``underactuated2r demo`` is the package's main job: the reference expert on the paper's
three cases, printing convergence time and final error. ``underactuated2r analyze``
prints the characteristics analysis of the seed paper at one equilibrium.
Bad arguments print one line and exit with status 2.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from typing import Any


class _ArgumentParser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def _env_kwargs(text: str) -> dict[str, Any]:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"--env-kwargs must be a JSON object: {exc.msg}") from exc
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError("--env-kwargs must be a JSON object, e.g. '{\"torque_limit\": 3.0}'")
    return value


def _format_table(rows: Sequence[dict[str, Any]], columns: Sequence[tuple[str, str, str]]) -> str:
    def cell(value: Any, fmt: str) -> str:
        if isinstance(value, float) and math.isnan(value):
            return "—"
        return format(value, fmt)

    header = [title for title, _, _ in columns]
    body = [[cell(row[key], fmt) for _, key, fmt in columns] for row in rows]
    widths = [max(len(h), *(len(r[i]) for r in body)) for i, h in enumerate(header)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in body]
    return "\n".join(lines)


def run_demo(args: argparse.Namespace) -> int:
    from underactuated2r import SteeringExpert
    from underactuated2r.evaluation import evaluate_policy, paper_cases

    env_kwargs = args.env_kwargs or {}
    print("Reference expert (iterative steering, exact-model shooting) on the paper's three cases")
    print(f"env kwargs: {env_kwargs or 'defaults'}; tolerance |e| <= 0.01 rad, |dq| <= 0.05 rad/s\n")
    result = evaluate_policy(SteeringExpert.from_env, paper_cases(), env_kwargs=env_kwargs, progress=args.progress)
    rows = []
    for record in result.records:
        e0 = record.task.initial_error
        rows.append(
            {
                "task": record.task.name,
                "e0": f"({e0[0]:+.2f}, {e0[1]:+.2f})",
                **record.metrics.as_dict(),
            }
        )
    columns = [
        ("task", "task", "s"),
        ("initial error (rad)", "e0", "s"),
        ("success", "success", ""),
        ("convergence time (s)", "convergence_time", ".2f"),
        ("final error (rad)", "final_error", ".2e"),
        ("final speed (rad/s)", "final_speed", ".2e"),
        ("peak |tau| (N m)", "peak_torque", ".2f"),
    ]
    print(_format_table(rows, columns))
    return 0 if all(r.metrics.success for r in result.records) else 1


def build_parser() -> argparse.ArgumentParser:
    parser = _ArgumentParser(prog="underactuated2r", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_ArgumentParser)
    demo = sub.add_parser("demo", help="the expert on the paper's three cases (the main job)")
    demo.add_argument("--env-kwargs", type=_env_kwargs, default=None, help="JSON object of gym.make kwargs")
    demo.add_argument("--progress", action="store_true", help="show a progress bar")
    demo.set_defaults(func=run_demo)
    # `analyze` hands its arguments to underactuated2r.analysis.report (see main); listed here for --help.
    sub.add_parser("analyze", help="the paper's characteristics analysis at one equilibrium (--theta2, --H)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["analyze"]:
        from underactuated2r.analysis.report import main as analyze_main

        return analyze_main(argv[1:])
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except ValueError as exc:  # invalid env kwargs and the like: one line, no traceback
        print(f"underactuated2r: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
