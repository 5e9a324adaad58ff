"""Argument validation: the one place where a bad value becomes a clear ``ValueError``.

Every public entry point checks its arguments here before touching any state, so a bad
value never half-applies and never turns the state into NaN. Each message names the field
and the allowed range, in one form everywhere::

    ValueError: dt must be a finite number in (0, 1], got nan

The checks return the value converted to the type the caller works with (``float``,
``int`` or a float64 array), so a caller writes ``dt = finite("dt", dt, low=0, high=1,
low_open=True)`` and uses the result.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from numbers import Integral, Real
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "choice",
    "finite",
    "finite_array",
    "integer",
    "nonnegative",
    "positive",
    "probability",
]


def _describe_range(low: float | None, high: float | None, low_open: bool, high_open: bool) -> str:
    if low is None and high is None:
        return ""
    if high is None:
        return f" {'>' if low_open else '>='} {low:g}"
    if low is None:
        return f" {'<' if high_open else '<='} {high:g}"
    return f" in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"


def _is_real(value: Any) -> bool:
    return isinstance(value, (Real, np.floating, np.integer)) and not isinstance(value, (bool, np.bool_))


def finite(
    name: str,
    value: Any,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """``value`` as a float, checked to be a finite real number within the given bounds.

    Args:
        name: the field's name, as the user spells it.
        value: what the user passed.
        low, high: optional bounds; ``None`` leaves that side unbounded.
        low_open, high_open: exclude the bound itself.

    Raises:
        ValueError: naming ``name`` and the allowed range.
    """
    allowed = _describe_range(low, high, low_open, high_open)
    if not _is_real(value) or not math.isfinite(float(value)):
        raise ValueError(f"{name} must be a finite number{allowed}, got {value!r}")
    x = float(value)
    if low is not None and (x < low or (low_open and x == low)):
        raise ValueError(f"{name} must be a finite number{allowed}, got {value!r}")
    if high is not None and (x > high or (high_open and x == high)):
        raise ValueError(f"{name} must be a finite number{allowed}, got {value!r}")
    return x


def positive(name: str, value: Any) -> float:
    """``value`` as a float, checked to be finite and > 0."""
    return finite(name, value, low=0.0, low_open=True)


def nonnegative(name: str, value: Any) -> float:
    """``value`` as a float, checked to be finite and >= 0."""
    return finite(name, value, low=0.0)


def probability(name: str, value: Any) -> float:
    """``value`` as a float, checked to be in [0, 1]."""
    return finite(name, value, low=0.0, high=1.0)


def integer(name: str, value: Any, *, low: int | None = None, high: int | None = None) -> int:
    """``value`` as an int, checked to be an integer (not a bool, not a float) within bounds."""
    allowed = _describe_range(low, high, False, False)
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (Integral, np.integer)):
        raise ValueError(f"{name} must be an integer{allowed}, got {value!r}")
    n = int(value)
    if (low is not None and n < low) or (high is not None and n > high):
        raise ValueError(f"{name} must be an integer{allowed}, got {value!r}")
    return n


def choice(name: str, value: Any, allowed: Iterable[Any]) -> Any:
    """``value``, checked to be one of ``allowed``."""
    options = tuple(allowed)
    if value not in options:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, options))}, got {value!r}")
    return value


def finite_array(
    name: str,
    value: Any,
    *,
    shape: tuple[int | None, ...] | None = None,
    sizes: tuple[int, ...] | None = None,
    low: float | None = None,
    high: float | None = None,
) -> NDArray[np.float64]:
    """``value`` as a float64 array, checked to be numeric, finite and of the given shape.

    Args:
        name: the field's name.
        value: anything ``np.asarray`` takes.
        shape: the required shape; ``None`` in an axis accepts any length there.
        sizes: alternatively, the allowed total sizes (the array is flattened).
        low, high: optional bounds on every element.

    Raises:
        ValueError: naming ``name`` and what was expected.
    """
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numeric, got {value!r}") from exc
    if sizes is not None:
        arr = arr.reshape(-1)
        if arr.size not in sizes:
            raise ValueError(f"{name} must have {' or '.join(map(str, sizes))} elements, got {arr.size}")
    if shape is not None:
        ok = arr.ndim == len(shape) and all(
            want is None or want == got for want, got in zip(shape, arr.shape, strict=False)
        )
        if not ok:
            wanted = (
                "(" + ", ".join("N" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
            )
            raise ValueError(f"{name} must have shape {wanted}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist() if arr.size <= 16 else 'non-finite entries'}")
    allowed = _describe_range(low, high, False, False)
    if (low is not None and np.any(arr < low)) or (high is not None and np.any(arr > high)):
        raise ValueError(f"{name} must have every element{allowed}, got {arr.tolist() if arr.size <= 16 else '...'}")
    return arr
