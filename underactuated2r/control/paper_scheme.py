"""The seed paper's iterative-steering scheme, exactly as published (Eqs. 33, 42-44).

Each cycle of length ``period`` starts from the measured state and commands the joint-1
acceleration of Eq. (33)::

    u(s) = a1 s + a2 s^2 + a3 s^3 - (10 a1 + 5 a2 + 5/2 a3) s^4 + (9 a1 + 4 a2 + 3/2 a3) s^5,   s = t / period,

realised by the torque ``model.torque_for_acceleration(params, state, u)``. The
coefficients solve Eq. (42) for ``a2`` and Eqs. (43)-(44) for ``(a1, a3)`` by
Newton-Raphson, as in the paper, with one of two coefficient sets:

* ``"printed"``: the Appendix's ``b``, ``c`` and ``p`` formulas exactly as printed;
* ``"derived"``: the ``b``, ``c`` obtained by expanding Eqs. (34)-(38) exactly (here with
  rational arithmetic; ``underactuated2r.analysis.paper_equations`` re-derives them with
  sympy and the tests compare) and the ``p`` obtained by substituting (42) into (37)
  and (41) correctly.

With the derived set, Eq. (43) says ``int_0^1 z1^2 ds = 0`` after substituting (42), a
convex quadratic in ``(a1, a3)`` whose minimum is at least ``((1 - eta1) e1)^2`` by
Cauchy-Schwarz. The controller computes that minimum in closed form each cycle; when it
is positive the cycle is flagged ``no_real_solution`` (a proof, not a Newton failure) and
the arm is held still (``u = 0``).

Approximation point. The paper's constants ``H c20``, ``psi1``, ``psi2`` need an
equilibrium ``theta20``. We use the *target* ``theta2d`` (default
``approximation_point="target"``): the paper approximates at the equilibrium it
stabilises, the target is kept off the singular set ``theta2 = k pi / 2`` by the task
distribution while the measured ``theta2`` may wander onto it, and a fixed point keeps
the coefficients constant over an episode. Eq. (41) involves only increments of ``z4``,
which is linear in ``x``, so the equations keep their printed form for either choice;
``"cycle_start"`` (the measured ``theta2`` at each cycle start) is available for
comparison.

Period. The paper uses ``T = 1`` s. For another period the equations are solved for
``T^2 a`` (the T = 1 problem) and scaled back, which is exact for the nilpotent model.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from underactuated2r import model
from underactuated2r._deprecation import moved_names
from underactuated2r._validate import choice, finite_array, positive
from underactuated2r.control.base import Controller
from underactuated2r.control.planner import paper_family_coefficients
from underactuated2r.metrics import wrap_angle

__all__ = [
    "DERIVED",
    "PRINTED",
    "CoefficientSet",
    "PaperCyclePlan",
    "PaperSchemeController",
    "p_coefficients",
    "plan_cycle",
]

CoefficientName = Literal["printed", "derived"]

# --------------------------------------------------------------------------------------
# Exact polynomial arithmetic on ascending coefficient lists of Fractions
# --------------------------------------------------------------------------------------

Poly = tuple[Fraction, ...]


def _mul(p: Poly, q: Poly) -> Poly:
    out = [Fraction(0)] * (len(p) + len(q) - 1)
    for i, a in enumerate(p):
        for j, b in enumerate(q):
            out[i + j] += a * b
    return tuple(out)


def _antiderivative(p: Poly) -> Poly:
    return (Fraction(0), *(a / (k + 1) for k, a in enumerate(p)))


def _integral_01(p: Poly) -> Fraction:
    return sum((a / (k + 1) for k, a in enumerate(p)), Fraction(0))


#: z1 = a1 phi1 + a2 phi2 + a3 phi3 (Eq. 34), ascending powers of s.
PHI: tuple[Poly, ...] = tuple(
    tuple(Fraction(v) for v in row.split())
    for row in ("0 0 1/2 0 0 -2 3/2", "0 0 0 1/3 0 -1 2/3", "0 0 0 0 1/4 -1/2 1/4")
)
#: Pairs (i, j) in the order of b1..b6 / c1..c6: a1^2, a2^2, a3^2, a1 a2, a1 a3, a2 a3.
PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
#: xi1 = int_0^1 z1 ds = a1/21 + a2/84 + a3/420 (Eq. 35/40).
XI1 = tuple(_integral_01(p) for p in PHI)
D1, D3 = XI1[0] / XI1[1], XI1[2] / XI1[1]  # 4 and 1/5 of Eq. (42)


def _derived_quadratic(weighted: bool) -> tuple[Fraction, ...]:
    """Coefficients of int z1^2 (``weighted=False``) or of int_0^1 int_0^s z1^2 (``True``) on PAIRS."""
    out = []
    for i, j in PAIRS:
        prod = _mul(PHI[i], PHI[j])
        value = _integral_01(_antiderivative(prod)) if weighted else _integral_01(prod)
        out.append(value if i == j else 2 * value)
    return tuple(out)


def _sum_terms(terms: str) -> Fraction:
    return sum((Fraction(t) for t in terms.split()), Fraction(0))


#: The Appendix's b1..b6 and c1..c6, term by term as printed.
PRINTED_B_TERMS = (
    "1/20 4/11 9/52 -1/4 1/6 -1/2",
    "1/63 1/11 4/117 -2/27 1/45 -1/9",
    "1/144 1/44 1/208 -1/40 1/88 -1/48",
    "1/18 4/27 1/10 -1/8 4/11 -1/4 2/27 -2/9 2/13",
    "1/28 -1/10 3/44 -1/16 2/11 -1/8 1/36 -1/12 3/52",
    "1/48 -1/20 1/33 -1/27 1/11 -1/18 1/60 -1/24 1/39",
)
PRINTED_C_TERMS = (
    "1/120 4/132 9/728 -1/36 1/60 -1/26",
    "1/504 1/132 4/1638 -1/135 1/495 -1/117",
    "1/1440 1/528 1/2912 -1/440 1/1056 -1/624",
    "1/126 -2/135 1/110 -1/72 1/33 -1/26 1/135 -2/117 1/91",
    "1/224 -1/110 1/176 -1/144 1/66 -1/104 1/360 -1/156 1/728",
    "1/432 -1/220 1/396 -1/270 1/132 -1/234 1/660 -1/312 1/546",
)


@dataclass(frozen=True)
class CoefficientSet:
    """``b`` of Eq. (37), ``c`` of Eq. (38) (``D = (c . a a) / (2 H c20)``) and which p-formulas to use."""

    name: CoefficientName
    b: tuple[Fraction, ...]
    c: tuple[Fraction, ...]


PRINTED = CoefficientSet(
    "printed", tuple(_sum_terms(t) for t in PRINTED_B_TERMS), tuple(_sum_terms(t) for t in PRINTED_C_TERMS)
)
# Eq. (38) reads z4(1) = -int_0^1 z3 = D, and z3 = int z1^2 / (2 H c20): so c carries a minus sign.
DERIVED = CoefficientSet("derived", _derived_quadratic(False), tuple(-v for v in _derived_quadratic(True)))
COEFFICIENT_SETS: dict[str, CoefficientSet] = {"printed": PRINTED, "derived": DERIVED}


def _p_row(k: Sequence[float], d4: float, printed: bool) -> list[float]:
    """p_i1..p_i5 and the d4^2 part of p_i6 from the quadratic-form coefficients ``k`` (b or c)."""
    k1, k2, k3, k4, k5, k6 = k
    d1, d3 = float(D1), float(D3)
    if printed:  # the Appendix verbatim
        return [
            k2 * d1**2 - k4 * d1 + k1,
            k2 * d3**2 - k4 * d3 + k3,
            2 * k2 * d1 * d3 - k4 * d1 - k4 * d3 + k5,
            2 * k2 * d1 * d4 - k4 * d4,
            2 * k2 * d1 * d3 - k4 * d4,
            k2 * d4**2,
        ]
    # a2 = -(d1 a1 + d3 a3 + d4) substituted into k1 a1^2 + k2 a2^2 + k3 a3^2 + k4 a1 a2 + k5 a1 a3 + k6 a2 a3.
    return [
        k2 * d1**2 - k4 * d1 + k1,
        k2 * d3**2 - k6 * d3 + k3,
        2 * k2 * d1 * d3 - k4 * d3 - k6 * d1 + k5,
        2 * k2 * d1 * d4 - k4 * d4,
        2 * k2 * d3 * d4 - k6 * d4,
        k2 * d4**2,
    ]


def p_coefficients(
    coefficients: CoefficientSet, e1: float, e2: float, eta: tuple[float, float], H: float, theta20: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(p11..p16, p21..p26)`` of Eqs. (43)-(44) for errors ``e1, e2`` (rad) at the approximation point ``theta20``."""
    s20, c20 = math.sin(theta20), math.cos(theta20)
    psi1 = (1 + H * c20) / (2 * H**2 * s20 * c20)
    psi2 = 1 / (2 * H**2 * s20 * c20)
    psi3 = 1 / (2 * H * c20)
    d4 = -(1 - eta[0]) * e1 / float(XI1[1])  # -84 (1 - eta1) e1
    printed = coefficients.name == "printed"
    p1 = _p_row([float(v) for v in coefficients.b], d4, printed)
    p2 = _p_row([float(v) for v in coefficients.c], d4, printed)
    # The Appendix writes psi2/psi3 on the e1 term; Eq. (41) gives psi1/psi3.
    e1_factor = psi2 / psi3 if printed else psi1 / psi3
    p2[5] += -(psi2 / psi3) * (1 - eta[1]) * e2 - e1_factor * (1 - eta[0]) * e1
    return np.array(p1), np.array(p2)


