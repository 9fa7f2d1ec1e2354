"""Deprecated: the ``sb3-vlog mahjong`` commands moved to :mod:`sb3_vlog.commands.mahjong`.

This module still gives every name of :mod:`sb3_vlog.commands.mahjong`, until sb3_vlog 0.3.0, and warns on import
(``DeprecationWarning``); import :mod:`sb3_vlog.commands.mahjong` instead.
"""

from __future__ import annotations

from sb3_vlog.common.deprecation import moved_module

NEW_MODULE = "sb3_vlog.commands.mahjong"

__getattr__, __dir__ = moved_module("sb3_vlog.mahjong.cli", NEW_MODULE, globals())
