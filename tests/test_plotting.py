"""The one trajectory figure (Figs. 2-5 layout) and the trajectory CSV it is drawn from."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from underactuated2r.data.trajectory import TRAJECTORY_COLUMNS, read_trajectory_csv, write_trajectory_csv
from underactuated2r.plotting import finite_difference_accelerations, plot_trajectory, trajectory_figure


def _episode(steps: int = 50, dt: float = 0.01) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    t = np.arange(steps + 1) * dt
    states = np.stack([np.sin(t), np.cos(t), np.cos(t), -np.sin(t)], axis=1)
    return t, states, 0.5 * np.ones(steps), np.array([0.5, 0.8])


def image_stats(path: Path) -> tuple[tuple[int, ...], float]:
    import matplotlib.image as mpimg

    pixels = mpimg.imread(path)
    return pixels.shape, float(pixels[..., :3].std())


def test_finite_differences_are_exact_for_constant_acceleration() -> None:
    t = np.linspace(0.0, 1.0, 11)
    a = np.array([2.0, -3.0])
    states = np.zeros((t.size, 4))
    states[:, 2:] = t[:, None] * a
    acc, mid = finite_difference_accelerations(t, states)
    np.testing.assert_allclose(acc, np.tile(a, (10, 1)))
    np.testing.assert_allclose(mid, t[:-1] + 0.05)


def test_figure_has_the_four_panels_and_saves_a_non_blank_png(tmp_path: Path) -> None:
    t, x, tau, target = _episode()
    fig = trajectory_figure(t, x, tau, target, title="test")
    assert [ax.get_ylabel()[:3] for ax in fig.axes] == ["(a)", "(b)", "(c)", "(d)"]
    out = plot_trajectory(t, x, tau, target, tmp_path / "fig.png")
    shape, spread = image_stats(out)
    assert shape[0] > 400 and shape[1] > 400 and spread > 0.05


def test_window_and_panel_subset_as_in_fig5(tmp_path: Path) -> None:
    t, x, tau, target = _episode(steps=300)
    fig = trajectory_figure(t, x, tau, target, window=1.0, panels=("speed", "acceleration"))
    assert len(fig.axes) == 2
    assert fig.axes[-1].get_xlim() == pytest.approx((0.0, 1.0))
    assert max(line.get_xdata().max() for line in fig.axes[0].get_lines()) <= 1.0


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"panels": ("error", "jerk")}, "panels"), ({"window": -1.0}, "window"), ({"panels": ()}, "panels")],
)
def test_bad_arguments_name_the_field(kwargs: dict, field: str) -> None:
    t, x, tau, target = _episode()
    with pytest.raises(ValueError, match=field):
        trajectory_figure(t, x, tau, target, **kwargs)


def test_mismatched_lengths_are_rejected() -> None:
    t, x, tau, target = _episode()
    with pytest.raises(ValueError, match="torques"):
        trajectory_figure(t, x, tau[:-3], target)


def test_csv_round_trips_exactly(tmp_path: Path) -> None:
    t, x, tau, target = _episode()
    path = write_trajectory_csv(tmp_path / "traj.csv", t, x, tau, target)
    assert path.read_text().splitlines()[0] == ",".join(TRAJECTORY_COLUMNS)
    back = read_trajectory_csv(path)
    np.testing.assert_array_equal(back.times, t)
    np.testing.assert_array_equal(back.states, x)
    np.testing.assert_array_equal(back.torques, tau)
    np.testing.assert_array_equal(back.target, target)
    # The error columns are the wrapped target - theta.
    expected = (target - x[:, :2] + np.pi) % (2 * np.pi) - np.pi
    np.testing.assert_allclose(back.errors, expected, atol=1e-15)


def test_csv_with_a_wrong_header_is_rejected(tmp_path: Path) -> None:
    path = tmp_path / "bad.csv"
    path.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="header"):
        read_trajectory_csv(path)
