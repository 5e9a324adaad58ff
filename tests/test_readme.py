"""The README's snippets run: every ```python block is executed; ```bash blocks name real commands.

Blocks with any other fence info string (```bash, ```text, ...) are documentation only.
Each python block runs in a fresh namespace, in a temporary working folder, with Minari
datasets in a temporary ``MINARI_DATASETS_PATH``, so nothing outside tmp_path is written.
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
FENCE = re.compile(r"^```(?P<info>[^\n`]*)\n(?P<body>.*?)^```\s*$", re.MULTILINE | re.DOTALL)


def blocks(info: str) -> list[tuple[str, str]]:
    """``(heading, code)`` of every fenced block with this info string, in README order."""
    found = []
    for match in FENCE.finditer(README):
        if match.group("info").strip() == info:
            headings = re.findall(r"^#{2,3} (.+)$", README[: match.start()], re.MULTILINE)
            found.append((headings[-1] if headings else "top", match.group("body")))
    return found


PYTHON_BLOCKS = blocks("python")
# Extras a block needs; without them it is skipped rather than failed (the core install has none).
NEEDS = {"stable_baselines3": "stable_baselines3", "minari": "minari", "plot_trajectory": "matplotlib"}


def test_the_readme_has_the_usage_snippets() -> None:
    headings = [heading for heading, _ in PYTHON_BLOCKS]
    for expected in ("The environment", "Vector envs", "Training RL agents with Stable-Baselines3"):
        assert expected in headings
    for expected in ("Expert rollouts, trajectories and figures", "Datasets (Minari)", "The reference expert"):
        assert expected in headings
    assert "## RL baselines\n\nResults: see benchmarks/results/comparison.md" in README


@pytest.mark.parametrize(("heading", "code"), PYTHON_BLOCKS, ids=[f"{i}-{h}" for i, (h, _) in enumerate(PYTHON_BLOCKS)])
def test_python_block_runs(heading: str, code: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    for marker, module in NEEDS.items():
        if marker in code:
            pytest.importorskip(module)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    started = time.perf_counter()
    exec(compile(code, f"README.md: {heading}", "exec"), {"__name__": "__readme__"})
    # The whole README must stay cheap to test (< 60 s for all blocks); no single block may dominate.
    assert time.perf_counter() - started < 30
    if "write_trajectory_csv" in code:
        assert (tmp_path / "case1.csv").stat().st_size > 0 and (tmp_path / "case1.png").stat().st_size > 10_000


def test_bash_blocks_use_real_subcommands() -> None:
    from underactuated2r.cli import benchmark_scripts, build_parser

    choices = set(build_parser()._subparsers._group_actions[0].choices)  # type: ignore[union-attr]
    used = set()
    for _, code in blocks("bash"):
        used |= set(re.findall(r"underactuated2r (\w+)", code))
    assert used and used <= choices, used - choices
    for _, code in blocks("bash"):
        for name in re.findall(r"underactuated2r benchmark (\w+)", code):
            assert name in benchmark_scripts()
        for script in re.findall(r"python (\S+\.py)", code):
            assert (ROOT / script).is_file(), script
