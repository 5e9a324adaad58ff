"""Verification by replay: a planned torque profile executed in ``Underactuated2R-v0``.

``replay`` steps the env with the plan's torques, one interval per env step,
optionally corrected by feedback along the plan, and scores the result with the shared
metrics, so a plan's claimed time is checked against the env itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from underactuated2r._validate import choice, positive
from underactuated2r.control.trajopt.transcription import TrajectorySolution
from underactuated2r.metrics import episode_metrics, joint_errors, wrap_angle
from underactuated2r.model import ArmParameters, torque_for_acceleration
from underactuated2r.tasks import Task

__all__ = ["FEEDBACKS", "ReplayResult", "replay"]

FloatArray = NDArray[np.float64]
FEEDBACKS = ("none", "theta1", "tvlqr")


@dataclass
class ReplayResult:
    """A torque profile executed in the env.

    Attributes:
        feedback: ``"none"`` (open loop), ``"theta1"`` (computed-torque PD on joint 1) or
            ``"tvlqr"`` (full-state TVLQR along the plan).
        final_error: max |wrapped joint error| at the end of the profile (rad).
        final_speed: max |speed| there (rad/s).
        success: inside the shared tolerance at the end.
        convergence_time: the shared metric over the replay (NaN if not a success at the end).
        times, states, torques: the executed trajectory.
    """

    feedback: str
    final_error: float
    final_speed: float
    success: bool
    convergence_time: float
    times: FloatArray
    states: FloatArray
    torques: FloatArray


def replay(
    solution: TrajectorySolution,
    task: Task,
    env_kwargs: dict[str, Any] | None = None,
    feedback: str = "none",
    *,
    bandwidth: float = 20.0,
    model: ArmParameters | None = None,
) -> ReplayResult:
    """Execute ``solution``'s torque profile in ``Underactuated2R-v0``, one interval per env step.

    The solution must have one interval per env step (``TimeOptimalResult.replay``).
    ``feedback="theta1"`` adds a computed-torque PD on joint 1 of ``bandwidth`` rad/s
    (critically damped); ``"tvlqr"`` adds the expert's TVLQR gains along the plan. Both use
    ``model`` (default: the env's nominal parameters) for the correction.
    """
    import gymnasium as gym

    from underactuated2r import ENV_ID
    from underactuated2r.control.tracking import state_deviation, tvlqr_gains

    choice("feedback", feedback, FEEDBACKS)
    bandwidth = positive("bandwidth", bandwidth)
    env = gym.make(ENV_ID, **(env_kwargs or {}))
    try:
        base = env.unwrapped
        if not math.isclose(solution.interval, base.dt, rel_tol=1e-9):
            raise ValueError(
                f"solution.interval must equal the env's dt = {base.dt} s to replay exactly, got {solution.interval}"
            )
        arm = model or base.params
        _, info = env.reset(options=task.options())
        plan_x, plan_u = solution.states, solution.torques
        gains = tvlqr_gains(arm, plan_x, plan_u, base.dt, base.substeps) if feedback == "tvlqr" else None
        times, states, torques = [0.0], [info["state"]], []
        for k in range(plan_u.size):
            x = info["state"]
            tau = float(plan_u[k])
            if feedback == "theta1":
                e = float(wrap_angle(plan_x[k, 0] - x[0]))
                de = plan_x[k, 2] - x[2]
                extra = bandwidth**2 * e + 2.0 * bandwidth * de
                tau += float(torque_for_acceleration(arm, x, extra)) - float(torque_for_acceleration(arm, x, 0.0))
            elif gains is not None:
                tau -= float(gains[k] @ state_deviation(x, plan_x[k]))
            action = np.array([tau / base.torque_limit], dtype=np.float32)
            _, _, _, _, info = env.step(action)
            times.append(info["time"])
            states.append(info["state"])
            torques.append(info["torque"])
        t, xs, us = np.asarray(times), np.asarray(states), np.asarray(torques)
        metrics = episode_metrics(t, xs, task.target, us, base.dt, base.pos_tol, base.vel_tol)
        err = np.abs(joint_errors(xs[-1], task.target))
        return ReplayResult(
            feedback=feedback,
            final_error=float(np.max(err)),
            final_speed=float(np.max(np.abs(xs[-1, 2:]))),
            success=bool(np.all(err <= base.pos_tol) and np.all(np.abs(xs[-1, 2:]) <= base.vel_tol)),
            convergence_time=metrics.convergence_time,
            times=t,
            states=xs,
            torques=us,
        )
    finally:
        env.close()
