"""Tolerance curriculum: an SB3 callback that tightens the training envs' success tolerance.

A sparse reward at the project's tolerance (0.01 rad, 0.05 rad/s) is almost never
earned by a random policy, so hindsight relabelling has little to work with. The
curriculum starts wide (0.35 rad, 1 rad/s by default) and moves one level down a
geometric ladder to the final tolerance whenever the success rate of the last
``window`` finished training episodes reaches ``promote_at``. It acts through each
env's ``set_tolerance``, so rewards, ``is_success`` and HER's relabelled rewards follow;
evaluation envs are separate and keep the standard tolerance.

Use it from an rl-baselines3-zoo hyperparameter file::

    callback:
      - underactuated2r.envs.curriculum.ToleranceCurriculum:
          start_pos_tol: 0.35
          end_pos_tol: 0.01

With ``state_path`` set (``baselines/train.py`` sets it to ``<run>/curriculum.json``), the
level is saved on each change and restored when a run resumes from a checkpoint.
"""

from __future__ import annotations

import json
from collections import deque
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from underactuated2r._validate import positive
from underactuated2r.metrics import POS_TOL, VEL_TOL

__all__ = ["ToleranceCurriculum", "tolerance_ladder"]


def tolerance_ladder(
    start_pos_tol: float, end_pos_tol: float, start_vel_tol: float, end_vel_tol: float, levels: int
) -> list[tuple[float, float]]:
    """``levels`` (position, speed) tolerances, geometric from the start pair to the end pair."""
    if int(levels) != levels or levels < 2:
        raise ValueError(f"levels must be an integer >= 2, got {levels!r}")
    for name, value in (
        ("start_pos_tol", start_pos_tol),
        ("end_pos_tol", end_pos_tol),
        ("start_vel_tol", start_vel_tol),
        ("end_vel_tol", end_vel_tol),
    ):
        positive(name, value)
    if end_pos_tol > start_pos_tol or end_vel_tol > start_vel_tol:
        raise ValueError("end_pos_tol and end_vel_tol must not exceed start_pos_tol and start_vel_tol")
    pos = np.geomspace(start_pos_tol, end_pos_tol, int(levels))
    vel = np.geomspace(start_vel_tol, end_vel_tol, int(levels))
    return [(float(p), float(v)) for p, v in zip(pos, vel, strict=True)]


class ToleranceCurriculum(BaseCallback):
    """Tighten the training envs' tolerance one ladder level at a time as training episodes succeed.

    ``level`` indexes ``ladder``; ``history`` lists ``(num_timesteps, level)`` at each change.
    """

    def __init__(
        self,
        start_pos_tol: float = 0.35,
        end_pos_tol: float = POS_TOL,
        start_vel_tol: float = 1.0,
        end_vel_tol: float = VEL_TOL,
        levels: int = 6,
        promote_at: float = 0.5,
        window: int = 50,
        state_path: str | Path | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        self.ladder = tolerance_ladder(start_pos_tol, end_pos_tol, start_vel_tol, end_vel_tol, levels)
        if not 0.0 < promote_at <= 1.0:
            raise ValueError(f"promote_at must lie in (0, 1], got {promote_at!r}")
        if int(window) != window or window < 1:
            raise ValueError(f"window must be an integer >= 1, got {window!r}")
        self.promote_at, self.window = float(promote_at), int(window)
        self.state_path = None if state_path is None else Path(state_path)
        self.level = 0
        self.history: list[tuple[int, int]] = []
        self._outcomes: deque[bool] = deque(maxlen=self.window)

    @property
    def tolerance(self) -> tuple[float, float]:
        """The current (position, speed) tolerance of the training envs."""
        return self.ladder[self.level]

    def _on_training_start(self) -> None:
        if self.state_path is not None and self.state_path.is_file():
            saved = json.loads(self.state_path.read_text())
            self.level = min(int(saved["level"]), len(self.ladder) - 1)
            self.history = [tuple(item) for item in saved.get("history", [])]
        self._apply()

    def _on_step(self) -> bool:
        for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
            if done:
                self._outcomes.append(bool(info.get("is_success", False)))
        full = len(self._outcomes) == self.window
        if full and self.level < len(self.ladder) - 1 and np.mean(self._outcomes) >= self.promote_at:
            self.level += 1
            self.history.append((int(self.num_timesteps), self.level))
            self._outcomes.clear()
            self._apply()
            if self.state_path is not None:
                self.state_path.write_text(json.dumps({"level": self.level, "history": self.history}))
        self.logger.record("curriculum/pos_tol", self.tolerance[0])
        return True

    def _apply(self) -> None:
        self.training_env.env_method("set_tolerance", *self.tolerance)
