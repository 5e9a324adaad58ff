"""Named policies: what a ``--policy`` argument (``expert``, ``paper`` or an SB3 agent path) resolves to.

Every command line tool and ``underactuated2r.data.datasets.create_dataset`` turn
their policy argument into a ``PolicySource`` here: how to build the policy on an
env, and which env (id and kwargs) it expects.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym

from underactuated2r import ENV_ID
from underactuated2r._validate import choice
from underactuated2r.control.base import Policy

__all__ = ["POLICIES", "PolicySource", "resolve_policy"]

#: The policies known by name; anything else must be a path to an SB3 agent.
POLICIES = ("expert", "paper")


@dataclass
class PolicySource:
    """A resolved ``--policy``: how to build it on an env, and which env it expects."""

    name: str
    build: Callable[[gym.Env], Any]
    env_id: str = ENV_ID
    env_kwargs: dict[str, Any] = field(default_factory=dict)


def resolve_policy(policy: str | Path, coefficients: str = "printed") -> PolicySource:
    """``"expert"`` (SteeringExpert), ``"paper"`` (the paper's scheme) or a path to an SB3 agent.

    An SB3 agent is a folder written by ``baselines/train.py`` or a model ``.zip``; its
    ``config.yml``, when present, supplies the env id and env kwargs it was trained on.
    Raises ``ValueError`` naming ``policy`` for anything else.
    """
    if isinstance(policy, str) and policy == "expert":
        from underactuated2r.control import SteeringExpert

        return PolicySource("expert", SteeringExpert.from_env)
    if isinstance(policy, str) and policy == "paper":
        from underactuated2r.control import PaperSchemeController

        choice("coefficients", coefficients, ("printed", "derived"))

        def build_paper_scheme(env: gym.Env) -> Policy:
            return PaperSchemeController.from_env(env, coefficients=coefficients)

        return PolicySource(f"paper-{coefficients}", build_paper_scheme)
    path = Path(policy)
    if not path.exists():
        raise ValueError(
            f"policy must be one of {POLICIES} or a path to an SB3 agent folder or model .zip; no such file: {policy}"
        )
    try:
        from underactuated2r.evaluation.agents import SB3Agent
    except ImportError as exc:  # pragma: no cover - the rl extra is missing
        raise ImportError(f"SB3 policies need the rl extra: pip install 'underactuated2r[rl]' ({exc})") from exc
    try:
        agent = SB3Agent.load(path)
    except ValueError:
        raise
    except Exception as exc:  # a corrupt zip or an unknown algorithm: still a bad --policy
        raise ValueError(f"policy {policy}: not a loadable SB3 agent ({type(exc).__name__}: {exc})") from exc
    # A residual agent is itself the factory: it builds its expert on each env.
    build = agent if callable(agent) else lambda env: agent
    return PolicySource(f"sb3:{path}", build, env_id=agent.env_id, env_kwargs=agent.env_kwargs)
