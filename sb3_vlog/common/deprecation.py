"""Old public names kept working for one release, with a ``DeprecationWarning``."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from typing import Any

REMOVED_IN = "0.3.0"


def warn_renamed(old: str, new: str, stacklevel: int = 3) -> None:
    """Warn that ``old`` was renamed to ``new`` and will be removed in :data:`REMOVED_IN`."""
    warnings.warn(
        f"{old} is deprecated and will be removed in sb3_vlog {REMOVED_IN}; use {new} instead.",
        DeprecationWarning,
        stacklevel=stacklevel,
    )


def renamed_attributes(module: str, renames: Mapping[str, str], namespace: Mapping[str, Any]) -> Callable[[str], Any]:
    """
    A module-level ``__getattr__`` that serves each old name of ``renames`` with a warning.

    Use as ``__getattr__ = renamed_attributes(__name__, {"Old": "New"}, globals())``.

    :param module: the module's ``__name__`` (for the messages)
    :param renames: old name -> new name, both attributes of that module
    :param namespace: the module's ``globals()``, read at lookup time
    """

    def __getattr__(name: str) -> Any:
        if name in renames:
            new = renames[name]
            warn_renamed(f"{module}.{name}", f"{module}.{new}")
            return namespace[new]
        raise AttributeError(f"module {module!r} has no attribute {name!r}")

    return __getattr__
