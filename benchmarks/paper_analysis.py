"""The numbers of ``docs/paper-reproduction.md`` for Sections 3-5: the analysis report, with provenance.

Usage: ``python benchmarks/paper_analysis.py [--theta2 0.5] [--H 1.5]``; writes
``benchmarks/results/paper_analysis.md``.
"""

from __future__ import annotations

import argparse
import sys
import time

from underactuated2r.analysis.report import format_report

from common import RESULTS, machine_markdown, machine_record  # the script's own folder is on sys.path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--theta2", type=float, default=0.5)
    parser.add_argument("--H", type=float, default=1.5)
    args_list = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(args_list)
    started = time.perf_counter()
    body = format_report(args.theta2, args.H)
    header = [
        "# Seed-paper analysis (Sections 3-5)",
        "",
        *machine_markdown(machine_record()).splitlines(),
        f"- wall time: {time.perf_counter() - started:.1f} s",
        "",
        "```text",
    ]
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "paper_analysis.md").write_text("\n".join(header) + "\n" + body + "```\n")
    sys.stdout.write(body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
