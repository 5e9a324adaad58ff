"""Gymnasium environments of the package and their registration."""

from underactuated2r.envs.cycle import CycleExecutor, CyclePolicy, Underactuated2RCycleEnv
from underactuated2r.envs.underactuated2r import Underactuated2REnv, Underactuated2RGoalEnv

__all__ = ["CycleExecutor", "CyclePolicy", "Underactuated2RCycleEnv", "Underactuated2REnv", "Underactuated2RGoalEnv"]