def _quadratic(p: NDArray[np.float64], a1: float, a3: float) -> float:
    return p[0] * a1**2 + p[1] * a3**2 + p[2] * a1 * a3 + p[3] * a1 + p[4] * a3 + p[5]


def _gradient(p: NDArray[np.float64], a1: float, a3: float) -> tuple[float, float]:
    return 2 * p[0] * a1 + p[2] * a3 + p[3], 2 * p[1] * a3 + p[2] * a1 + p[4]


@dataclass(frozen=True)
class DefiniteCertificate:
    """A proof that ``q(a1, a3) = 0`` has no real root: q is definite with an extremum of the same sign."""

    equation: int  # 43 or 44
    extremum: float
    scale: float


def no_real_solution_certificate(
    p1: NDArray[np.float64], p2: NDArray[np.float64], rtol: float = 1e-9
) -> DefiniteCertificate | None:
    """Check each quadratic for definiteness; a positive minimum (or negative maximum) rules out real roots."""
    for equation, p in ((43, p1), (44, p2)):
        hessian = np.array([[2 * p[0], p[2]], [p[2], 2 * p[1]]])
        det = float(np.linalg.det(hessian))
        if det <= 0:
            continue
        linear = np.array([p[3], p[4]])
        stationary = -np.linalg.solve(hessian, linear)
        extremum = float(p[5] + 0.5 * linear @ stationary)
        scale = float(abs(p[5]) + abs(linear @ stationary) + 1e-300)
        if hessian[0, 0] > 0 and extremum > rtol * scale:
            return DefiniteCertificate(equation, extremum, scale)
        if hessian[0, 0] < 0 and extremum < -rtol * scale:
            return DefiniteCertificate(equation, extremum, scale)
    return None


