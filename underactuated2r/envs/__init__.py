"""Gymnasium environments of the package and their registration."""

from underactuated2r.envs.underactuated2r import Underactuated2REnv, Underactuated2RGoalEnv

__all__ = ["Underactuated2REnv", "Underactuated2RGoalEnv"]
