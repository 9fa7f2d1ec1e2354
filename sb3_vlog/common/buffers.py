"""Replay storage for Dict (executor + oracle) observations, with next-state action masks.

Every buffer returns :class:`OracleReplayBufferSamples`: SB3's Dict replay sample plus
``next_action_masks``, the valid-action mask of the next state (``None`` when the env has no
masks), which the masked double-DQN target needs.

The algorithm hands the next state's mask to the buffer through the transition's ``info`` dict
under :data:`NEXT_ACTION_MASK_KEY` (see ``GuidedDQNBase._store_transition``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.vec_env import VecNormalize

from sb3_vlog.common.compact_buffer import CompactDictReplayBuffer, compact_buffer_supported, is_binary_space
from sb3_vlog.common.replay_samples import (
    NEXT_ACTION_MASK_KEY,
    OracleReplayBufferSamples,
    n_actions_of,
    next_action_masks_of,
    next_masks_from_infos,
)


class MaskedDictReplayBuffer(DictReplayBuffer):
    """
    SB3's :class:`~stable_baselines3.common.buffers.DictReplayBuffer` plus the next state's action
    mask, so that a masked double-DQN target can be computed.

    It stores observation and next observation separately, as SB3 does; use
    :class:`~sb3_vlog.common.buffers.CompactDictReplayBuffer` (the default of sb3_vlog algorithms
    where it applies) to store each observation once and bit-pack boolean arrays.

    :param buffer_size: Max number of elements in the buffer
    :param observation_space: Observation space (a Dict)
    :param action_space: Action space
    :param device: PyTorch device
    :param n_envs: Number of parallel environments
    :param optimize_memory_usage: not supported for Dict observations (must be False)
    :param handle_timeout_termination: Handle timeout termination (due to timelimit)
        separately and treat the task as infinite horizon task.
    :param store_action_masks: keep the next state's valid-action mask with each transition
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Dict,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        store_action_masks: bool = False,
    ) -> None:
        super().__init__(
            buffer_size,
            observation_space,
            action_space,
            device=device,
            n_envs=n_envs,
            optimize_memory_usage=optimize_memory_usage,
            handle_timeout_termination=handle_timeout_termination,
        )
        self.store_action_masks = store_action_masks
        self.n_actions = n_actions_of(action_space) if store_action_masks else 0
        self.next_action_masks = (
            np.ones((self.buffer_size, self.n_envs, self.n_actions), dtype=bool) if store_action_masks else None
        )

    def add(  # type: ignore[override]
        self,
        obs: dict[str, np.ndarray],
        next_obs: dict[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        if self.next_action_masks is not None:
            self.next_action_masks[self.pos] = next_masks_from_infos(infos, self.n_envs, self.n_actions)
        super().add(obs, next_obs, action, reward, done, infos)

    def _get_samples(  # type: ignore[override]
        self,
        batch_inds: np.ndarray,
        env: VecNormalize | None = None,
    ) -> OracleReplayBufferSamples:
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        obs_ = self._normalize_obs({key: obs[batch_inds, env_indices] for key, obs in self.observations.items()}, env)
        next_obs_ = self._normalize_obs(
            {key: obs[batch_inds, env_indices] for key, obs in self.next_observations.items()}, env
        )
        assert isinstance(obs_, dict) and isinstance(next_obs_, dict)
        dones = self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])
        masks = None
        if self.next_action_masks is not None:
            masks = self.to_torch(self.next_action_masks[batch_inds, env_indices]).bool()
        return OracleReplayBufferSamples(
            observations={key: self.to_torch(obs) for key, obs in obs_.items()},
            actions=self.to_torch(self.actions[batch_inds, env_indices]),
            next_observations={key: self.to_torch(obs) for key, obs in next_obs_.items()},
            dones=self.to_torch(dones).reshape(-1, 1),
            rewards=self.to_torch(self._normalize_reward(self.rewards[batch_inds, env_indices].reshape(-1, 1), env)),
            next_action_masks=masks,
        )


__all__ = [
    "NEXT_ACTION_MASK_KEY",
    "CompactDictReplayBuffer",
    "MaskedDictReplayBuffer",
    "OracleReplayBufferSamples",
    "compact_buffer_supported",
    "is_binary_space",
    "n_actions_of",
    "next_action_masks_of",
    "next_masks_from_infos",
]
