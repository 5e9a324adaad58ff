"""Shared fixtures: the benchmark scripts that tests import as modules."""

from __future__ import annotations

import sys
from pathlib import Path
from types import ModuleType

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture(scope="session")
def robustness() -> ModuleType:
    """``benchmarks/robustness.py`` as a module."""
    sys.path.insert(0, str(BENCHMARKS))  # the script imports its sibling ``common``
    try:
        import robustness as module
    finally:
        sys.path.remove(str(BENCHMARKS))
    return module


@pytest.fixture(scope="session")
def latency_benchmark() -> ModuleType:
    """``benchmarks/latency.py`` as a module."""
    sys.path.insert(0, str(BENCHMARKS))  # the script imports its siblings ``common`` and ``expert``
    try:
        import latency as module
    finally:
        sys.path.remove(str(BENCHMARKS))
    return module


@pytest.fixture(scope="session")
def tuning_benchmark() -> ModuleType:
    """``benchmarks/tuning.py`` as a module."""
    sys.path.insert(0, str(BENCHMARKS))  # the script imports its sibling ``common``
    try:
        import tuning as module
    finally:
        sys.path.remove(str(BENCHMARKS))
    return module
