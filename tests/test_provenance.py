"""The commit and dirty flag that benchmarks, training scripts and datasets record."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from underactuated2r._provenance import REPOSITORY_ROOT, git_commit, git_revision


def _git(root: Path, *args: str) -> str:
    return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, check=True).stdout.strip()


@pytest.fixture
def repository(tmp_path: Path) -> Path:
    root = tmp_path / "repo"
    (root / "results").mkdir(parents=True)
    _git(root, "init", "-q")
    (root / "code.py").write_text("x = 1\n")
    (root / "results" / "table.md").write_text("| a |\n")
    _git(root, "add", ".")
    _git(root, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "first")
    return root


def test_a_clean_checkout_reports_its_head(repository: Path) -> None:
    assert git_revision(repository) == {"commit": _git(repository, "rev-parse", "HEAD"), "dirty": False}
    assert git_commit(repository) == _git(repository, "rev-parse", "HEAD")


def test_tracked_changes_make_it_dirty_unless_excluded(repository: Path) -> None:
    (repository / "results" / "table.md").write_text("| b |\n")
    assert git_revision(repository)["dirty"] is True
    assert git_revision(repository, exclude=("results",))["dirty"] is False
    (repository / "code.py").write_text("x = 2\n")
    assert git_revision(repository, exclude=("results",))["dirty"] is True


def test_untracked_files_do_not_count(repository: Path) -> None:
    (repository / "scratch.txt").write_text("notes\n")
    assert git_revision(repository)["dirty"] is False


def test_a_folder_that_is_not_a_checkout_is_unknown(tmp_path: Path, repository: Path) -> None:
    plain = tmp_path / "plain"
    plain.mkdir()
    assert git_revision(plain) == {"commit": "unknown", "dirty": None}
    # A package folder inside some other repository (site-packages in a versioned home) is not that repository.
    (repository / "site").mkdir()
    assert git_commit(repository / "site") == "unknown"


def test_this_repository_is_found_when_run_from_a_checkout() -> None:
    if not (REPOSITORY_ROOT / ".git").exists():
        pytest.skip("the package is not running from a git checkout")
    assert git_commit() == _git(REPOSITORY_ROOT, "rev-parse", "HEAD")
