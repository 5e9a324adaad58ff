"""Old names kept importable: one module-level ``__getattr__`` for names that moved or were renamed.

A module declares its old names and where each now lives; ``moved_names`` returns the
module's ``__getattr__``. An old name resolves, lazily (so the new home may import the old
module without a cycle), to the object at its new home, with a ``DeprecationWarning``
that says what to use instead::

    __getattr__ = moved_names(__name__, {"CyclePlan": "underactuated2r.control.paper_scheme:PaperCyclePlan"})
"""

from __future__ import annotations

import importlib
import warnings
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["moved_names"]


def moved_names(module: str, moved: Mapping[str, str | tuple[str, str]]) -> Callable[[str], Any]:
    """The ``__getattr__`` of ``module`` for its old names.

    Args:
        module: the old home's ``__name__``.
        moved: old name -> ``"package.module:attribute"`` of its new home, or a pair of that
            and the advice the warning gives, when the replacement is not a plain re-import
            (for example a call with different arguments).
    """

    def resolve(name: str) -> Any:
        if name not in moved:
            raise AttributeError(f"module {module!r} has no attribute {name!r}")
        target, advice = moved[name] if isinstance(moved[name], tuple) else (moved[name], None)
        home, attribute = target.split(":")
        warnings.warn(
            f"{module}.{name} is deprecated; {advice or f'use {home}.{attribute}'}", DeprecationWarning, stacklevel=2
        )
        return getattr(importlib.import_module(home), attribute)

    return resolve
