"""A Dict replay buffer that stores each observation once and packs binary arrays to bits.

SB3's :class:`~stable_baselines3.common.buffers.DictReplayBuffer` keeps every key twice (observation
and next observation) at one byte per boolean. :class:`CompactDictReplayBuffer` keeps one copy:

- slot ``t`` of env ``e`` holds the observation of the transition added at step ``t``; its next
  observation is, by default, the observation of slot ``t + 1`` of the same env (ring arithmetic);
- a next observation that is *not* the following slot's observation (the episode ended, so the
  following slot holds the reset observation; or the caller broke the chain, e.g. by resetting the
  env between two ``learn()`` calls) is kept in a small side pool, and ``_next_ref`` points to it;
- the newest transition's next observation is also in the pool until the following ``add``
  decides whether the chain holds.

Whether the chain holds is decided by comparing the stored bytes of ``next_obs`` with the next
``obs`` of the same env, never by trusting ``done``. Sampling is therefore exactly what
``DictReplayBuffer`` would return for the same transitions, whatever order they arrive in.

Keys whose values are binary (``Box`` of dtype bool, integer ``Box`` with bounds in {0, 1},
``MultiBinary``) are flattened and bit-packed with :func:`numpy.packbits`; other keys are stored
as their space's dtype, as SB3 does.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import BaseBuffer, DictReplayBuffer
from stable_baselines3.common.preprocessing import get_obs_shape
from stable_baselines3.common.vec_env import VecNormalize

from sb3_vlog.common.replay_samples import OracleReplayBufferSamples, n_actions_of, next_masks_from_infos

try:
    import psutil
except ImportError:  # pragma: no cover - psutil is a dependency of SB3's extras only
    psutil = None


def is_binary_space(space: spaces.Space) -> bool:
    """
    Whether every value of ``space`` is 0 or 1, so that it can be stored as bits.

    :param space: a sub-space of a Dict observation space
    :return: True for ``Box(dtype=bool)``, an integer ``Box`` with bounds within {0, 1}, and ``MultiBinary``
    """
    if isinstance(space, spaces.MultiBinary):
        return True
    if isinstance(space, spaces.Box):
        if space.dtype == np.bool_:
            return True
        if np.issubdtype(space.dtype, np.integer):
            return bool(np.all(space.low >= 0) and np.all(space.high <= 1))
    return False


def compact_buffer_supported(observation_space: spaces.Space) -> bool:
    """
    Whether :class:`CompactDictReplayBuffer` can store observations of this space.

    It can for a :class:`gymnasium.spaces.Dict` whose sub-spaces are ``Box``, ``MultiBinary``,
    ``Discrete`` or ``MultiDiscrete`` (what SB3's ``DictReplayBuffer`` stores), not nested.

    :param observation_space: the env's observation space
    :return: True if the compact buffer can be used
    """
    if not isinstance(observation_space, spaces.Dict) or len(observation_space.spaces) == 0:
        return False
    supported = (spaces.Box, spaces.MultiBinary, spaces.Discrete, spaces.MultiDiscrete)
    return all(isinstance(sub, supported) for sub in observation_space.spaces.values())


class KeyCodec:
    """
    How one Dict key is stored: bit-packed (binary keys) or as the space's dtype.

    :param key: the key's name (for error messages)
    :param space: the key's sub-space
    """

    def __init__(self, key: str, space: spaces.Space) -> None:
        self.key = key
        shape = get_obs_shape(space)
        assert isinstance(shape, tuple)
        self.shape: tuple[int, ...] = shape
        self.dtype = np.dtype(space.dtype)
        self.size = int(np.prod(shape))
        self.packed = is_binary_space(space)
        if self.packed:
            self.stored_shape: tuple[int, ...] = ((self.size + 7) // 8,)
            self.stored_dtype: np.dtype = np.dtype(np.uint8)
        else:
            self.stored_shape = shape
            self.stored_dtype = self.dtype
        self.stored_nbytes = int(np.prod(self.stored_shape)) * self.stored_dtype.itemsize

    def encode(self, values: np.ndarray, n: int) -> np.ndarray:
        """
        Turn ``n`` observations of this key into their stored form.

        :param values: array of shape ``(n, *shape)`` (or anything that reshapes to it)
        :param n: the number of observations (the number of envs)
        :return: array of shape ``(n, *stored_shape)`` and ``stored_dtype``
        :raises ValueError: if a binary key holds a value other than 0 or 1
        """
        if not self.packed:
            return np.ascontiguousarray(values, dtype=self.stored_dtype).reshape((n, *self.stored_shape))
        flat = np.asarray(values).reshape(n, self.size)
        if flat.dtype != np.bool_:
            if not np.isin(flat, (0, 1)).all():
                bad = flat[~np.isin(flat, (0, 1))][:5]
                raise ValueError(
                    f"observation key {self.key!r} has a binary space, so the compact buffer stores it as bits, "
                    f"but it holds values other than 0 and 1 (e.g. {bad.tolist()}). Fix the space's bounds/dtype, "
                    "or use a replay buffer that stores values as is (replay_buffer_class=MaskedDictReplayBuffer)."
                )
            flat = flat != 0
        return np.packbits(flat, axis=1)

    def decode(self, stored: np.ndarray) -> np.ndarray:
        """
        Turn stored rows back into observations, as SB3's ``DictReplayBuffer`` returns them.

        :param stored: array of shape ``(batch, *stored_shape)``
        :return: array of shape ``(batch, *shape)`` and the space's dtype
        """
        if not self.packed:
            return stored
        bits = np.unpackbits(stored, axis=1, count=self.size).reshape((stored.shape[0], *self.shape))
        if self.dtype.itemsize == 1:
            return bits.view(self.dtype)
        return bits.astype(self.dtype)


def _smallest_int_dtype(low: int, high: int) -> np.dtype:
    """The smallest integer dtype that holds every value in ``[low, high]``."""
    for dtype in (np.uint8, np.int8, np.uint16, np.int16, np.uint32, np.int32):
        info = np.iinfo(dtype)
        if info.min <= low and high <= info.max:
            return np.dtype(dtype)
    return np.dtype(np.int64)


class CompactDictReplayBuffer(DictReplayBuffer):
    """
    Replay buffer for Dict observations that stores each observation once (the next observation
    by index) and bit-packs binary keys; a drop-in replacement for SB3's
    :class:`~stable_baselines3.common.buffers.DictReplayBuffer` and
    :class:`~sb3_vlog.common.buffers.MaskedDictReplayBuffer` for one-step TD targets.

    Samples are :class:`~sb3_vlog.common.buffers.OracleReplayBufferSamples` with the same values,
    shapes and dtypes as ``DictReplayBuffer`` would give for the same transitions and the same
    random numbers (``sample`` draws indices exactly as SB3 does). Discrete actions are stored in
    the smallest integer type and dones/timeouts as booleans; they come back as SB3 returns them.

    Transitions must be added one step at a time (``add``), as SB3's off-policy loop does; the
    storage of observation arrays is ``self.slot_observations`` (packed for binary keys), not
    ``observations`` / ``next_observations``.

    :param buffer_size: Max number of elements in the buffer (divided among the envs, as in SB3)
    :param observation_space: Observation space (a Dict)
    :param action_space: Action space
    :param device: PyTorch device
    :param n_envs: Number of parallel environments
    :param optimize_memory_usage: must be False: this buffer already stores each observation once
    :param handle_timeout_termination: Handle timeout termination (due to timelimit)
        separately and treat the task as infinite horizon task.
    :param store_action_masks: keep the next state's valid-action mask with each transition
        (read from ``infos[i][NEXT_ACTION_MASK_KEY]``, stored as bits)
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
        if not compact_buffer_supported(observation_space):
            raise ValueError(
                "CompactDictReplayBuffer needs a gymnasium.spaces.Dict observation space whose sub-spaces are Box, "
                f"MultiBinary, Discrete or MultiDiscrete (not nested), got {observation_space}. Flatten nested Dicts, "
                "or use stable_baselines3's ReplayBuffer for non-Dict spaces."
            )
        if optimize_memory_usage:
            raise ValueError(
                "CompactDictReplayBuffer already stores each observation once; pass optimize_memory_usage=False "
                "(SB3's optimize_memory_usage is not supported for Dict observations)."
            )
        # Skip DictReplayBuffer.__init__, which would allocate observation and next observation arrays.
        BaseBuffer.__init__(self, buffer_size, observation_space, action_space, device, n_envs=n_envs)
        self.buffer_size = max(buffer_size // n_envs, 1)
        self.optimize_memory_usage = False
        self.handle_timeout_termination = handle_timeout_termination
        self.store_action_masks = store_action_masks

        n_slots, n_envs = self.buffer_size, self.n_envs
        self.codecs = {key: KeyCodec(key, sub) for key, sub in observation_space.spaces.items()}
        self.slot_observations = {
            key: np.zeros((n_slots, n_envs, *c.stored_shape), dtype=c.stored_dtype) for key, c in self.codecs.items()
        }
        # Side pool of next observations that are not the following slot's observation.
        self._pool_limit = n_slots * n_envs + n_envs
        self._pool_capacity = min(self._pool_limit, max(16, 4 * n_envs))
        self.pool_observations = {
            key: np.zeros((self._pool_capacity, *c.stored_shape), dtype=c.stored_dtype) for key, c in self.codecs.items()
        }
        self._free_rows: list[int] = list(range(self._pool_capacity - 1, -1, -1))
        # -1: the next observation is the following slot's; r >= 0: it is row r of the pool.
        self._next_ref = np.full((n_slots, n_envs), -1, dtype=np.int32 if self._pool_limit < 2**31 else np.int64)
        self._pending_rows = self._allocate(n_envs)
        self._has_pending = False

        self._action_dtype = self._maybe_cast_dtype(action_space.dtype)
        self._action_range: tuple[int, int] | None = None
        stored_action_dtype = self._action_dtype
        if isinstance(action_space, spaces.Discrete):
            low, high = int(action_space.start), int(action_space.start + action_space.n - 1)
            self._action_range = (low, high)
            stored_action_dtype = _smallest_int_dtype(low, high)
        self.actions = np.zeros((n_slots, n_envs, self.action_dim), dtype=stored_action_dtype)
        self.rewards = np.zeros((n_slots, n_envs), dtype=np.float32)
        self.dones = np.zeros((n_slots, n_envs), dtype=np.bool_)
        self.timeouts = np.zeros((n_slots, n_envs), dtype=np.bool_)

        self.n_actions = n_actions_of(action_space) if store_action_masks else 0
        self.next_action_masks = (
            np.ones((n_slots, n_envs, (self.n_actions + 7) // 8), dtype=np.uint8) if store_action_masks else None
        )

        if psutil is not None and self.nbytes > psutil.virtual_memory().available:
            warnings.warn(
                "This system does not have apparently enough memory to store the complete replay buffer "
                f"{self.nbytes / 1e9:.2f}GB > {psutil.virtual_memory().available / 1e9:.2f}GB"
            )

    # ------------------------------------------------------------------ memory
    @property
    def nbytes(self) -> int:
        """Bytes held by the buffer's arrays (the side pool counted at its allocated capacity)."""
        arrays: list[np.ndarray] = [
            *self.slot_observations.values(),
            *self.pool_observations.values(),
            self._next_ref,
            self._pending_rows,
            self.actions,
            self.rewards,
            self.dones,
            self.timeouts,
        ]
        if self.next_action_masks is not None:
            arrays.append(self.next_action_masks)
        return sum(a.nbytes for a in arrays)

    @property
    def bytes_per_transition(self) -> float:
        """:attr:`nbytes` divided by the capacity in transitions (``buffer_size * n_envs``)."""
        return self.nbytes / (self.buffer_size * self.n_envs)

    @property
    def n_pooled_next_observations(self) -> int:
        """How many stored transitions keep their next observation in the side pool (episode ends, chain breaks)."""
        return int(self._pool_capacity - len(self._free_rows) - self.n_envs)

    def _allocate(self, n: int) -> np.ndarray:
        """Take ``n`` free rows of the side pool, growing it if needed."""
        if len(self._free_rows) < n:
            self._grow_pool(n - len(self._free_rows))
        rows = [self._free_rows.pop() for _ in range(n)]
        return np.array(rows, dtype=np.int64)

    def _grow_pool(self, at_least: int) -> None:
        # Grow by a quarter: the pool is small next to the slots, and a tight fit keeps bytes/transition low.
        new_capacity = min(
            self._pool_limit, max(self._pool_capacity + self._pool_capacity // 4, self._pool_capacity + at_least)
        )
        if new_capacity - self._pool_capacity < at_least:  # pragma: no cover - the limit covers every slot
            raise RuntimeError("CompactDictReplayBuffer side pool is full; this is a bug, please report it.")
        for key, pool in self.pool_observations.items():
            grown = np.zeros((new_capacity, *pool.shape[1:]), dtype=pool.dtype)
            grown[: self._pool_capacity] = pool
            self.pool_observations[key] = grown
        self._free_rows.extend(range(new_capacity - 1, self._pool_capacity - 1, -1))
        self._pool_capacity = new_capacity

    # ------------------------------------------------------------------ storing
    def add(  # type: ignore[override]
        self,
        obs: dict[str, np.ndarray],
        next_obs: dict[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        n_envs, pos = self.n_envs, self.pos
        encoded = {key: codec.encode(obs[key], n_envs) for key, codec in self.codecs.items()}

        if self._has_pending:
            # Does the previous transition's next observation equal this observation (byte for byte)?
            prev = (pos - 1) % self.buffer_size
            chained = np.ones(n_envs, dtype=bool)
            for key, values in encoded.items():
                pending = self.pool_observations[key][self._pending_rows]
                chained &= (values.reshape(n_envs, -1).view(np.uint8) == pending.reshape(n_envs, -1).view(np.uint8)).all(1)
            self._next_ref[prev] = np.where(chained, -1, self._pending_rows)
            broken = np.flatnonzero(~chained)
            if broken.size > 0:
                self._pending_rows[broken] = self._allocate(broken.size)

        # The transition being overwritten gives back its pool rows.
        old_refs = self._next_ref[pos]
        if (old_refs >= 0).any():
            self._free_rows.extend(old_refs[old_refs >= 0].tolist())

        for key, values in encoded.items():
            self.slot_observations[key][pos] = values
        for key, codec in self.codecs.items():
            self.pool_observations[key][self._pending_rows] = codec.encode(next_obs[key], n_envs)
        self._next_ref[pos] = self._pending_rows
        self._has_pending = True

        action = np.asarray(action).reshape((n_envs, self.action_dim))
        if self._action_range is not None and (action.min() < self._action_range[0] or action.max() > self._action_range[1]):
            raise ValueError(
                f"action {action.reshape(-1).tolist()} is outside the action space {self.action_space}; "
                "the buffer stores Discrete actions in the smallest integer type that holds the space."
            )
        self.actions[pos] = action
        self.rewards[pos] = np.asarray(reward)
        self.dones[pos] = np.asarray(done) != 0
        if self.handle_timeout_termination:
            self.timeouts[pos] = np.array([info.get("TimeLimit.truncated", False) for info in infos])
        if self.next_action_masks is not None:
            self.next_action_masks[pos] = np.packbits(next_masks_from_infos(infos, n_envs, self.n_actions), axis=1)

        self.pos += 1
        if self.pos == self.buffer_size:
            self.full = True
            self.pos = 0

    def extend(self, *args, **kwargs) -> None:
        """Not supported: add transitions one step at a time with :meth:`add`, as SB3's off-policy loop does."""
        raise NotImplementedError(
            "CompactDictReplayBuffer.extend is not supported: call add() once per env step (as SB3's collect_rollouts does)."
        )

    def reset(self) -> None:
        """Empty the buffer (the allocated arrays are kept)."""
        super().reset()
        self._next_ref[:] = -1
        self._free_rows = list(range(self._pool_capacity - 1, -1, -1))
        self._pending_rows = self._allocate(self.n_envs)
        self._has_pending = False

    # ------------------------------------------------------------------ sampling
    def sample(  # type: ignore[override]
        self,
        batch_size: int,
        env: VecNormalize | None = None,
    ) -> OracleReplayBufferSamples:
        """
        Sample transitions uniformly, drawing random numbers exactly as SB3's ``DictReplayBuffer``.

        :param batch_size: Number of elements to sample
        :param env: associated VecNormalize env, to normalize the observations/rewards when sampling
        :return: the minibatch
        """
        return super(DictReplayBuffer, self).sample(batch_size=batch_size, env=env)  # type: ignore[return-value]

    def _get_samples(  # type: ignore[override]
        self,
        batch_inds: np.ndarray,
        env: VecNormalize | None = None,
        env_indices: np.ndarray | None = None,
    ) -> OracleReplayBufferSamples:
        """
        Gather the transitions at ``(batch_inds, env_indices)``.

        :param batch_inds: slot indices
        :param env: associated VecNormalize env, to normalize the observations/rewards
        :param env_indices: env indices; drawn at random (as SB3 does) when None
        :return: the minibatch
        """
        if env_indices is None:
            env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        batch = len(batch_inds)
        # Rows 0..batch-1 are the observations, rows batch..2*batch-1 the next observations.
        next_inds = batch_inds + 1
        next_inds[next_inds == self.buffer_size] = 0
        slots = np.concatenate((batch_inds, next_inds))
        envs = np.concatenate((env_indices, env_indices))
        refs = self._next_ref[batch_inds, env_indices]
        pooled = np.flatnonzero(refs >= 0)
        pooled_rows = refs[pooled]

        both: dict[str, np.ndarray] = {}
        for key, codec in self.codecs.items():
            stored = self.slot_observations[key][slots, envs]
            stored[batch + pooled] = self.pool_observations[key][pooled_rows]
            both[key] = codec.decode(stored)

        if env is not None:
            obs_ = self._normalize_obs({key: values[:batch] for key, values in both.items()}, env)
            next_obs_ = self._normalize_obs({key: values[batch:] for key, values in both.items()}, env)
            assert isinstance(obs_, dict) and isinstance(next_obs_, dict)
            observations = {key: self.to_torch(values) for key, values in obs_.items()}
            next_observations = {key: self.to_torch(values) for key, values in next_obs_.items()}
        else:
            tensors = {key: th.as_tensor(values, device=self.device) for key, values in both.items()}
            observations = {key: tensor[:batch] for key, tensor in tensors.items()}
            next_observations = {key: tensor[batch:] for key, tensor in tensors.items()}

        dones = (self.dones[batch_inds, env_indices] & ~self.timeouts[batch_inds, env_indices]).astype(np.float32)
        masks = None
        if self.next_action_masks is not None:
            bits = np.unpackbits(self.next_action_masks[batch_inds, env_indices], axis=1, count=self.n_actions)
            masks = th.as_tensor(bits.view(np.bool_), device=self.device)
        rewards = self._normalize_reward(self.rewards[batch_inds, env_indices].reshape(-1, 1), env)
        return OracleReplayBufferSamples(
            observations=observations,
            actions=th.as_tensor(self.actions[batch_inds, env_indices].astype(self._action_dtype), device=self.device),
            next_observations=next_observations,
            dones=th.as_tensor(dones.reshape(-1, 1), device=self.device),
            rewards=th.as_tensor(rewards, device=self.device),
            next_action_masks=masks,
        )
