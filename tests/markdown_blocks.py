"""Fenced code blocks of Markdown files: extraction, running, and checking their shown output.

Shared by the README and docs tests. A ```python block runs in a fresh namespace; a block
whose lines end with ``# -> text`` must print exactly one line per such marker, in order,
each equal to its ``text`` with every number agreeing to the digits shown (``0.99``
accepts 0.985 to 0.995; ``8`` accepts 7.5 to 8.5).
"""

from __future__ import annotations

import contextlib
import functools
import io
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = [
    "EXTRAS",
    "Block",
    "expected_lines",
    "fenced_blocks",
    "missing_extra",
    "output_mismatches",
    "run_block",
    "warm_up",
]

FENCE = re.compile(r"^```(?P<info>[^\n`]*)\n(?P<body>.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)
HEADING = re.compile(r"^#{1,4} (.+)$", re.MULTILINE)
EXPECTED = re.compile(r"#\s*->\s*(?P<text>.*?)\s*$")
NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")

#: Text in a block that needs an optional extra, and the module that extra provides: without
#: the module the block is skipped rather than failed (the core install has no extras).
EXTRAS = {
    "stable_baselines3": "stable_baselines3",
    "minari": "minari",
    "plot_trajectory": "matplotlib",
    "underactuated2r.analysis": "sympy",
    "trajopt": "casadi",
}


@dataclass(frozen=True)
class Block:
    """One fenced block: the file it is in, the nearest heading above it, its line and code."""

    path: Path
    heading: str
    line: int
    code: str

    @property
    def label(self) -> str:
        return f"{self.path.name}:{self.line} ({self.heading})"


def fenced_blocks(path: Path, info: str) -> list[Block]:
    """Every block of ``path`` fenced with exactly this info string, in file order."""
    text = path.read_text()
    found = []
    for match in FENCE.finditer(text):
        if match.group("info").strip() != info:
            continue
        headings = HEADING.findall(text[: match.start()])
        line = text.count("\n", 0, match.start()) + 1
        found.append(Block(path, headings[-1] if headings else "top", line, match.group("body")))
    return found


def missing_extra(code: str) -> str | None:
    """The first module an optional extra provides that this code needs and is not installed."""
    import importlib.util

    for marker, module in EXTRAS.items():
        if marker in code and importlib.util.find_spec(module) is None:
            return module
    return None


@functools.cache
def _build_expert_library() -> None:
    from underactuated2r import SteeringExpert

    SteeringExpert()


def warm_up(code: str) -> None:
    """Build what a block needs once per session (the expert's warm-start library), so its timing is its own."""
    if "SteeringExpert" in code:
        _build_expert_library()


def run_block(block: Block) -> str:
    """Execute the block in a fresh namespace in the current working folder; return its stdout."""
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        exec(compile(block.code, block.label, "exec"), {"__name__": "__markdown_block__"})
    return stdout.getvalue()


def expected_lines(code: str) -> list[str]:
    """The ``# -> text`` markers of a block, in order."""
    return [match.group("text") for line in code.splitlines() if (match := EXPECTED.search(line))]


def _agrees(shown: str, value: str) -> bool:
    expected, actual = float(shown), float(value)
    mantissa = shown.lower().split("e")[0]
    exponent = int(shown.lower().split("e")[1]) if "e" in shown.lower() else 0
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    half_unit = 0.5 * 10.0 ** (exponent - decimals)
    return math.isfinite(actual) and abs(actual - expected) <= half_unit * (1 + 1e-9)


def output_mismatches(printed: str, expected: list[str]) -> list[str]:
    """Why ``printed`` does not show ``expected`` (one line each, numbers to the digits shown); [] if it does."""
    lines = printed.splitlines()
    if len(lines) != len(expected):
        return [f"printed {len(lines)} line(s), the block shows {len(expected)}: {lines!r}"]
    problems = []
    for got, want in zip(lines, expected, strict=True):
        if NUMBER.sub("#", got).split() != NUMBER.sub("#", want).split():
            problems.append(f"printed {got!r}, the block shows {want!r}")
            continue
        for shown, value in zip(NUMBER.findall(want), NUMBER.findall(got), strict=True):
            if not _agrees(shown, value):
                problems.append(f"printed {value} where the block shows {shown} (in {got!r})")
    return problems


def unknown_commands(blocks: list[Block], root: Path) -> list[str]:
    """What the shell blocks name that does not exist: CLI subcommands, benchmark names, script paths.

    Empty when every ``underactuated2r <command>``, ``underactuated2r benchmark <name>`` and
    ``python <script>.py`` in the blocks is real. The blocks must name at least one command.
    """
    from underactuated2r.cli import benchmark_scripts, build_parser

    choices = set(build_parser()._subparsers._group_actions[0].choices)  # type: ignore[union-attr]
    code = "\n".join(block.code for block in blocks)
    used = set(re.findall(r"underactuated2r (\w+)", code))
    unknown = [f"no commands in {len(blocks)} blocks"] if not used else []
    unknown += [f"subcommand {name}" for name in sorted(used - choices)]
    unknown += [
        f"benchmark {n}" for n in re.findall(r"underactuated2r benchmark (\w+)", code) if n not in benchmark_scripts()
    ]
    unknown += [f"script {s}" for s in re.findall(r"python (\S+\.py)", code) if not (root / s).is_file()]
    return unknown


def check_block(block: Block, tmp_path: Path, monkeypatch: Any, seconds: float) -> None:
    """Run one python block as a reader would and check it prints what its ``# ->`` lines show.

    It runs in ``tmp_path`` with Minari datasets there too, is skipped when it needs a
    missing extra, and must finish within ``seconds`` once the expert's library is built.
    """
    import time

    import pytest

    missing = missing_extra(block.code)
    if missing:
        pytest.skip(f"needs {missing} (an optional extra)")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    warm_up(block.code)
    started = time.perf_counter()
    printed = run_block(block)
    assert time.perf_counter() - started < seconds
    expected = expected_lines(block.code)
    if expected:
        assert not output_mismatches(printed, expected), output_mismatches(printed, expected)
