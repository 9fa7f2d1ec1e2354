"""BaselineDQN: the paper's Baseline, and the double-DQN step shared by the deterministic comparison methods."""

from __future__ import annotations

from typing import ClassVar

import torch as th

from sb3_vlog.baseline.policies import BaselinePolicy
from sb3_vlog.common.base import OracleDQNBase
from sb3_vlog.common.buffers import OracleReplayBufferSamples
from sb3_vlog.common.policies import DeterministicQNetwork, DeterministicQPolicy
from sb3_vlog.common.td import double_dqn_target


class BaselineDQN(OracleDQNBase):
    """
    The Baseline of the VLOG paper (Sec. 5.2, App. A): the executor observation, a deterministic
    latent layer (Linear(hidden)+ReLU), the same dueling decoder, and the double-DQN TD loss only.
    The oracle keys of the env are never read.

    Its :meth:`train` is also the update rule of the Oracle, Suphx-style and OPD-style methods,
    which change only what the network reads (:meth:`_gates`) or add a term (:meth:`_extra_loss`).

    :param policy: ``"MultiInputPolicy"`` or a policy class
    :param env: the environment (Dict observations: executor keys + ``oracle_keys``)
    :param kwargs: the DQN hyperparameters with the paper's defaults, see
        :class:`~sb3_vlog.common.base.OracleDQNBase`
    """

    policy_aliases: ClassVar[dict[str, type[DeterministicQPolicy]]] = {"MultiInputPolicy": BaselinePolicy}  # type: ignore[assignment]
    policy: DeterministicQPolicy
    q_net: DeterministicQNetwork  # type: ignore[assignment]
    q_net_target: DeterministicQNetwork  # type: ignore[assignment]

    def _gates(self, data: OracleReplayBufferSamples) -> dict[str, th.Tensor] | None:
        """Gates of the gated (oracle) keys for this batch; none for methods without oracle dropout."""
        return None

    def _extra_loss(self, data: OracleReplayBufferSamples, q_taken: th.Tensor) -> tuple[th.Tensor, dict[str, th.Tensor]]:
        """A term added to the TD loss (OPD's distillation), with values to log; none here."""
        return th.zeros((), device=self.device), {}

    def train(self, gradient_steps: int, batch_size: int = 128) -> None:
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        logs: dict[str, list[th.Tensor]] = {"loss": [], "td_loss": []}

        for _ in range(gradient_steps):
            data: OracleReplayBufferSamples = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[assignment,union-attr]
            gates = self._gates(data)  # the same gates for x and x' of a sample

            with th.no_grad():
                # double DQN: a* = argmax_a Q_online(x')[a], y = r + (1 - done) * gamma * Q_target(x')[a*]
                target = double_dqn_target(
                    self.q_net.q_values(data.next_observations, gates),
                    self.q_net_target.q_values(data.next_observations, gates),
                    data.rewards,
                    data.dones,
                    self.gamma,
                    data.next_action_masks,
                )

            q_taken = self.q_net.q_values(data.observations, gates).gather(1, data.actions.long())
            td_loss = 0.5 * (q_taken - target).pow(2).mean()  # mean_batch 0.5 * (Q(x)[a] - y)^2
            extra, extra_logs = self._extra_loss(data, q_taken)
            loss = td_loss + extra
            self._gradient_step(loss)

            logs["loss"].append(loss.detach())
            logs["td_loss"].append(td_loss.detach())
            for name, value in extra_logs.items():
                logs.setdefault(name, []).append(value.detach())

        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self._record_means(logs)
