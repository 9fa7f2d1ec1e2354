"""Deprecated: the ``sb3-vlog`` command (``main``, ``build_parser``) moved to :mod:`sb3_vlog.commands`.

This module still gives every name of :mod:`sb3_vlog.commands`, until sb3_vlog 0.3.0, and warns on import
(``DeprecationWarning``); import :mod:`sb3_vlog.commands` instead.
"""

from __future__ import annotations

from sb3_vlog.common.deprecation import moved_module

NEW_MODULE = "sb3_vlog.commands"

__getattr__, __dir__ = moved_module("sb3_vlog.cli", NEW_MODULE, globals())


if __name__ == "__main__":
    import importlib
    import sys

    sys.exit(importlib.import_module(NEW_MODULE).main())
