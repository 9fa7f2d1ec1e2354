"""OracleDQN: the "cheating" upper bound of the VLOG paper."""

from __future__ import annotations

from typing import ClassVar

from sb3_vlog.baseline.baseline import BaselineDQN
from sb3_vlog.common.policies import DeterministicQPolicy
from sb3_vlog.oracle_dqn.policies import OraclePolicy


class OracleDQN(BaselineDQN):
    """
    The Oracle ("cheating") method (Sec. 5.2, App. A): the Baseline network fed executor + oracle
    keys, in training and when acting. It is the upper bound the paper normalises MinAtar returns
    by (Fig. 3B) and the teacher of :class:`~sb3_vlog.OPDDQN`. Its ``predict`` needs the oracle
    keys and raises a ``ValueError`` naming them when they are missing.

    Its constructor arguments, with the paper's defaults, are those of
    :class:`~sb3_vlog.common.base.GuidedDQNBase` (the signature above lists them all).

    :param policy: ``"MultiInputPolicy"`` or a policy class
    :param env: the environment (Dict observations: executor keys + ``oracle_keys``)
    """

    policy_aliases: ClassVar[dict[str, type[DeterministicQPolicy]]] = {"MultiInputPolicy": OraclePolicy}  # type: ignore[assignment]
    legacy_policy_module = "sb3_vlog.baseline.policies"  # where the policy lived before it had its own policies.py
