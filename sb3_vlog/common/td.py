"""Temporal-difference targets shared by every sb3_vlog value-based method."""

from __future__ import annotations

import torch as th

from sb3_vlog.common.masking import apply_action_mask


def double_dqn_target(
    next_q_online: th.Tensor,
    next_q_target: th.Tensor,
    rewards: th.Tensor,
    dones: th.Tensor,
    gamma: float,
    next_action_masks: th.Tensor | None = None,
) -> th.Tensor:
    """
    The double-DQN target ``y = r + (1 - done) * gamma * Q_target(x')[argmax_a Q_online(x')]``.

    With masks, both next-state Q vectors have their invalid actions set to ``INVALID_Q``
    before the argmax (so the chosen a* is always valid).

    :param next_q_online: Q_online at the next state, (batch, n_actions)
    :param next_q_target: Q_target at the next state, (batch, n_actions)
    :param rewards: (batch, 1)
    :param dones: (batch, 1), 1 for a true terminal (time-limit truncations are 0: they bootstrap)
    :param gamma: discount
    :param next_action_masks: valid actions at the next state, (batch, n_actions) bool, or None
    :return: the target, (batch, 1), without gradient
    """
    with th.no_grad():
        best = apply_action_mask(next_q_online, next_action_masks).argmax(dim=1, keepdim=True)
        next_value = apply_action_mask(next_q_target, next_action_masks).gather(1, best)
        return rewards + (1.0 - dones) * gamma * next_value.float()  # fp32, also under bf16 autocast
