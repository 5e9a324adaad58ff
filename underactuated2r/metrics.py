"""The one definition of success, convergence time, final error and effort.

The env's ``is_success`` flag, the expert's diagnostics and every evaluation table use
these functions, so a number means the same thing everywhere.

Definitions (defaults in brackets):

* **Wrapped error** ``e_i = wrap(theta_id - theta_i)`` in ``[-pi, pi)``.
* **Success** at one instant: ``|e_i| <= pos_tol`` [0.01 rad] and ``|dtheta_i| <= vel_tol``
  [0.05 rad/s] for both joints.
* **Convergence time**: the first sample time after which every later sample is a
  success, up to the end of the episode; NaN if the last sample is not a success.
* **Final error**: ``max_i |e_i|`` at the last sample.
* **Peak torque** ``max |tau|`` and **effort** ``sum tau^2 dt`` (N^2 m^2 s).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "POS_TOL",
    "VEL_TOL",
    "EpisodeMetrics",
    "convergence_time",
    "episode_metrics",
    "final_error",
    "inside_tolerance",
    "joint_errors",
    "success_from_errors",
    "wrap_angle",
]

POS_TOL = 0.01
VEL_TOL = 0.05


def wrap_angle(angle: ArrayLike) -> NDArray[np.float64] | float:
    """Map angles to ``[-pi, pi)``; floats stay floats, arrays stay arrays."""
    if isinstance(angle, float):
        return (angle + math.pi) % (2.0 * math.pi) - math.pi
    wrapped = np.mod(np.asarray(angle, dtype=np.float64) + np.pi, 2.0 * np.pi) - np.pi
    return float(wrapped) if wrapped.ndim == 0 else wrapped


def success_from_errors(e1, e2, dq1, dq2, pos_tol: float = POS_TOL, vel_tol: float = VEL_TOL):
    """The success test on wrapped errors and speeds; works on floats (the env's hot path) and arrays."""
    return (abs(e1) <= pos_tol) & (abs(e2) <= pos_tol) & (abs(dq1) <= vel_tol) & (abs(dq2) <= vel_tol)


def joint_errors(state: ArrayLike, target: ArrayLike) -> NDArray[np.float64]:
    """Wrapped errors ``target - theta`` of shape ``(..., 2)``."""
    x = np.asarray(state, dtype=np.float64)
    return np.asarray(wrap_angle(np.asarray(target, dtype=np.float64) - x[..., :2]))


def inside_tolerance(
    state: ArrayLike, target: ArrayLike, pos_tol: float = POS_TOL, vel_tol: float = VEL_TOL
) -> NDArray[np.bool_] | bool:
    """Success at each sample: both wrapped errors and both speeds inside tolerance."""
    x = np.asarray(state, dtype=np.float64)
    e = joint_errors(x, target)
    ok = success_from_errors(e[..., 0], e[..., 1], x[..., 2], x[..., 3], pos_tol, vel_tol)
    return bool(ok) if np.ndim(ok) == 0 else ok


def convergence_time(times: ArrayLike, inside: ArrayLike) -> float:
    """The first time after which ``inside`` holds until the end; NaN if it does not hold at the end."""
    t = np.asarray(times, dtype=np.float64)
    ok = np.asarray(inside, dtype=bool)
    if t.shape != ok.shape or t.ndim != 1 or t.size == 0:
        raise ValueError(f"times and inside must be equal-length 1-D arrays, got {t.shape} and {ok.shape}")
    if not ok[-1]:
        return math.nan
    outside = np.flatnonzero(~ok)
    first = 0 if outside.size == 0 else outside[-1] + 1
    return float(t[first])


def final_error(state: ArrayLike, target: ArrayLike) -> float:
    """``max_i |e_i|`` of one state."""
    return float(np.max(np.abs(joint_errors(state, target))))


@dataclass(frozen=True)
class EpisodeMetrics:
    success: bool
    convergence_time: float
    final_error: float
    final_speed: float
    peak_torque: float
    effort: float
    duration: float

    def as_dict(self) -> dict[str, float | bool]:
        return asdict(self)


def episode_metrics(
    times: ArrayLike,
    states: ArrayLike,
    target: ArrayLike,
    torques: ArrayLike,
    dt: float,
    pos_tol: float = POS_TOL,
    vel_tol: float = VEL_TOL,
) -> EpisodeMetrics:
    """Metrics of one episode from its sampled ``states`` (T+1, 4) and applied ``torques`` (T,)."""
    x = np.asarray(states, dtype=np.float64)
    tau = np.asarray(torques, dtype=np.float64).reshape(-1)
    inside = np.asarray(inside_tolerance(x, target, pos_tol, vel_tol))
    t_conv = convergence_time(times, inside)
    return EpisodeMetrics(
        success=bool(not math.isnan(t_conv)),
        convergence_time=t_conv,
        final_error=final_error(x[-1], target),
        final_speed=float(np.max(np.abs(x[-1, 2:]))),
        peak_torque=float(np.max(np.abs(tau))) if tau.size else 0.0,
        effort=float(np.sum(tau**2) * dt),
        duration=float(np.asarray(times)[-1]),
    )
