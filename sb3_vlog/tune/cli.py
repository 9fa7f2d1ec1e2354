"""Deprecated: the ``sb3-vlog study`` commands moved to :mod:`sb3_vlog.commands.study`.

This module still gives every name of :mod:`sb3_vlog.commands.study`, until sb3_vlog 0.3.0, and warns on import
(``DeprecationWarning``); import :mod:`sb3_vlog.commands.study` instead.
"""

from __future__ import annotations

from sb3_vlog.common.deprecation import moved_module

NEW_MODULE = "sb3_vlog.commands.study"

__getattr__, __dir__ = moved_module("sb3_vlog.tune.cli", NEW_MODULE, globals())
