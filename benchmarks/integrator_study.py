"""Would a higher-order fixed-step integrator pay? Energy drift against right-hand-side evaluations.

    python benchmarks/integrator_study.py [--n-states 50] [--seconds 10]

A study, not a code path: the env integrates with RK4 and ``substeps``
(default 8, chosen in the Foundation issue for an energy drift <= 1e-8 over 10 s). Here
the same right-hand side (:func:`underactuated2r.model.accelerations`) is stepped at
zero torque from random states (angles uniform, speeds uniform in [-4, 4] rad/s) over
10 s of 10 ms control steps by RK4 with 4 and 8 substeps, and by the 12-stage
8th-order Dormand-Prince tableau (SciPy's DOP853 coefficients, used with a fixed step)
with 1 and 2 substeps. The table gives the right-hand-side evaluations per control
step, which set the kernel's cost, and the largest kinetic-energy drift.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import numpy as np
from scipy.integrate._ivp import dop853_coefficients as dop853

from underactuated2r import model
from underactuated2r.model import ArmParameters

from common import write_results

PARAMS = ArmParameters()
Stepper = Callable[[np.ndarray, float], np.ndarray]


def derivative(x: np.ndarray) -> np.ndarray:
    return np.concatenate([x[:, 2:], model.accelerations(PARAMS, x, np.zeros(x.shape[0]))], axis=1)


def rk4(x: np.ndarray, h: float) -> np.ndarray:
    k1 = derivative(x)
    k2 = derivative(x + h / 2 * k1)
    k3 = derivative(x + h / 2 * k2)
    k4 = derivative(x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def dormand_prince_8(x: np.ndarray, h: float) -> np.ndarray:
    stages: list[np.ndarray] = []
    for s in range(dop853.N_STAGES):
        increment = sum((dop853.A[s, j] * stages[j] for j in range(s)), np.zeros_like(x))
        stages.append(derivative(x + h * increment))
    return x + h * sum((dop853.B[j] * stages[j] for j in range(dop853.N_STAGES)), np.zeros_like(x))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-states", type=int, default=50)
    parser.add_argument("--seconds", type=float, default=10.0)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    x0 = np.concatenate(
        [rng.uniform(-np.pi, np.pi, (args.n_states, 2)), rng.uniform(-4.0, 4.0, (args.n_states, 2))], axis=1
    )
    energy0 = model.kinetic_energy(PARAMS, x0)
    dt, control_steps = 0.01, round(args.seconds / 0.01)
    cases: list[tuple[str, Stepper, int, int]] = [
        ("RK4", rk4, 8, 4),
        ("RK4", rk4, 4, 4),
        ("Dormand-Prince 8 (DOP853 tableau, fixed step)", dormand_prince_8, 1, dop853.N_STAGES),
        ("Dormand-Prince 8 (DOP853 tableau, fixed step)", dormand_prince_8, 2, dop853.N_STAGES),
    ]
    rows = []
    for name, stepper, substeps, stages in cases:
        x, h = x0.copy(), dt / substeps
        for _ in range(control_steps * substeps):
            x = stepper(x, h)
        drift = float(np.max(np.abs(model.kinetic_energy(PARAMS, x) - energy0)))
        rows.append({"method": name, "substeps": substeps, "evaluations": stages * substeps, "drift": drift})
        print(rows[-1], flush=True)
    lines = [
        "# Integrator study: energy drift against right-hand-side evaluations per control step",
        "",
        f"{args.n_states} random states (speeds up to 4 rad/s), zero torque, {args.seconds:g} s of 10 ms steps. "
        "Foundation requirement: drift <= 1e-8 over 10 s.",
        "",
        "| method | substeps | RHS evaluations per step | max energy drift (J) |",
        "|---|---:|---:|---:|",
    ]
    lines += [f"| {r['method']} | {r['substeps']} | {r['evaluations']} | {r['drift']:.1e} |" for r in rows]
    write_results("integrator_study", "\n".join(lines), {"rows": rows})
    print("\n".join(lines))


if __name__ == "__main__":
    main()
