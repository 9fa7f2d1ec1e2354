"""BaselineDQN: the paper's Baseline, and the double-DQN step shared by the deterministic comparison methods."""

from __future__ import annotations

from typing import ClassVar

import torch as th

from sb3_vlog.baseline.policies import BaselinePolicy
from sb3_vlog.common.base import GuidedDQNBase, ValueTerms
from sb3_vlog.common.buffers import OracleReplayBufferSamples, next_action_masks_of
from sb3_vlog.common.policies import DeterministicQNetwork, DeterministicQPolicy
from sb3_vlog.common.td import double_dqn_target


class BaselineDQN(GuidedDQNBase):
    """
    The Baseline of the VLOG paper (Sec. 5.2, App. A): the executor observation, a deterministic
    latent layer (Linear(hidden)+ReLU), the same dueling decoder, and the double-DQN TD loss only.
    The oracle keys of the env are never read.

    Its :meth:`value_terms` is also the update rule of the Oracle, Suphx-style and OPD-style methods,
    which change only what the network reads (:meth:`_gates`) or add a regularizer (OPD).

    Its constructor arguments, with the paper's defaults, are those of
    :class:`~sb3_vlog.common.base.GuidedDQNBase` (the signature above lists them all).

    :param policy: ``"MultiInputPolicy"`` or a policy class
    :param env: the environment (Dict observations: executor keys + ``oracle_keys``)
    """

    seed_batch_supported: ClassVar[bool] = True  # sb3_vlog.common.seed_batch.SeedBatch runs it
    policy_aliases: ClassVar[dict[str, type[DeterministicQPolicy]]] = {"MultiInputPolicy": BaselinePolicy}  # type: ignore[assignment]
    policy: DeterministicQPolicy
    q_net: DeterministicQNetwork  # type: ignore[assignment]
    q_net_target: DeterministicQNetwork  # type: ignore[assignment]

    def _gates(self, data: OracleReplayBufferSamples) -> dict[str, th.Tensor] | None:
        """Gates of the gated (oracle) keys for this batch; none for methods without oracle dropout."""
        return None

    def value_terms(
        self, data: OracleReplayBufferSamples, with_target: bool = True, regularizer_scale: float = 1.0
    ) -> ValueTerms:
        """
        Q-values of the network's keys (gated by :meth:`_gates`), the double-DQN target of the
        online and target networks at the next state (masked with its action mask) and no
        regularizer.

        :param data: a minibatch
        :param with_target: compute the TD target (offline behaviour cloning needs none)
        :param regularizer_scale: unused (there is no regularizer)
        """
        gates = self._gates(data)  # the same gates for x and x' of a sample
        target = None
        if with_target:
            with th.no_grad():
                # double DQN: a* = argmax_a Q_online(x')[a], y = r + (1 - done) * gamma * Q_target(x')[a*]
                target = double_dqn_target(
                    self.q_net.q_values(data.next_observations, gates),
                    self.q_net_target.q_values(data.next_observations, gates),
                    data.rewards,
                    data.dones,
                    self.gamma,
                    next_action_masks_of(data),  # None for SB3's own buffers
                )
        q_values = self.q_net.q_values(data.observations, gates)
        return ValueTerms(q_values, target, th.zeros((), device=self.device), {})
