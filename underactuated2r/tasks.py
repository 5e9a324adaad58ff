"""Goal-reaching tasks: the paper's three cases, the env's default distribution, seeded suites.

A task is a rest-to-rest problem: start at rest at ``initial_state`` and come to rest at
``target = [theta1d, theta2d]``. The analysis of the seed paper breaks down on the
singular set ``theta2 = k pi / 2`` (the accessibility rank drops there), so targets and
initial configurations keep ``singular_margin`` away from it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from underactuated2r.metrics import wrap_angle

__all__ = [
    "DEFAULT_MAX_ERROR",
    "DEFAULT_SINGULAR_MARGIN",
    "EVALUATION_SEED",
    "PAPER_TARGET",
    "Task",
    "TaskDistribution",
    "distance_to_singular",
    "paper_cases",
    "random_suite",
]

DEFAULT_SINGULAR_MARGIN = 0.2
DEFAULT_MAX_ERROR = 1.0


def distance_to_singular(theta2: ArrayLike) -> NDArray[np.float64] | float:
    """Distance of ``theta2`` to the nearest ``k pi / 2``."""
    r = np.mod(np.asarray(theta2, dtype=np.float64), np.pi / 2)
    d = np.minimum(r, np.pi / 2 - r)
    return float(d) if d.ndim == 0 else d


@dataclass(frozen=True)
class Task:
    """Start at ``initial_state`` (4,) and stop at ``target`` (2,), both in rad / rad/s."""

    initial_state: tuple[float, float, float, float]
    target: tuple[float, float]
    name: str = ""

    def __post_init__(self) -> None:
        x0 = np.asarray(self.initial_state, dtype=np.float64).reshape(-1)
        if x0.size == 2:
            x0 = np.concatenate([x0, [0.0, 0.0]])
        if x0.size != 4 or not np.all(np.isfinite(x0)):
            raise ValueError(f"Task.initial_state must be 2 or 4 finite numbers, got {self.initial_state!r}")
        tgt = np.asarray(self.target, dtype=np.float64).reshape(-1)
        if tgt.size != 2 or not np.all(np.isfinite(tgt)):
            raise ValueError(f"Task.target must be 2 finite numbers, got {self.target!r}")
        object.__setattr__(self, "initial_state", tuple(float(v) for v in x0))
        object.__setattr__(self, "target", tuple(float(v) for v in tgt))

    @property
    def initial_error(self) -> NDArray[np.float64]:
        return np.asarray(wrap_angle(np.asarray(self.target) - np.asarray(self.initial_state[:2])))

    def options(self) -> dict[str, list[float]]:
        """The ``reset(options=...)`` dict that sets this task in the env."""
        return {"initial_state": list(self.initial_state), "target": list(self.target)}


@dataclass(frozen=True)
class TaskDistribution:
    """The env's default task distribution.

    The target's ``theta1d`` is uniform on ``[-pi, pi)``; ``theta2d`` is uniform on
    ``[-pi, pi)`` minus the ``singular_margin`` band around each ``k pi / 2``. The initial
    configuration is the target minus joint errors ``e_i ~ U[-max_error, max_error]``,
    redrawn until its ``theta2`` is also outside the band. Both are at rest.
    """

    max_error: float = DEFAULT_MAX_ERROR
    singular_margin: float = DEFAULT_SINGULAR_MARGIN
    max_error_joint2: float | None = field(default=None)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_error) and 0.0 < self.max_error <= math.pi):
            raise ValueError(f"TaskDistribution.max_error must lie in (0, pi], got {self.max_error!r}")
        if not (math.isfinite(self.singular_margin) and 0.0 <= self.singular_margin < math.pi / 4):
            raise ValueError(f"TaskDistribution.singular_margin must lie in [0, pi/4), got {self.singular_margin!r}")
        if self.max_error_joint2 is not None and not (0.0 < self.max_error_joint2 <= math.pi):
            raise ValueError(f"TaskDistribution.max_error_joint2 must lie in (0, pi], got {self.max_error_joint2!r}")

    def sample_target(self, rng: np.random.Generator) -> NDArray[np.float64]:
        theta1 = rng.uniform(-np.pi, np.pi)
        while True:
            theta2 = rng.uniform(-np.pi, np.pi)
            if distance_to_singular(theta2) >= self.singular_margin:
                return np.array([theta1, theta2])

    def sample_initial(self, rng: np.random.Generator, target: ArrayLike) -> NDArray[np.float64]:
        tgt = np.asarray(target, dtype=np.float64)
        e2_max = self.max_error if self.max_error_joint2 is None else self.max_error_joint2
        while True:
            e1 = rng.uniform(-self.max_error, self.max_error)
            e2 = rng.uniform(-e2_max, e2_max)
            theta2 = tgt[1] - e2
            if distance_to_singular(theta2) >= self.singular_margin:
                return np.array([wrap_angle(tgt[0] - e1), wrap_angle(theta2), 0.0, 0.0])

    def sample(self, rng: np.random.Generator) -> Task:
        target = self.sample_target(rng)
        return Task(tuple(self.sample_initial(rng, target)), tuple(target))


#: The target shared by the paper's three cases: well inside the regular region 0 < theta2 < pi/2.
PAPER_TARGET = (0.5, 0.8)


def paper_cases() -> list[Task]:
    """The three initial-error cases of the paper's Section 6, as concrete configurations.

    All three stop at ``PAPER_TARGET = (0.5, 0.8)`` rad from rest:

    1. ``e1 e2 < 0``: from (0.0, 1.1), errors (+0.5, -0.3).
    2. ``e1, e2 < 0``: from (1.0, 1.1), errors (-0.5, -0.3).
    3. ``e1, e2 > 0``: from (0.0, 0.5), errors (+0.5, +0.3).
    """
    return [
        Task((0.0, 1.1, 0.0, 0.0), PAPER_TARGET, name="case1_opposite_signs"),
        Task((1.0, 1.1, 0.0, 0.0), PAPER_TARGET, name="case2_both_negative"),
        Task((0.0, 0.5, 0.0, 0.0), PAPER_TARGET, name="case3_both_positive"),
    ]


def random_suite(n: int, seed: int, distribution: TaskDistribution | None = None) -> list[Task]:
    """``n`` tasks drawn from ``distribution`` (the env default) with ``numpy.random.default_rng(seed)``.

    Evaluation suites use seeds ``>= 10_000``; training and tuning must use seeds below that.
    """
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    rng = np.random.default_rng(seed)
    dist = distribution or TaskDistribution()
    return [replace(dist.sample(rng), name=f"random_{seed}_{i}") for i in range(n)]


EVALUATION_SEED = 10_000
