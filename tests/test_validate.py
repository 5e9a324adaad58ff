"""The shared validators: each accepts exactly its range and names the field and range when it refuses."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from underactuated2r import _validate as v
from underactuated2r._progress import NullBar, progress, progress_bar


@given(st.floats(allow_nan=True, allow_infinity=True), st.floats(-10, 10), st.floats(0, 10))
def test_finite_accepts_exactly_the_closed_interval(x: float, low: float, width: float) -> None:
    high = low + width
    inside = math.isfinite(x) and low <= x <= high
    if inside:
        assert v.finite("x", x, low=low, high=high) == x
    else:
        with pytest.raises(ValueError, match=r"^x must be a finite number in \["):
            v.finite("x", x, low=low, high=high)


@pytest.mark.parametrize(
    ("kwargs", "value", "message"),
    [
        ({"low": 0.0, "high": 1.0, "low_open": True}, 0.0, r"dt must be a finite number in \(0, 1\], got 0.0"),
        ({"low": 0.0, "high": 1.0, "high_open": True}, 1.0, r"dt must be a finite number in \[0, 1\), got 1.0"),
        ({"low": 0.0}, -1e-9, r"dt must be a finite number >= 0, got -1e-09"),
        ({"high": 2.0, "high_open": True}, 2.0, r"dt must be a finite number < 2, got 2.0"),
        ({}, float("nan"), r"dt must be a finite number, got nan"),
        ({}, "0.1", r"dt must be a finite number, got '0.1'"),
        ({}, True, r"dt must be a finite number, got True"),
    ],
)
def test_finite_names_field_and_range(kwargs: dict, value: object, message: str) -> None:
    with pytest.raises(ValueError, match=f"^{message}$"):
        v.finite("dt", value, **kwargs)


def test_numpy_scalars_are_numbers_and_come_back_as_python_floats() -> None:
    out = v.positive("m2", np.float32(0.5))
    assert type(out) is float and out == 0.5
    assert v.integer("n", np.int64(3), low=1) == 3


@pytest.mark.parametrize("value", [1.0, 2.5, True, np.bool_(True), "3", None])
def test_integer_refuses_non_integers(value: object) -> None:
    with pytest.raises(ValueError, match=r"^substeps must be an integer in \[1, 1000\]"):
        v.integer("substeps", value, low=1, high=1000)


def test_integer_bounds_are_inclusive() -> None:
    assert v.integer("k", 0, low=0, high=5) == 0 and v.integer("k", 5, low=0, high=5) == 5
    with pytest.raises(ValueError, match=r"k must be an integer >= 0, got -1"):
        v.integer("k", -1, low=0)


def test_positive_nonnegative_probability_edges() -> None:
    with pytest.raises(ValueError, match=r"> 0"):
        v.positive("I2", 0.0)
    assert v.nonnegative("b2", 0.0) == 0.0
    with pytest.raises(ValueError, match=r"in \[0, 1\]"):
        v.probability("p", 1.0000001)


def test_choice_lists_the_allowed_values() -> None:
    assert v.choice("objective", "time", ("time", "effort")) == "time"
    with pytest.raises(ValueError, match=r"^objective must be one of 'time', 'effort', got 'speed'$"):
        v.choice("objective", "speed", ("time", "effort"))


def test_finite_array_checks_shape_size_finiteness_and_bounds() -> None:
    out = v.finite_array("state", [1, 2, 3, 4], shape=(4,))
    assert out.dtype == np.float64 and out.shape == (4,)
    assert v.finite_array("states", np.zeros((7, 4)), shape=(None, 4)).shape == (7, 4)
    with pytest.raises(ValueError, match=r"state must have shape \(4,\), got \(3,\)"):
        v.finite_array("state", [1, 2, 3], shape=(4,))
    with pytest.raises(ValueError, match=r"states must have shape \(N, 4\), got \(7, 3\)"):
        v.finite_array("states", np.zeros((7, 3)), shape=(None, 4))
    with pytest.raises(ValueError, match=r"target must have 2 or 4 elements, got 3"):
        v.finite_array("target", [0, 1, 2], sizes=(2, 4))
    with pytest.raises(ValueError, match=r"target must be finite"):
        v.finite_array("target", [0.0, math.inf], sizes=(2,))
    with pytest.raises(ValueError, match=r"target must be numeric"):
        v.finite_array("target", ["a", "b"])
    with pytest.raises(ValueError, match=r"factors must have every element in \[0.5, 2\]"):
        v.finite_array("factors", [1.0, 3.0], low=0.5, high=2.0)


def test_a_refused_array_leaves_the_callers_array_untouched() -> None:
    x = np.array([0.1, np.nan, 0.3, 0.4])
    before = x.copy()
    with pytest.raises(ValueError):
        v.finite_array("state", x, shape=(4,))
    np.testing.assert_array_equal(x, before)


def test_progress_is_transparent_and_disabled_bar_counts(capsys: pytest.CaptureFixture[str]) -> None:
    assert list(progress(range(5), enabled=True, desc="x")) == [0, 1, 2, 3, 4]
    assert list(progress(iter("abc"), enabled=False)) == ["a", "b", "c"]
    captured = capsys.readouterr()
    assert captured.out == ""  # bars go to stderr only
    bar = progress_bar(enabled=False, total=3)
    assert isinstance(bar, NullBar)
    bar.update(2)
    bar.update()
    assert bar.n == 3
    assert capsys.readouterr().err == ""
