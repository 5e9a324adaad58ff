"""The trajectory CSV written by ``underactuated2r rollout --csv`` and read by ``underactuated2r plot``.

One header row, then one row per sample (``T + 1`` rows for an episode of ``T`` steps)::

    time,theta1,theta2,dtheta1,dtheta2,tau,theta1_target,theta2_target,error1,error2

* ``time`` (s); ``theta1``, ``theta2`` (rad, unwrapped, as simulated); ``dtheta1``,
  ``dtheta2`` (rad/s);
* ``tau`` (N m): the torque held from this row's time to the next row's; the last row
  has ``nan`` since no torque follows it;
* ``theta1_target``, ``theta2_target`` (rad): the target;
* ``error1``, ``error2`` (rad): the wrapped errors ``target - theta`` in ``[-pi, pi)``.

Numbers are written with ``repr`` precision, so a file read back gives the same floats.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from underactuated2r.metrics import joint_errors

__all__ = [
    "TRAJECTORY_COLUMNS",
    "Trajectory",
    "read_trajectory_csv",
    "write_trajectory_csv",
]

TRAJECTORY_COLUMNS = (
    "time",
    "theta1",
    "theta2",
    "dtheta1",
    "dtheta2",
    "tau",
    "theta1_target",
    "theta2_target",
    "error1",
    "error2",
)


@dataclass(frozen=True)
class Trajectory:
    """One episode: ``times`` (T+1,), ``states`` (T+1, 4), ``torques`` (T,), ``targets`` (T+1, 2)."""

    times: NDArray[np.float64]
    states: NDArray[np.float64]
    torques: NDArray[np.float64]
    targets: NDArray[np.float64]

    @property
    def target(self) -> NDArray[np.float64]:
        """The target of the last sample (every sample has the same one in a rollout)."""
        return self.targets[-1]

    @property
    def errors(self) -> NDArray[np.float64]:
        return joint_errors(self.states, self.targets)


def write_trajectory_csv(
    path: str | Path, times: ArrayLike, states: ArrayLike, torques: ArrayLike, target: ArrayLike
) -> Path:
    """Write one episode in the documented layout; ``target`` is (2,) or (T+1, 2)."""
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    x = np.asarray(states, dtype=np.float64)
    tau = np.asarray(torques, dtype=np.float64).reshape(-1)
    if x.shape != (t.size, 4) or tau.size != t.size - 1:
        raise ValueError(
            f"times (T+1,), states (T+1, 4) and torques (T,) must agree; got {t.shape}, {x.shape}, {tau.shape}"
        )
    targets = np.broadcast_to(np.asarray(target, dtype=np.float64), (t.size, 2))
    errors = joint_errors(x, targets)
    tau_rows = np.append(tau, np.nan)
    out = Path(path)
    with out.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(TRAJECTORY_COLUMNS)
        for k in range(t.size):
            row = (t[k], *x[k], tau_rows[k], *targets[k], *errors[k])
            writer.writerow([repr(float(v)) for v in row])
    return out


def read_trajectory_csv(path: str | Path) -> Trajectory:
    """Read a file written by ``write_trajectory_csv``; ``ValueError`` naming what is wrong otherwise."""
    source = Path(path)
    if not source.is_file():
        raise ValueError(f"trajectory file not found: {source}")
    with source.open(newline="") as handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if header is None or tuple(h.strip() for h in header) != TRAJECTORY_COLUMNS:
            raise ValueError(f"{source}: the header must be {','.join(TRAJECTORY_COLUMNS)}, got {header!r}")
        try:
            rows = np.array([[float(v) for v in row] for row in reader if row], dtype=np.float64)
        except ValueError as exc:
            raise ValueError(f"{source}: every cell must be a number ({exc})") from exc
    if rows.ndim != 2 or rows.shape[0] < 2 or rows.shape[1] != len(TRAJECTORY_COLUMNS):
        raise ValueError(f"{source}: need at least two rows of {len(TRAJECTORY_COLUMNS)} numbers")
    return Trajectory(times=rows[:, 0], states=rows[:, 1:5], torques=rows[:-1, 5], targets=rows[:, 6:8])
