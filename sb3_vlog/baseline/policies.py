"""The Baseline's policy: one deterministic network on the executor keys (paper App. A)."""

from __future__ import annotations

from sb3_vlog.common.deprecation import renamed_attributes
from sb3_vlog.common.policies import DeterministicQPolicy


class BaselinePolicy(DeterministicQPolicy):
    """The Baseline: executor keys only (App. A). Arguments as :class:`~sb3_vlog.common.policies.GuidedQPolicy`."""


# OraclePolicy and SuphxPolicy lived here before each method had its own policies.py
_MOVED = {
    "OraclePolicy": "sb3_vlog.oracle_dqn.policies:OraclePolicy",
    "SuphxPolicy": "sb3_vlog.suphx.policies:SuphxPolicy",
}
__getattr__ = renamed_attributes(__name__, _MOVED, globals())
