"""What every sb3_vlog replay buffer returns, and the next-state action masks it stores.

:class:`OracleReplayBufferSamples` is SB3's Dict replay sample plus ``next_action_masks``, the
valid-action mask of the next state (``None`` when the env has no masks), which the masked
double-DQN target needs. The algorithm hands the next state's mask to the buffer through the
transition's ``info`` dict under :data:`NEXT_ACTION_MASK_KEY`.

Both buffer modules (:mod:`sb3_vlog.common.buffers`, :mod:`sb3_vlog.common.compact_buffer`)
import this one, and it imports neither.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import TensorDict

NEXT_ACTION_MASK_KEY = "next_action_mask"


class OracleReplayBufferSamples(NamedTuple):
    """A minibatch of transitions with Dict observations and the next state's action mask."""

    observations: TensorDict
    actions: th.Tensor
    next_observations: TensorDict
    dones: th.Tensor
    rewards: th.Tensor
    next_action_masks: th.Tensor | None = None


def next_action_masks_of(data: Any) -> th.Tensor | None:
    """
    The next-state action masks of a minibatch, or ``None`` when it carries none.

    SB3's own buffers (``DictReplayBuffer``, ``HerReplayBuffer``) return samples without the
    ``next_action_masks`` field; they train on the plain, unmasked target.

    :param data: a minibatch (:class:`OracleReplayBufferSamples` or SB3's ``DictReplayBufferSamples``)
    """
    return getattr(data, "next_action_masks", None)


def n_actions_of(action_space: spaces.Space) -> int:
    """The number of discrete actions, with a clear error for other spaces."""
    if not isinstance(action_space, spaces.Discrete):
        raise ValueError(f"action masks need a Discrete action space, got {action_space}.")
    return int(action_space.n)


def next_masks_from_infos(infos: list[dict[str, Any]], n_envs: int, n_actions: int) -> np.ndarray:
    """
    Read the next-state masks that the algorithm put into ``infos``.

    :raises ValueError: if a mask is missing or has the wrong size
    """
    masks = np.empty((n_envs, n_actions), dtype=bool)
    for i, info in enumerate(infos):
        mask = info.get(NEXT_ACTION_MASK_KEY)
        if mask is None:
            raise ValueError(
                f"the buffer stores action masks but transition {i} has no info[{NEXT_ACTION_MASK_KEY!r}]; "
                "add transitions through an sb3_vlog algorithm, or pass the mask of the next state there."
            )
        mask = np.asarray(mask, dtype=bool).reshape(-1)
        if mask.shape[0] != n_actions:
            raise ValueError(f"next action mask of transition {i} has {mask.shape[0]} entries, expected {n_actions}.")
        masks[i] = mask
    return masks


__all__ = [
    "NEXT_ACTION_MASK_KEY",
    "OracleReplayBufferSamples",
    "n_actions_of",
    "next_action_masks_of",
    "next_masks_from_infos",
]
