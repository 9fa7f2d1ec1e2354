"""The Baseline's policy: one deterministic network on the executor keys (paper App. A)."""

from __future__ import annotations

from sb3_vlog.common.policies import DeterministicQPolicy


class BaselinePolicy(DeterministicQPolicy):
    """The Baseline: executor keys only (App. A). Arguments as :class:`~sb3_vlog.common.policies.GuidedQPolicy`."""