#: Fixed Newton-Raphson starting points, in units of |d4| (the natural size of the coefficients).
INITIAL_GUESSES: tuple[tuple[float, float], ...] = tuple(
    (g1, g3) for g1 in (-3.0, -1.0, -0.3, 0.3, 1.0, 3.0) for g3 in (-30.0, -10.0, -3.0, 0.0, 3.0, 10.0, 30.0)
)


@dataclass(frozen=True)
class NewtonResult:
    converged: bool
    a1: float
    a3: float
    residual: float
    iterations: int
    n_converged_starts: int


def newton_raphson(
    p1: NDArray[np.float64],
    p2: NDArray[np.float64],
    d4: float,
    max_iterations: int = 60,
    rtol: float = 1e-10,
) -> NewtonResult:
    """Solve q1 = q2 = 0 from every fixed guess; keep the converged root of least ``int u^2`` (deterministic).

    The paper does not say which root to take when several exist; least effort is the
    natural choice and, being a fixed rule over a fixed guess list, keeps runs repeatable.
    """
    tol = rtol * (1.0 + abs(p1[5]) + abs(p2[5]))
    scale = max(abs(d4), 1e-3)
    best: tuple[float, float, float, float, int] | None = None  # effort, a1, a3, residual, iterations
    n_ok = 0
    last = (math.nan, math.nan, math.inf, 0)
    for g1, g3 in INITIAL_GUESSES:
        a1, a3 = g1 * scale, g3 * scale
        residual = math.inf
        iterations = 0
        for iterations in range(1, max_iterations + 1):  # noqa: B007 - the count is reported after the loop
            r1, r2 = _quadratic(p1, a1, a3), _quadratic(p2, a1, a3)
            residual = math.hypot(r1, r2)
            if not math.isfinite(residual):
                break
            if residual <= tol:
                break
            j11, j12 = _gradient(p1, a1, a3)
            j21, j22 = _gradient(p2, a1, a3)
            det = j11 * j22 - j12 * j21
            if det == 0 or not math.isfinite(det):
                break
            a1 -= (j22 * r1 - j12 * r2) / det
            a3 -= (-j21 * r1 + j11 * r2) / det
        last = (a1, a3, residual, iterations)
        if residual <= tol:
            n_ok += 1
            effort = _effort(a1, -(float(D1) * a1 + float(D3) * a3 + d4), a3)
            if best is None or effort < best[0] - 1e-12 * max(1.0, effort):
                best = (effort, a1, a3, residual, iterations)
    if best is None:
        return NewtonResult(False, last[0], last[1], last[2], last[3], 0)
    return NewtonResult(True, best[1], best[2], best[3], best[4], n_ok)


