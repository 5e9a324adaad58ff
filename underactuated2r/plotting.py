"""Trajectory figures in the layout of the seed paper's Figs. 2–5: errors, speeds, accelerations, torque.

This is the one place where the figure is drawn: ``benchmarks/expert.py``,
``benchmarks/paper_scheme.py`` and ``underactuated2r plot`` all call
``plot_trajectory``. matplotlib is an optional dependency (the ``plot`` extra) and
is imported only when a figure is drawn.

The figure is built on ``matplotlib.figure.Figure`` directly, not through
``pyplot``, so drawing one neither switches the caller's backend nor needs a display.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from underactuated2r._validate import finite
from underactuated2r.metrics import joint_errors

__all__ = [
    "PANELS",
    "finite_difference_accelerations",
    "plot_trajectory",
    "trajectory_figure",
]

PANELS = ("error", "speed", "acceleration", "torque")
_PANEL_LABELS = {
    "error": "(a) position errors (rad)",
    "speed": "(b) joint speeds (rad/s)",
    "acceleration": "(c) joint accelerations (rad/s²)",
    "torque": "(d) joint torque τ (N m)",
}
_SERIES_NAMES = {
    "error": ("e1", "e2"),
    "speed": ("θ̇1", "θ̇2"),
    "acceleration": ("θ̈1", "θ̈2"),
}


def _require_matplotlib() -> Any:
    try:
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise ImportError(
            "plotting needs matplotlib, which is not installed: pip install 'underactuated2r[plot]'"
        ) from exc
    return Figure


def finite_difference_accelerations(
    times: ArrayLike, states: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Mean accelerations over each step, ``(v[k+1] - v[k]) / (t[k+1] - t[k])``, and the step midpoints.

    With the torque held over a step, the mean acceleration over that step is exactly this
    difference quotient; placed at the midpoint it is also a second-order estimate of
    the instantaneous acceleration there.
    """
    t = np.asarray(times, dtype=np.float64)
    x = np.asarray(states, dtype=np.float64)
    if t.ndim != 1 or x.ndim != 2 or x.shape != (t.size, 4):
        raise ValueError(f"times must be (T+1,) and states (T+1, 4); got {t.shape} and {x.shape}")
    if t.size < 2:
        raise ValueError("states must hold at least two samples to difference")
    dt = np.diff(t)
    if not np.all(dt > 0):
        raise ValueError("times must be strictly increasing")
    return np.diff(x[:, 2:], axis=0) / dt[:, None], 0.5 * (t[:-1] + t[1:])


def trajectory_figure(
    times: ArrayLike,
    states: ArrayLike,
    torques: ArrayLike,
    target: ArrayLike,
    *,
    title: str = "",
    window: float | None = None,
    panels: Sequence[str] = PANELS,
    accelerations: ArrayLike | None = None,
) -> Any:
    """A matplotlib ``Figure`` with one panel per entry of ``panels`` (default: all four of Figs. 2–4).

    Args:
        times: sample times ``(T+1,)`` (s).
        states: ``(T+1, 4)`` rows ``[θ1, θ2, θ̇1, θ̇2]``.
        torques: ``(T,)`` torque held from ``times[k]`` to ``times[k+1]`` (N m); a
            trailing NaN for the last sample (as in the trajectory CSV) is accepted.
        target: ``[θ1d, θ2d]`` (rad), or ``(T+1, 2)`` if it changes.
        title: figure title.
        window: only draw ``t <= window`` (s), as the paper's Fig. 5 does for 0–2 s.
        panels: any of ``"error"``, ``"speed"``, ``"acceleration"``, ``"torque"``, in
            order; Fig. 5 is ``("speed", "acceleration")``.
        accelerations: recorded ``(T+1, 2)`` accelerations; default: finite differences
            of the speeds (``finite_difference_accelerations``).
    """
    Figure = _require_matplotlib()
    t = np.asarray(times, dtype=np.float64)
    x = np.asarray(states, dtype=np.float64)
    tau = np.asarray(torques, dtype=np.float64).reshape(-1)
    if tau.size == t.size and (t.size == 0 or np.isnan(tau[-1])):
        tau = tau[:-1]
    if t.ndim != 1 or x.shape != (t.size, 4) or tau.size != t.size - 1:
        raise ValueError(
            f"times (T+1,), states (T+1, 4) and torques (T,) must agree; got {t.shape}, {x.shape}, {tau.shape}"
        )
    unknown = [p for p in panels if p not in PANELS]
    if unknown or not panels:
        raise ValueError(f"panels must be a non-empty sequence of {PANELS}, got {list(panels)!r}")
    if window is not None:
        finite("window (s)", window, low=0.0, low_open=True)

    tgt = np.asarray(target, dtype=np.float64)
    errors = joint_errors(x, tgt)
    if accelerations is None:
        acc, acc_t = finite_difference_accelerations(t, x)
    else:
        acc, acc_t = np.asarray(accelerations, dtype=np.float64), t
        if acc.shape != (t.size, 2):
            raise ValueError(f"accelerations must be (T+1, 2) = ({t.size}, 2), got {acc.shape}")
    t_end = t[-1] if window is None else min(window, t[-1])
    keep, keep_acc, keep_tau = t <= t_end, acc_t <= t_end, t[:-1] < t_end
    series = {
        "error": (t[keep], errors[keep]),
        "speed": (t[keep], x[keep, 2:]),
        "acceleration": (acc_t[keep_acc], acc[keep_acc]),
    }

    fig = Figure(figsize=(7.0, 1.0 + 2.0 * len(panels)))
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    for ax, panel in zip(axes, panels, strict=True):
        if panel == "torque":
            # The torque is held over each step: a staircase, with the last step closed at its end time.
            t_tau = t[:-1][keep_tau]
            tau_kept = tau[keep_tau]
            if tau_kept.size:
                ax.step(np.append(t_tau, t_end), np.append(tau_kept, tau_kept[-1]), where="post", color="k", lw=1.0)
        else:
            ts, values = series[panel]
            for k, name in enumerate(_SERIES_NAMES[panel]):
                ax.plot(ts, values[:, k], label=name, lw=1.2, ls="-" if k == 0 else "--")
            ax.legend(fontsize=8, loc="upper right")
        ax.set_ylabel(_PANEL_LABELS[panel], fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    axes[-1].set_xlim(t[0], t_end)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return fig


def plot_trajectory(
    times: ArrayLike,
    states: ArrayLike,
    torques: ArrayLike,
    target: ArrayLike,
    path: str | Path,
    *,
    title: str = "",
    window: float | None = None,
    panels: Sequence[str] = PANELS,
    accelerations: ArrayLike | None = None,
    dpi: int = 110,
) -> Path:
    """Draw ``trajectory_figure`` and save it to ``path`` (format from the suffix: .png, .pdf, .svg)."""
    fig = trajectory_figure(
        times, states, torques, target, title=title, window=window, panels=panels, accelerations=accelerations
    )
    out = Path(path)
    fig.savefig(out, dpi=dpi)
    return out
