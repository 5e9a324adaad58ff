"""Progress reporting: the one tqdm helper every long-running command and loop uses.

``progress(iterable, ...)`` wraps an iterable in a tqdm bar, or returns it unchanged when
progress is disabled, so a loop reads the same either way. ``progress_bar(total, ...)``
gives a bar to ``update`` by hand (for example once per env step inside a callback), or a
do-nothing stand-in when disabled. Bars go to stderr, so a command's stdout stays clean
for its results.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from typing import Any, TypeVar

from tqdm.auto import tqdm

__all__ = ["NullBar", "notice", "progress", "progress_bar"]

T = TypeVar("T")


class NullBar:
    """The interface of a tqdm bar that does nothing: what a disabled ``progress_bar`` gives."""

    n = 0

    def update(self, n: int = 1) -> None:
        self.n += n

    def set_postfix_str(self, text: str) -> None:
        del text

    def close(self) -> None:
        return None

    def __enter__(self) -> NullBar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def progress(
    iterable: Iterable[T],
    *,
    enabled: bool = True,
    total: int | None = None,
    desc: str | None = None,
    unit: str = "it",
) -> Iterable[T] | Iterator[T]:
    """``iterable``, with a progress bar on stderr when ``enabled``."""
    if not enabled:
        return iterable
    return tqdm(iterable, total=total, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=True)


def progress_bar(*, enabled: bool = True, total: int | None = None, desc: str | None = None, unit: str = "it") -> Any:
    """A bar to ``update`` by hand, or a ``NullBar`` when not ``enabled``."""
    if not enabled:
        return NullBar()
    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=True)


def notice(message: str) -> None:
    """One line on stderr for a slow step the user would otherwise wait through in silence."""
    print(f"underactuated2r: {message}", file=sys.stderr, flush=True)
