"""underactuated2r: the horizontal planar 2R arm with a passive second joint.

``import underactuated2r`` registers ``Underactuated2R-v0``, ``Underactuated2RGoal-v0`` and
``Underactuated2RCycle-v0`` with Gymnasium.
"""

from gymnasium.envs.registration import register, registry

from underactuated2r.model import ArmParameters
from underactuated2r.tasks import Task, TaskDistribution, paper_cases, random_suite

__version__ = "0.1.0"

ENV_ID = "Underactuated2R-v0"
#: 1000 steps at the default dt = 0.01 s: episodes last 10 s of simulated time.
MAX_EPISODE_STEPS = 1000

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="underactuated2r.envs.underactuated2r:Underactuated2REnv",
        vector_entry_point="underactuated2r.envs.vector:Underactuated2RVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )


def __getattr__(name: str) -> type:
    # Lazy, so that ``import underactuated2r`` (which registers the env) stays light.
    if name == "SteeringExpert":
        from underactuated2r.control.expert import SteeringExpert

        return SteeringExpert
    raise AttributeError(f"module 'underactuated2r' has no attribute {name!r}")


GOAL_ENV_ID = "Underactuated2RGoal-v0"
if GOAL_ENV_ID not in registry:
    register(
        id=GOAL_ENV_ID,
        entry_point="underactuated2r.envs.underactuated2r:Underactuated2RGoalEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )

CYCLE_ENV_ID = "Underactuated2RCycle-v0"
#: One decision per cycle: 10 cycles, 10 s at the default period of 1 s, like MAX_EPISODE_STEPS.
CYCLE_MAX_EPISODE_STEPS = 10
if CYCLE_ENV_ID not in registry:
    register(
        id=CYCLE_ENV_ID,
        entry_point="underactuated2r.envs.cycle:Underactuated2RCycleEnv",
        max_episode_steps=CYCLE_MAX_EPISODE_STEPS,
    )

__all__ = [
    "CYCLE_ENV_ID",
    "CYCLE_MAX_EPISODE_STEPS",
    "ENV_ID",
    "GOAL_ENV_ID",
    "MAX_EPISODE_STEPS",
    "ArmParameters",
    "SteeringExpert",
    "Task",
    "TaskDistribution",
    "paper_cases",
    "random_suite",
]
