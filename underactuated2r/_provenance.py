"""Provenance: the one helper that says which commit of this repository produced a file.

Benchmarks, training scripts and datasets record where their numbers came from. Each asks
``git_revision()`` for the checkout's commit and whether tracked files differ from it. Outside
a git checkout (a wheel installed into site-packages) the commit is ``"unknown"`` and
``dirty`` is ``None``, rather than the commit of whatever repository happens to enclose it.
"""

from __future__ import annotations

import subprocess
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["REPOSITORY_ROOT", "git_commit", "git_revision"]

#: The folder above the package: the repository root when the package runs from a checkout.
REPOSITORY_ROOT = Path(__file__).resolve().parents[1]


def _git(root: Path, *args: str) -> str | None:
    try:
        done = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=30, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip()


def git_revision(root: Path | None = None, exclude: Sequence[str] = ()) -> dict[str, Any]:
    """``{"commit": sha, "dirty": bool}`` for the checkout at ``root`` (default: this repository).

    ``dirty`` is whether tracked files differ from the commit, ignoring the paths in
    ``exclude`` (relative to ``root``): a benchmark that rewrites its own results file must not
    mark the next benchmark's run as dirty. Untracked files never count.
    """
    root = REPOSITORY_ROOT if root is None else Path(root).resolve()
    commit = git_commit(root)
    if commit == "unknown":
        return {"commit": commit, "dirty": None}
    pathspec = [".", *(f":(exclude){path}" for path in exclude)]
    status = _git(root, "status", "--porcelain", "--untracked-files=no", "--", *pathspec)
    return {"commit": commit, "dirty": None if status is None else bool(status)}


def git_commit(root: Path | None = None) -> str:
    """The commit of the checkout at ``root`` (default: this repository), or ``"unknown"``."""
    root = REPOSITORY_ROOT if root is None else Path(root).resolve()
    top = _git(root, "rev-parse", "--show-toplevel")
    commit = _git(root, "rev-parse", "HEAD")
    if top is None or commit is None or Path(top).resolve() != root:
        return "unknown"
    return commit
