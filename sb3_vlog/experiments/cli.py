"""Deprecated: the ``sb3-vlog train`` and ``sb3-vlog plot`` commands moved to :mod:`sb3_vlog.commands.train`.

This module still gives every name of :mod:`sb3_vlog.commands.train`, until sb3_vlog 0.3.0, and warns on import
(``DeprecationWarning``); import :mod:`sb3_vlog.commands.train` instead.
"""

from __future__ import annotations

from sb3_vlog.common.deprecation import moved_module

NEW_MODULE = "sb3_vlog.commands.train"

__getattr__, __dir__ = moved_module("sb3_vlog.experiments.cli", NEW_MODULE, globals())
