"""The OPD-style student's policy: the Baseline network on the executor keys (paper App. A)."""

from __future__ import annotations

from sb3_vlog.baseline.policies import BaselinePolicy


class OPDPolicy(BaselinePolicy):
    """
    The OPD student: the Baseline network, reading the executor keys only, in training and when
    acting; the distillation from the frozen teacher is in :class:`~sb3_vlog.OPDDQN`'s loss, not in
    the network. Arguments as :class:`~sb3_vlog.common.policies.GuidedQPolicy`.
    """
