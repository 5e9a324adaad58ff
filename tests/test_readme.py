"""The README works: its python blocks run and print what they show, its commands and links are real.

Each ```python block runs in a fresh namespace, in a temporary working folder, with Minari
datasets in a temporary ``MINARI_DATASETS_PATH``; ```bash blocks are not run (they are
long jobs) but must name real subcommands and scripts. The headline results table must
copy every number from the results file its row names.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from markdown_blocks import (
    check_block,
    expected_lines,
    fenced_blocks,
    unknown_commands,
)

ROOT = Path(__file__).resolve().parents[1]
README_PATH = ROOT / "README.md"
README = README_PATH.read_text()
PYTHON_BLOCKS = fenced_blocks(README_PATH, "python")
BASH_BLOCKS = fenced_blocks(README_PATH, "bash")
LINK = re.compile(r"\]\((?P<target>[^)\s]+)\)")
NUMERIC_CELL = re.compile(r"^[-+]?\d[\d.,]*(?:e[-+]?\d+)?%?(?:\s*±\s*[-+]?\d[\d.]*(?:e[-+]?\d+)?%?)?$")


def test_the_readme_has_a_runnable_quick_start() -> None:
    assert PYTHON_BLOCKS, "the README has no python block"
    assert any(expected_lines(block.code) for block in PYTHON_BLOCKS), "no python block shows its output"


@pytest.mark.parametrize("block", PYTHON_BLOCKS, ids=[block.label for block in PYTHON_BLOCKS])
def test_python_block_runs_and_prints_what_it_shows(block, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # All blocks of the README and the docs together must stay under a minute.
    check_block(block, tmp_path, monkeypatch, seconds=30)


def _commands(prefix: str) -> list[str]:
    return [line.strip() for block in BASH_BLOCKS for line in block.code.splitlines() if line.startswith(prefix)]


def test_the_two_commands() -> None:
    """The main job runs the demo from a fresh venv; the test command is the one ``.ci/run`` runs."""
    main_jobs = [c for c in _commands("python3 -m venv .venv") if c.endswith("underactuated2r demo")]
    test_commands = [c for c in _commands("python3 -m venv .venv") if c.endswith("-m pytest")]
    assert len(main_jobs) == 1 and len(test_commands) == 1, (main_jobs, test_commands)
    for command in (*main_jobs, *test_commands):
        assert "-c constraints.txt -e " in command and (ROOT / "constraints.txt").is_file()
    ci_commands = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert test_commands[0] in ci_commands, "the README's test command is not the one .ci/run runs"


def test_bash_blocks_use_real_subcommands_and_scripts() -> None:
    assert unknown_commands(BASH_BLOCKS, ROOT) == []


def test_relative_links_resolve() -> None:
    targets = [m.group("target") for m in LINK.finditer(README) if "://" not in m.group("target")]
    assert any(target.startswith("docs/") for target in targets), "the README links to no docs page"
    for target in targets:
        assert (ROOT / target.split("#")[0]).exists(), target


def _headline_rows() -> list[list[str]]:
    section = README.split("## Headline results", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("|")]
    assert len(rows) > 2, "the headline results section has no table"
    return [[cell.strip() for cell in row.strip("|").split("|")] for row in rows[2:]]


def test_every_headline_number_is_in_the_results_file_its_row_names() -> None:
    """One number, one place: the README copies each number from a results file, it never retypes one."""
    rows = _headline_rows()
    checked = 0
    for cells in rows:
        files = [LINK.search(cell).group("target") for cell in cells if LINK.search(cell)]
        assert len(files) == 1 and files[0].startswith("benchmarks/results/"), cells
        source = (ROOT / files[0]).read_text()
        commands = [cell.strip("`") for cell in cells if cell.startswith("`python ")]
        assert len(commands) == 1 and commands[0] in source, f"{files[0]} was not written by {commands}"
        assert (ROOT / shlex.split(commands[0])[1]).is_file(), commands[0]
        for cell in cells:
            if NUMERIC_CELL.match(cell):
                assert cell in source, f"{cell!r} does not occur in {files[0]}"
                checked += 1
    assert checked >= 2 * len(rows), "the headline table has too few numbers to check"


def test_the_headline_table_is_the_one_generated_from_the_results_files() -> None:
    pytest.importorskip(
        "yaml", reason='benchmarks/headline.py reads the comparison through baselines/compare.py ("rl" extra)'
    )
    import sys

    sys.path.insert(0, str(ROOT / "benchmarks"))
    import headline  # benchmarks/headline.py

    assert headline.with_table(README, headline.table()) == README, "run python benchmarks/headline.py"