def _effort(a1: float, a2: float, a3: float) -> float:
    c = paper_family_coefficients(a1, a2, a3)
    sq = np.convolve(c, c)
    return float(np.sum(sq / np.arange(1, sq.size + 1)))


@dataclass(frozen=True)
class PaperCyclePlan:
    """One cycle of the paper's scheme, Eqs. (42)-(44); ``status`` is ``solved``, ``no_real_solution``, ``newton_failed`` or ``singular_point``."""

    status: str
    polynomial: NDArray[np.float64]  # ascending coefficients of u(s), rad/s^2
    a: tuple[float, float, float]
    residual: float
    iterations: int
    n_converged_starts: int
    e1: float
    e2: float
    theta20: float
    p1: tuple[float, ...]
    p2: tuple[float, ...]
    certificate: DefiniteCertificate | None = None
    cauchy_schwarz_bound: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        return {
            "status": self.status,
            "a1": float(self.a[0]),
            "a2": float(self.a[1]),
            "a3": float(self.a[2]),
            "residual": self.residual,
            "iterations": self.iterations,
            "n_converged_starts": self.n_converged_starts,
            "e1": self.e1,
            "e2": self.e2,
            "theta20": self.theta20,
            "p1": [float(v) for v in self.p1],
            "p2": [float(v) for v in self.p2],
            "polynomial": [float(v) for v in self.polynomial],
            "certificate_equation": None if self.certificate is None else self.certificate.equation,
            "certificate_extremum": None if self.certificate is None else self.certificate.extremum,
            "cauchy_schwarz_bound": self.cauchy_schwarz_bound,
        }


SINGULAR_TOLERANCE = 1e-6


def plan_cycle(
    coefficients: CoefficientSet,
    e1: float,
    e2: float,
    theta20: float,
    H: float,
    eta: tuple[float, float] = (0.5, 0.5),
    period: float = 1.0,
) -> PaperCyclePlan:
    """Solve (42)-(44) for one cycle; never raises on unsolvable data, returns a ``status`` instead."""
    zero = np.zeros(6)
    bound = float(((1 - eta[0]) * e1) ** 2)
    s20, c20 = math.sin(theta20), math.cos(theta20)
    if abs(s20 * c20) < SINGULAR_TOLERANCE:
        return PaperCyclePlan(
            "singular_point", zero, (0.0, 0.0, 0.0), math.nan, 0, 0, e1, e2, theta20, (), (), None, bound
        )
    p1, p2 = p_coefficients(coefficients, e1, e2, eta, H, theta20)
    certificate = no_real_solution_certificate(p1, p2)
    if certificate is not None:
        return PaperCyclePlan(
            "no_real_solution", zero, (0.0, 0.0, 0.0), math.nan, 0, 0, e1, e2, theta20, tuple(p1), tuple(p2),
            certificate, bound,
        )  # fmt: skip
    d4 = -(1 - eta[0]) * e1 / float(XI1[1])
    result = newton_raphson(p1, p2, d4)
    a2 = -(float(D1) * result.a1 + float(D3) * result.a3 + d4)
    status = "solved" if result.converged else "newton_failed"
    scaled = (result.a1 / period**2, a2 / period**2, result.a3 / period**2)
    poly = paper_family_coefficients(*scaled) if result.converged else zero
    return PaperCyclePlan(
        status, poly, scaled, result.residual, result.iterations, result.n_converged_starts, e1, e2, theta20,
        tuple(p1), tuple(p2), None, bound,
    )  # fmt: skip


