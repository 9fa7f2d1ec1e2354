"""Deprecated: the commands' one-line error style (``run_command``, ...) moved to :mod:`sb3_vlog.commands.errors`.

This module still gives every name of :mod:`sb3_vlog.commands.errors`, until sb3_vlog 0.3.0, and warns on import
(``DeprecationWarning``); import :mod:`sb3_vlog.commands.errors` instead.
"""

from __future__ import annotations

import importlib
from typing import Any

from sb3_vlog.common.deprecation import warn_renamed

NEW_MODULE = "sb3_vlog.commands.errors"

warn_renamed("sb3_vlog.cli_errors", NEW_MODULE, stacklevel=2)


def __getattr__(name: str) -> Any:
    # imported when a name is asked for, by importlib: no module below sb3_vlog.commands imports it (.importlinter)
    return getattr(importlib.import_module(NEW_MODULE), name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(dir(importlib.import_module(NEW_MODULE))))
