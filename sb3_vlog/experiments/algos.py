"""The method registry and the settings helpers, as the runner's module offered them before 0.2.

They moved below the algorithms: :mod:`sb3_vlog.registry` (``MethodSpec``, ``METHODS``,
``register_method``, ``get_method``, ``method_names``, ``env_defaults``) and
:mod:`sb3_vlog.common.settings` (``parse_assignments``, ``merge``, ``ENCODERS``). This module
re-exports them for code written against 0.1.
"""

from __future__ import annotations

from sb3_vlog.common.settings import ENCODERS, merge, parse_assignments
from sb3_vlog.registry import METHODS, MethodSpec, env_defaults, get_method, method_names, register_method

__all__ = [
    "ENCODERS",
    "METHODS",
    "MethodSpec",
    "env_defaults",
    "get_method",
    "merge",
    "method_names",
    "parse_assignments",
    "register_method",
]