class PaperSchemeController(Controller):
    """The cyclic controller of the seed paper (Eqs. 33, 42-44), SB3-style ``predict`` / ``reset``.

    Args:
        params: the arm (only ``params.H`` enters the plan; the torque uses the full model).
        dt: the env's control step (s); ``period`` must be a whole number of steps.
        torque_limit: the env's torque limit (N m).
        period: cycle length T (s), > 0; the paper uses 1 s.
        eta: contraction ratios (eta1, eta2) of Eq. (29), each in (0, 1).
        coefficients: ``"printed"`` (the Appendix verbatim) or ``"derived"`` (exact).
        approximation_point: ``"target"`` (theta20 = theta2d) or ``"cycle_start"``.
        speed_scale: the env's observation speed scale.

    ``diagnostics["cycles"]`` holds, per cycle, the measured state at its start, the
    errors, the Newton-Raphson outcome (converged, residual, coefficients) and, when the
    equations are proved unsolvable, the certificate. Failure of any kind holds still
    (commands ``u = 0``) for that cycle; nothing is raised mid-episode.
    """

    def __init__(
        self,
        params: model.ArmParameters,
        dt: float,
        torque_limit: float,
        period: float = 1.0,
        eta: tuple[float, float] = (0.5, 0.5),
        coefficients: CoefficientName = "printed",
        approximation_point: Literal["target", "cycle_start"] = "target",
        speed_scale: float = 10.0,
    ) -> None:
        super().__init__(dt, torque_limit, speed_scale)
        if not isinstance(params, model.ArmParameters):
            raise ValueError(f"params must be an ArmParameters, got {type(params).__name__}")
        period = positive("period", period)
        steps = round(period / self.dt)
        if steps < 1 or abs(steps * self.dt - period) > 1e-9 * max(1.0, period):
            raise ValueError(f"period must be a whole multiple of dt = {self.dt} s, got {period!r}")
        eta_pair = finite_array("eta", eta, shape=(2,))
        if not np.all((eta_pair > 0.0) & (eta_pair < 1.0)):
            raise ValueError(f"eta must be two numbers in (0, 1), got {eta!r}")
        choice("coefficients", coefficients, COEFFICIENT_SETS)
        choice("approximation_point", approximation_point, ("target", "cycle_start"))
        self.params = params
        self.period = period
        self.steps_per_cycle = int(steps)
        self.eta: tuple[float, float] = (float(eta_pair[0]), float(eta_pair[1]))
        self.coefficient_set = COEFFICIENT_SETS[coefficients]
        self.approximation_point = approximation_point
        self._plan: PaperCyclePlan | None = None
        self.reset()

    @classmethod
    def from_env(cls, env: Any, **overrides: Any) -> PaperSchemeController:
        kwargs = cls.settings_from_env(env)
        kwargs.update(overrides)
        return cls(**kwargs)

    def reset(self) -> None:
        super().reset()
        self._plan = None
        self.diagnostics = {"coefficients": self.coefficient_set.name, "cycles": [], "status_counts": {}}

    def _replan(self, state: NDArray[np.float64], target: NDArray[np.float64]) -> PaperCyclePlan:
        e1 = float(wrap_angle(float(target[0] - state[0])))
        e2 = float(wrap_angle(float(target[1] - state[1])))
        theta20 = float(target[1]) if self.approximation_point == "target" else float(state[1])
        try:
            plan = plan_cycle(self.coefficient_set, e1, e2, theta20, self.params.H, self.eta, self.period)
        except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:  # never raise mid-episode
            plan = PaperCyclePlan(
                "newton_failed", np.zeros(6), (0.0, 0.0, 0.0), math.nan, 0, 0, e1, e2, theta20, (), ()
            )
            self.diagnostics["last_fault"] = f"planning raised {type(exc).__name__}: {exc}"
        record = plan.as_dict()
        record.update(
            cycle=len(self.diagnostics["cycles"]),
            time=self.step_count * self.dt,
            state=[float(v) for v in state],
            converged=plan.status == "solved",
        )
        self.diagnostics["cycles"].append(record)
        counts = self.diagnostics["status_counts"]
        counts[plan.status] = counts.get(plan.status, 0) + 1
        return plan

    def compute_torque(self, state: NDArray[np.float64], target: NDArray[np.float64]) -> float:
        k = self.step_count % self.steps_per_cycle
        if k == 0 or self._plan is None:
            self._plan = self._replan(state, target)
        # Mid-step value: the zero-order-held torque then delivers the step's mean acceleration to second order.
        s = (k + 0.5) * self.dt / self.period
        u = float(np.polynomial.polynomial.polyval(s, self._plan.polynomial))
        return float(model.torque_for_acceleration(self.params, state, u))


# Old names of moved or renamed objects: still importable, with a warning.
__getattr__ = moved_names(
    __name__,
    {
        "input_polynomial": "underactuated2r.control.planner:paper_family_coefficients",
        "CyclePlan": "underactuated2r.control.paper_scheme:PaperCyclePlan",
    },
)
