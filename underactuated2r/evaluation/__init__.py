"""Evaluation of policies: the harness, named policies and trained SB3 agents.

The harness (``underactuated2r.evaluation.harness``) runs any
``underactuated2r.control.base.Policy`` on a list of tasks and scores it with the
shared metrics; ``underactuated2r.evaluation.policies`` turns a ``--policy`` name or
path into one; ``underactuated2r.evaluation.agents`` loads trained SB3 agents (the
``rl`` extra, imported only when used). The task suites are re-exported for convenience.
"""

from underactuated2r.control.base import Policy
from underactuated2r.evaluation.harness import (
    EpisodeRecord,
    EvaluationResult,
    PolicyFactory,
    evaluate_policy,
    rollout,
    summarize,
)
from underactuated2r.evaluation.policies import POLICIES, PolicySource, resolve_policy
from underactuated2r.tasks import EVALUATION_SEED, paper_cases, random_suite

__all__ = [
    "EVALUATION_SEED",
    "POLICIES",
    "EpisodeRecord",
    "EvaluationResult",
    "Policy",
    "PolicyFactory",
    "PolicySource",
    "evaluate_policy",
    "paper_cases",
    "random_suite",
    "resolve_policy",
    "rollout",
    "summarize",
]
