"""Shared fixtures: the benchmark scripts that tests import as modules."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path
from types import ModuleType

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def benchmark_script(name: str) -> ModuleType:
    """``benchmarks/<name>.py`` as a module; its folder is on the path only while it imports its siblings."""
    sys.path.insert(0, str(BENCHMARKS))
    try:
        return importlib.import_module(name)
    finally:
        sys.path.remove(str(BENCHMARKS))


@pytest.fixture(scope="session")
def robustness() -> ModuleType:
    """``benchmarks/robustness.py`` as a module."""
    return benchmark_script("robustness")


@pytest.fixture(scope="session")
def latency_benchmark() -> ModuleType:
    """``benchmarks/latency.py`` as a module."""
    return benchmark_script("latency")


@pytest.fixture(scope="session")
def tuning_benchmark() -> ModuleType:
    """``benchmarks/tuning.py`` as a module."""
    return benchmark_script("tuning")
