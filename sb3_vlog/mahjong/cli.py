"""Deprecated: the ``sb3-vlog mahjong`` commands moved to :mod:`sb3_vlog.commands.mahjong`.

This module still gives every name of :mod:`sb3_vlog.commands.mahjong`, until sb3_vlog 0.3.0, and warns on import
(``DeprecationWarning``); import :mod:`sb3_vlog.commands.mahjong` instead.
"""

from __future__ import annotations

import importlib
from typing import Any

from sb3_vlog.common.deprecation import warn_renamed

NEW_MODULE = "sb3_vlog.commands.mahjong"

warn_renamed("sb3_vlog.mahjong.cli", NEW_MODULE, stacklevel=2)


def __getattr__(name: str) -> Any:
    # imported when a name is asked for, by importlib: no module below sb3_vlog.commands imports it (.importlinter)
    return getattr(importlib.import_module(NEW_MODULE), name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(dir(importlib.import_module(NEW_MODULE))))
