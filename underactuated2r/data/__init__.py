"""Data in and out of the package: trajectory CSVs and Minari datasets of policy rollouts.

``underactuated2r.data.datasets`` imports Minari (the ``data`` extra) only when used.
"""

from underactuated2r.data.trajectory import TRAJECTORY_COLUMNS, Trajectory, read_trajectory_csv, write_trajectory_csv

__all__ = ["TRAJECTORY_COLUMNS", "Trajectory", "read_trajectory_csv", "write_trajectory_csv"]
