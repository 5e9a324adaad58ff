"""The docs site builds with ``mkdocs build --strict``, and every snippet on its pages runs as shown.

Each ```python block of ``docs/**/*.md`` runs in a fresh namespace, in a temporary
working folder, with Minari datasets in a temporary ``MINARI_DATASETS_PATH``, and must
print what its ``# -> text`` markers show. ```bash blocks must name real subcommands and
scripts. The strict build fails on a broken link, a missing results file or a docstring
warning.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

from markdown_blocks import (
    Block,
    check_block,
    expected_lines,
    fenced_blocks,
    output_mismatches,
    unknown_commands,
)

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = sorted(DOCS.rglob("*.md"))
PYTHON_BLOCKS = [block for page in PAGES for block in fenced_blocks(page, "python")]
BASH_BLOCKS = [block for page in PAGES for block in fenced_blocks(page, "bash")]


def test_the_docs_have_runnable_snippets() -> None:
    assert (ROOT / "mkdocs.yml").is_file() and PAGES
    assert PYTHON_BLOCKS, "no python block in docs/"
    assert any(expected_lines(block.code) for block in PYTHON_BLOCKS), "no docs block shows its output"


@pytest.mark.skipif(
    any(importlib.util.find_spec(name) is None for name in ("mkdocs", "material", "mkdocstrings_handlers")),
    reason="needs mkdocs, mkdocs-material and mkdocstrings[python] (the docs extra)",
)
def test_the_site_builds_strictly(tmp_path: Path) -> None:
    site = tmp_path / "site"
    completed = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )
    assert completed.returncode == 0, completed.stderr[-4000:]
    assert (site / "index.html").is_file() and (site / "environment" / "index.html").is_file()
    # The environment page is generated from the env's docstring, and the results tables are included.
    environment = (site / "environment" / "index.html").read_text()
    assert "underactuated2r.envs.underactuated2r.Underactuated2REnv" in environment
    expert = (site / "expert" / "index.html").read_text()
    row = next(line for line in (ROOT / "benchmarks/results/expert.md").read_text().splitlines() if "case1" in line)
    assert row.split("|")[4].strip() in expert, "the expert's results table is not included"


@pytest.mark.parametrize("block", PYTHON_BLOCKS, ids=[block.label for block in PYTHON_BLOCKS])
def test_python_block_runs_and_prints_what_it_shows(
    block: Block, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # All blocks of the README and the docs together must stay under a minute.
    check_block(block, tmp_path, monkeypatch, seconds=20)
    if "write_trajectory_csv" in block.code:
        assert (tmp_path / "case1.csv").stat().st_size > 0 and (tmp_path / "case1.png").stat().st_size > 10_000


def test_bash_blocks_use_real_subcommands_and_scripts() -> None:
    assert unknown_commands(BASH_BLOCKS, ROOT) == []


def test_every_page_is_in_the_nav() -> None:
    nav = (ROOT / "mkdocs.yml").read_text()
    for page in PAGES:
        assert f" {page.relative_to(DOCS).as_posix()}" in nav, f"{page} is not in mkdocs.yml's nav"


def test_the_output_check_rejects_wrong_output() -> None:
    assert output_mismatches("True 0.99 1.46e-08\n", ["True 0.99 1.5e-08"]) == []
    assert output_mismatches("True 0.98\n", ["True 0.99"])
    assert output_mismatches("False 0.99\n", ["True 0.99"])
    assert output_mismatches("True 0.99\nextra\n", ["True 0.99"])
    assert output_mismatches("(8, 12)\n", ["(8, 13)"])
