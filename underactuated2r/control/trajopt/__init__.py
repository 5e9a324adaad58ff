"""The physical limit: time-optimal rest-to-rest maneuvers by multiple shooting (CasADi + IPOPT).

The package's modules, one job each:

- ``underactuated2r.control.trajopt.dynamics``: Eq. (1) and the env's RK4 step in
  CasADi, checked against ``underactuated2r.model``;
- ``underactuated2r.control.trajopt.transcription``: the rest-to-rest NLP (free-time
  or minimum-effort at a fixed time) and one IPOPT solve of it;
- ``underactuated2r.control.trajopt.planner``: ``TimeOptimalPlanner``, the
  multi-start solve, its refinement and its rounding to whole env steps;
- ``underactuated2r.control.trajopt.verification``: ``replay``, a plan executed
  in the env.

casadi is in the ``trajopt`` extra. Importing this package does not import it; the first
NLP that is built does, through ``import_casadi``.
"""

from __future__ import annotations

from underactuated2r._deprecation import moved_names
from underactuated2r.control.trajopt.dynamics import (
    casadi_accelerations,
    casadi_dynamics,
    casadi_step,
    coefficient_key,
    import_casadi,
)
from underactuated2r.control.trajopt.planner import TimeOptimalPlanner, TimeOptimalResult, TrajoptConfig
from underactuated2r.control.trajopt.transcription import (
    CONVERGED_STATUSES,
    OBJECTIVES,
    SolverSettings,
    TrajectorySolution,
    resample,
    rest_goal,
    solve_rest_to_rest,
)
from underactuated2r.control.trajopt.verification import FEEDBACKS, ReplayResult, replay

__all__ = [
    "CONVERGED_STATUSES",
    "FEEDBACKS",
    "OBJECTIVES",
    "ReplayResult",
    "SolverSettings",
    "TimeOptimalPlanner",
    "TimeOptimalResult",
    "TrajectorySolution",
    "TrajoptConfig",
    "casadi_accelerations",
    "casadi_dynamics",
    "casadi_step",
    "coefficient_key",
    "import_casadi",
    "replay",
    "resample",
    "rest_goal",
    "solve_rest_to_rest",
]

# The success tolerances belong to underactuated2r.metrics; these names still resolve here.
__getattr__ = moved_names(__name__, {name: f"underactuated2r.metrics:{name}" for name in ("POS_TOL", "VEL_TOL")})
