"""Shared helpers of the benchmark scripts: the machine record and result writing."""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import shlex
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from underactuated2r import SteeringExpert, _provenance, model

RESULTS = Path(__file__).resolve().parent / "results"
PACKAGES = ("underactuated2r", "numpy", "scipy", "numba", "gymnasium", "stable-baselines3", "torch", "sympy")


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def git_revision() -> dict[str, Any]:
    """The checkout's commit and whether tracked files differ from it (``dirty``); unknown outside git.

    Files under ``benchmarks/results/`` are left out of the dirty check: a benchmark that
    rewrites its own results file must not mark the next benchmark's run as dirty.
    """
    return _provenance.git_revision(Path(__file__).resolve().parents[1], exclude=("benchmarks/results",))


def machine_record() -> dict[str, Any]:
    """Who, where and how: the exact command, date, git commit, CPU, cores and package versions."""
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return {
        "command": "python " + " ".join(shlex.quote(a) for a in sys.argv),
        "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "git": git_revision(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "packages": versions,
    }


def machine_markdown(record: dict[str, Any]) -> str:
    """The machine record as a Markdown list, the commit with ``(dirty)`` when the tree had changes."""
    packages = ", ".join(f"{k} {v}" for k, v in record["packages"].items())
    revision = record["git"]
    commit = f"`{revision['commit']}`" + (" (dirty: uncommitted changes)" if revision["dirty"] else "")
    return (
        f"- Command: `{record['command']}`\n- Date: {record['date']}\n- Git commit: {commit}\n"
        f"- Machine: {record['cpu']}, {record['cores']} cores, {record['platform']}, Python {record['python']}\n"
        f"- Packages: {packages}\n"
    )


def csv_header(record: dict[str, Any]) -> str:
    """The machine record as ``# key: value`` comment lines, for the top of a CSV file."""
    flat = {**record, "git": f"{record['git']['commit']} dirty={record['git']['dirty']}"}
    flat["packages"] = ", ".join(f"{k} {v}" for k, v in record["packages"].items())
    return "".join(f"# {key}: {value}\n" for key, value in flat.items())


def write_results(
    name: str, markdown: str, data: dict[str, Any], folder: Path | None = None, record: dict[str, Any] | None = None
) -> tuple[Path, Path]:
    """Write ``<folder>/<name>.md`` and ``<folder>/<name>.json`` (default ``RESULTS``); both carry the machine record.

    ``record`` is the machine record of the run that measured ``data`` when this process
    only writes it again (default: this process's own).
    """
    folder = RESULTS if folder is None else folder
    folder.mkdir(parents=True, exist_ok=True)
    record = machine_record() if record is None else record
    md_path, json_path = folder / f"{name}.md", folder / f"{name}.json"
    md_path.write_text(markdown.rstrip() + "\n\n## Machine\n\n" + machine_markdown(record))
    json_path.write_text(json.dumps({"machine": record, **data}, indent=2, default=float) + "\n")
    return md_path, json_path


@contextmanager
def batch_threads(count: int) -> Iterator[None]:
    """Split the model's batch kernels over ``count`` threads inside the block, then restore the setting."""
    previous = os.environ.get(model.THREADS_VARIABLE)
    os.environ[model.THREADS_VARIABLE] = str(count)
    try:
        yield
    finally:
        if previous is None:
            os.environ.pop(model.THREADS_VARIABLE, None)
        else:
            os.environ[model.THREADS_VARIABLE] = previous


def warm_up_planner() -> None:
    """Load the warm-start library and JIT-compile the planner's kernels outside any timed planning."""
    SteeringExpert().planner.plan(np.array([0.0, 0.3, 0.0, 0.0]), np.array([0.5, 0.8]))
