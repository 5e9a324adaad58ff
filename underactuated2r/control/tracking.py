"""Time-varying LQR along a planned discrete trajectory.

The plan is a trajectory of the model's own discrete flow ``x_{k+1} = F(x_k, tau_k)``
(ZOH torque, RK4), so its linearisation ``A_k = dF/dx``, ``B_k = dF/dtau`` is exact for
the model. Deviations from the plan, caused by a wrong model, are fed back through the
finite-horizon Riccati gains. At rest the linearisation is uncontrollable (the paper's
point), but along a moving plan it is not, and a heavy terminal weight makes the feedback
steer the end state of the cycle rather than only the path.
"""

from __future__ import annotations

from collections.abc import Generator
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from underactuated2r._validate import positive
from underactuated2r.metrics import wrap_angle
from underactuated2r.model import ArmParameters, step_jacobians

__all__ = ["TrackingWeights", "WorkAccount", "state_deviation", "tvlqr_gains", "tvlqr_gains_steps"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TrackingWeights:
    """LQR weights in physical units: ``1 / tolerance^2`` per state, ``1 / torque_scale^2`` on torque.

    Attributes:
        position: tolerated path deviation of the angles (rad).
        speed: tolerated path deviation of the speeds (rad/s).
        torque: torque change considered expensive (N m).
        terminal_factor: terminal weight relative to the running weight.
    """

    position: float = 2e-3
    speed: float = 2e-2
    torque: float = 0.3
    terminal_factor: float = 100.0

    def __post_init__(self) -> None:
        for name in ("position", "speed", "torque", "terminal_factor"):
            positive(f"TrackingWeights.{name}", getattr(self, name))


class WorkAccount(Protocol):
    """What a resumable computation charges its work to (``underactuated2r.control.planner.PlanningWork``)."""

    @property
    def exhausted(self) -> bool: ...

    def charge(self, cost: float) -> None: ...


def tvlqr_gains(
    params: ArmParameters,
    states: FloatArray,
    torques: FloatArray,
    dt: float,
    substeps: int,
    weights: TrackingWeights | None = None,
) -> FloatArray:
    """Gains ``K_k`` (n, 4) for ``tau_k = torques[k] - K_k (x_k - states[k])`` along a plan of n steps."""
    steps = tvlqr_gains_steps(params, states, torques, dt, substeps, weights)
    while True:
        try:
            next(steps)
        except StopIteration as done:
            return done.value


def tvlqr_gains_steps(
    params: ArmParameters,
    states: FloatArray,
    torques: FloatArray,
    dt: float,
    substeps: int,
    weights: TrackingWeights | None = None,
    work: WorkAccount | None = None,
    jacobian_work: float = 0.0,
    step_work: float = 0.0,
) -> Generator[None, None, FloatArray]:
    """``tvlqr_gains`` as a resumable computation: it pauses before a Riccati step whenever ``work`` is exhausted.

    ``jacobian_work`` is charged per plan step for the linearisation (one batch),
    ``step_work`` per step of the backward recursion. Without ``work`` it never pauses.
    """
    w = weights or TrackingWeights()
    n = torques.shape[0]
    A, B = step_jacobians(params, states[:-1], torques, dt, substeps)
    if work is not None:
        work.charge(n * jacobian_work)
    q = np.diag([w.position**-2, w.position**-2, w.speed**-2, w.speed**-2])
    r = w.torque**-2
    p = q * w.terminal_factor
    gains = np.empty((n, 4))
    for k in range(n - 1, -1, -1):
        if work is not None:
            if work.exhausted:
                yield
            work.charge(step_work)
        a, b = A[k], B[k]
        pb = p @ b
        gain = (pb @ a) / (r + b @ pb)
        gains[k] = gain
        p = q + a.T @ p @ a - np.outer(a.T @ pb, gain)
        p = 0.5 * (p + p.T)
    return gains


def state_deviation(state: FloatArray, planned: FloatArray) -> FloatArray:
    """``state - planned`` with the angle differences wrapped (the plan is unwrapped, the observation is not)."""
    d = np.asarray(state, dtype=np.float64) - planned
    d[:2] = np.asarray(wrap_angle(d[:2]))
    return d
