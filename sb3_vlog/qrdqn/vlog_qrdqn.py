"""VLOGQRDQN: Variational Latent Oracle Guiding on QR-DQN (quantile regression DQN, Dabney et al. 2018)."""

from __future__ import annotations

from typing import ClassVar

import torch as th
from sb3_contrib.common.utils import quantile_huber_loss

from sb3_vlog.common.base import ValueTerms
from sb3_vlog.common.buffers import OracleReplayBufferSamples, next_action_masks_of
from sb3_vlog.common.masking import apply_action_mask
from sb3_vlog.qrdqn.policies import MultiInputPolicy, VLOGQRPolicy, VLOGQuantileNetwork
from sb3_vlog.vlog.vlog import VLOGDQN


def quantile_double_dqn_target(
    next_quantiles_online: th.Tensor,
    next_quantiles_target: th.Tensor,
    rewards: th.Tensor,
    dones: th.Tensor,
    gamma: float,
    next_action_masks: th.Tensor | None = None,
) -> th.Tensor:
    """
    The double-DQN target of the quantiles:
    ``a* = argmax_a mean_i theta_online_i(x', a)`` (invalid actions never chosen),
    ``y_i = r + (1 - done) * gamma * theta_target_i(x', a*)``.

    :param next_quantiles_online: online quantiles at the next state, (batch, n_quantiles, n_actions)
    :param next_quantiles_target: target-network quantiles at the next state, (batch, n_quantiles, n_actions)
    :param rewards: (batch, 1)
    :param dones: (batch, 1), 1 for a true terminal (time-limit truncations are 0: they bootstrap)
    :param gamma: discount
    :param next_action_masks: valid actions at the next state, (batch, n_actions) bool, or None
    :return: the target quantiles, (batch, n_quantiles), without gradient
    """
    with th.no_grad():
        best = apply_action_mask(next_quantiles_online.mean(dim=1), next_action_masks).argmax(dim=1)
        next_quantiles = next_quantiles_target[th.arange(best.shape[0], device=best.device), :, best]
        return rewards + (1.0 - dones) * gamma * next_quantiles


class VLOGQRDQN(VLOGDQN):
    """
    Variational Latent Oracle Guiding (VLOG) on QR-DQN.

    :class:`~sb3_vlog.VLOGDQN` with a distributional decoder: z (a posterior sample in training,
    the prior when acting) is decoded into ``n_quantiles`` quantiles per action. Everything but the
    value loss and its target is VLOGDQN's: the prior and posterior, ``beta * KL`` and the
    adaptive beta (:class:`~sb3_vlog.common.vlog_core.VLOGMixin`), the Dict contract, the action
    masks, the replay buffer and the target-network updates. The training step is

    - target: z' ~ q_online(z|x_hat'), z'_tar ~ q_target(z|x_hat'),
      ``a* = argmax_a mean_i theta_i(z')[a]`` (masked), ``y_i = r + (1 - done) * gamma * theta_i(z'_tar)[a*]``
    - loss: sb3-contrib's ``quantile_huber_loss(theta(z)[a], y)`` with z ~ q(z|x_hat), plus ``beta * KL``

    and the agent acts on the argmax of the mean over quantiles of the prior's decoding. Unlike
    sb3-contrib's QRDQN, whose target network both picks and evaluates a*, the online network
    picks a* (double DQN, as VLOG's authors do).

    :param policy: ``"MultiInputPolicy"`` or a :class:`~sb3_vlog.qrdqn.policies.VLOGQRPolicy` (sub)class;
        ``policy_kwargs=dict(n_quantiles=...)`` sets the number of quantiles (sb3-contrib's default 200)
    :param env: the environment (Dict observations: executor keys + ``oracle_keys``)
    :param beta_init: initial KL coefficient beta (1e-5)
    :param target_kl: the KL target of the adaptive beta (50); ``None`` keeps beta fixed

    The other constructor arguments, with the paper's defaults, are those of
    :class:`~sb3_vlog.VLOGDQN` (the signature above lists them all).
    """

    policy_aliases: ClassVar[dict[str, type[VLOGQRPolicy]]] = {"MultiInputPolicy": MultiInputPolicy}  # type: ignore[assignment]
    policy: VLOGQRPolicy
    q_net: VLOGQuantileNetwork  # type: ignore[assignment]
    q_net_target: VLOGQuantileNetwork  # type: ignore[assignment]

    @property
    def n_quantiles(self) -> int:
        """Quantiles per action."""
        return self.policy.n_quantiles

    def td_target(self, next_q_online: th.Tensor, next_q_target: th.Tensor, data: OracleReplayBufferSamples) -> th.Tensor:
        """The target quantiles (batch, n_quantiles), see :func:`quantile_double_dqn_target`."""
        return quantile_double_dqn_target(
            next_q_online, next_q_target, data.rewards, data.dones, self.gamma, next_action_masks_of(data)
        )

    def value_loss(self, terms: ValueTerms, data: OracleReplayBufferSamples) -> th.Tensor:
        """sb3-contrib's quantile Huber loss of the taken action's quantiles, summed over quantiles, mean over the batch."""
        assert terms.target is not None
        actions = data.actions.long()[..., None].expand(-1, self.n_quantiles, 1)  # (batch, n_quantiles, 1)
        current = terms.q_values.gather(2, actions).squeeze(2)
        return quantile_huber_loss(current, terms.target, sum_over_quantiles=True)
