"""Generic Lie-bracket machinery on sympy vector fields.

Sign convention (the one the paper's Eq. (11) uses, checked by the tests):

    [X, Y](x) = (dY/dx) X(x) - (dX/dx) Y(x),

so that ``[f, g] = -ad`` of the "Lie derivative of g along f" with the opposite sign to
the convention ``[X, Y] = DX Y - DY X`` found in some texts. With it, ``[f, g]`` of the
2R arm is ``[-1, 1 + H cos theta2, 0, H (dtheta2 + 2 dtheta1) sin theta2]`` as printed.

Brackets are indexed by *words*: nested tuples over the field indices, e.g. with fields
``(f, g)`` the word ``(1, (0, 1))`` is ``[g, [f, g]]``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import sympy as sp

__all__ = [
    "BracketCache",
    "BracketWord",
    "bracket_of_word",
    "enumerate_words",
    "format_word",
    "lie_bracket",
    "lie_derivative",
    "word_counts",
    "word_length",
]

BracketWord = int | tuple["BracketWord", "BracketWord"]


def lie_bracket(X: sp.Matrix, Y: sp.Matrix, coordinates: Sequence[sp.Symbol]) -> sp.Matrix:
    """``[X, Y] = (dY/dx) X - (dX/dx) Y``, simplified."""
    coords = sp.Matrix(list(coordinates))
    result = Y.jacobian(coords) * X - X.jacobian(coords) * Y
    return result.applyfunc(lambda e: sp.simplify(sp.expand_trig(sp.expand(e))))


def lie_derivative(function: sp.Expr, X: sp.Matrix, coordinates: Sequence[sp.Symbol]) -> sp.Expr:
    """``L_X h = (dh/dx) X``."""
    return sp.expand(sum(sp.diff(function, c) * X[i] for i, c in enumerate(coordinates)))


def word_length(word: BracketWord) -> int:
    return 1 if isinstance(word, int) else word_length(word[0]) + word_length(word[1])


def word_counts(word: BracketWord, n_fields: int) -> tuple[int, ...]:
    """How many times each field occurs in the word (Sussmann's delta^i)."""
    if isinstance(word, int):
        return tuple(1 if i == word else 0 for i in range(n_fields))
    a, b = word_counts(word[0], n_fields), word_counts(word[1], n_fields)
    return tuple(x + y for x, y in zip(a, b, strict=True))


def format_word(word: BracketWord, names: Sequence[str]) -> str:
    if isinstance(word, int):
        return names[word]
    return f"[{format_word(word[0], names)}, {format_word(word[1], names)}]"


def enumerate_words(n_fields: int, max_length: int) -> list[BracketWord]:
    """Right-nested brackets ``[X_i, B]`` plus all ``[B1, B2]`` of shorter words, without obvious duplicates.

    Left-normed/right-nested words span the free Lie algebra; adding the products of
    shorter words makes the list robust to the order in which bases are picked. Words
    ``[A, A]`` (zero) and ``[B, A]`` when ``[A, B]`` is listed (its negative) are skipped.
    """
    by_length: dict[int, list[BracketWord]] = {1: list(range(n_fields))}
    for length in range(2, max_length + 1):
        seen: set[BracketWord] = set()
        words: list[BracketWord] = []
        for left_length in range(1, length // 2 + 1):
            for left in by_length[left_length]:
                for right in by_length[length - left_length]:
                    if left == right or (right, left) in seen:
                        continue
                    word = (left, right)
                    seen.add(word)
                    words.append(word)
        by_length[length] = words
    return [w for length in range(1, max_length + 1) for w in by_length[length]]


@dataclass
class BracketCache:
    """Memoised brackets of a fixed list of fields, so deep words reuse their sub-brackets."""

    fields: Sequence[sp.Matrix]
    coordinates: Sequence[sp.Symbol]

    def __post_init__(self) -> None:
        self._cache: dict[BracketWord, sp.Matrix] = {i: sp.Matrix(f) for i, f in enumerate(self.fields)}

    def __call__(self, word: BracketWord) -> sp.Matrix:
        if word not in self._cache:
            assert not isinstance(word, int)
            self._cache[word] = lie_bracket(self(word[0]), self(word[1]), self.coordinates)
        return self._cache[word]


def bracket_of_word(word: BracketWord, fields: Sequence[sp.Matrix], coordinates: Sequence[sp.Symbol]) -> sp.Matrix:
    """The vector field of one word (no memoisation across calls; use ``BracketCache`` for many)."""
    return BracketCache(fields, coordinates)(word)
