"""The Baseline's policy: one deterministic network on the executor keys (paper App. A)."""

from __future__ import annotations

from typing import Any

from sb3_vlog.common.deprecation import warn_renamed
from sb3_vlog.common.policies import DeterministicQPolicy


class BaselinePolicy(DeterministicQPolicy):
    """The Baseline: executor keys only (App. A). Arguments as :class:`~sb3_vlog.common.policies.GuidedQPolicy`."""


_MOVED = {"OraclePolicy": "sb3_vlog.oracle_dqn.policies", "SuphxPolicy": "sb3_vlog.suphx.policies"}


def __getattr__(name: str) -> Any:
    """``OraclePolicy`` and ``SuphxPolicy`` lived here before each method had its own ``policies.py``."""
    if name in _MOVED:
        import importlib

        warn_renamed(f"{__name__}.{name}", f"{_MOVED[name]}.{name}")
        return getattr(importlib.import_module(_MOVED[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
