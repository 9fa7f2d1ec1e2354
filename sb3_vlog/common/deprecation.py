"""Old public names kept working for one release, with a ``DeprecationWarning``."""

from __future__ import annotations

import importlib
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

    Use as ``__getattr__ = renamed_attributes(__name__, {"Old": "New"}, globals())``. A new name
    of the form ``"package.module:Name"`` is an attribute that moved to another module, imported
    when first asked for (so the old module adds no import that import-linter would see).

    :param module: the module's ``__name__`` (for the messages)
    :param renames: old name -> new name in this module, or ``"module:name"`` elsewhere
    :param namespace: the module's ``globals()``, read at lookup time
    """

    def __getattr__(name: str) -> Any:
        if name not in renames:
            raise AttributeError(f"module {module!r} has no attribute {name!r}")
        target_module, _, target = renames[name].rpartition(":")
        if not target_module:
            warn_renamed(f"{module}.{name}", f"{module}.{target}")
            return namespace[target]
        warn_renamed(f"{module}.{name}", f"{target_module}.{target}")
        return getattr(importlib.import_module(target_module), target)

    return __getattr__


def moved_module(old: str, new: str, namespace: Mapping[str, Any]) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """
    Make module ``old`` a shim of module ``new``: warn now, then serve every name of ``new``.

    Use at the top level of the old module as
    ``__getattr__, __dir__ = moved_module(__name__, "sb3_vlog.new.place", globals())``. ``new`` is
    imported by name when a name is first asked for, so the shim adds no import that import-linter
    would see (a lower layer may keep a shim of a module above it).

    :param old: the old module's ``__name__``
    :param new: the module that now holds the names
    :param namespace: the old module's ``globals()``
    :return: the module-level ``__getattr__`` and ``__dir__`` of the shim
    """
    warn_renamed(old, new, stacklevel=4)  # the warning points at the import of the old module

    def __getattr__(name: str) -> Any:
        return getattr(importlib.import_module(new), name)

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(dir(importlib.import_module(new))))

    return __getattr__, __dir__
