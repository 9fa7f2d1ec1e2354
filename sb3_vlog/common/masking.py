"""Action-mask helpers, in sb3-contrib's convention.

An env supports masks when it has a method ``action_masks()`` returning a boolean array of shape
``(n_actions,)`` (True = valid). Through a VecEnv it is reached with ``env_method``; we use
sb3-contrib's own :func:`~sb3_contrib.common.maskable.utils.get_action_masks` and
:func:`~sb3_contrib.common.maskable.utils.is_masking_supported` for that, so sb3-contrib's
:class:`~sb3_contrib.common.wrappers.ActionMasker` wrapper (with a callable) works too.
"""

from __future__ import annotations

import numpy as np
import torch as th
from sb3_contrib.common.maskable.utils import get_action_masks, is_masking_supported

__all__ = [
    "INVALID_Q",
    "apply_action_mask",
    "check_action_masks",
    "get_action_masks",
    "is_masking_supported",
    "sample_valid_actions",
]

INVALID_Q = -1e9
"""The value given to invalid actions before an argmax or max (as the VLOG authors do)."""


def check_action_masks(masks: np.ndarray, n_envs: int, n_actions: int) -> np.ndarray:
    """
    Reshape ``masks`` to ``(n_envs, n_actions)`` booleans and check that each row allows an action.

    :raises ValueError: on a wrong size or a row with no valid action
    """
    arr = np.asarray(masks, dtype=bool)
    if arr.size != n_envs * n_actions:
        raise ValueError(
            f"action mask has shape {np.shape(masks)}, expected ({n_envs}, {n_actions}) or ({n_actions},) "
            f"for {n_envs} observation(s) and {n_actions} actions."
        )
    arr = arr.reshape(n_envs, n_actions)
    empty = np.flatnonzero(~arr.any(axis=1))
    if empty.size:
        raise ValueError(f"action mask rows {empty.tolist()} allow no action; every state needs one valid action.")
    return arr


def apply_action_mask(q_values: th.Tensor, masks: th.Tensor | None) -> th.Tensor:
    """Q-values with invalid actions set to :data:`INVALID_Q` (unchanged when ``masks`` is None)."""
    if masks is None:
        return q_values
    return q_values.masked_fill(~masks, INVALID_Q)


def sample_valid_actions(masks: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
    """
    One uniformly random valid action per row of ``masks`` (shape ``(n, n_actions)``).

    :param masks: boolean masks, every row with at least one True
    :param rng: random generator; ``None`` uses numpy's global one (seeded by SB3's ``set_random_seed``)
    """
    u = np.random.random_sample(masks.shape[0]) if rng is None else rng.random(masks.shape[0])
    counts = masks.sum(axis=1)
    pick = np.minimum((u * counts).astype(np.int64), counts - 1)
    # index of the pick-th True in each row
    cumulative = np.cumsum(masks, axis=1)
    return np.argmax(cumulative > pick[:, None], axis=1)
