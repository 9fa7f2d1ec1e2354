"""Deprecated: the commands' one-line error style (``run_command``, ...) moved to :mod:`sb3_vlog.commands.errors`.

This module still gives every name of :mod:`sb3_vlog.commands.errors`, until sb3_vlog 0.3.0, and warns on import
(``DeprecationWarning``); import :mod:`sb3_vlog.commands.errors` instead.
"""

from __future__ import annotations

from sb3_vlog.common.deprecation import moved_module

NEW_MODULE = "sb3_vlog.commands.errors"

__getattr__, __dir__ = moved_module("sb3_vlog.cli_errors", NEW_MODULE, globals())
