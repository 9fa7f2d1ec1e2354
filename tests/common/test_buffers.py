"""CompactDictReplayBuffer against SB3's DictReplayBuffer (and MaskedDictReplayBuffer) fed the same transitions."""

from __future__ import annotations

import pickle
from copy import deepcopy
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from gymnasium.wrappers import TimeLimit
from stable_baselines3 import DQN
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_vlog.common.buffers import (
    NEXT_ACTION_MASK_KEY,
    CompactDictReplayBuffer,
    MaskedDictReplayBuffer,
    compact_buffer_supported,
    is_binary_space,
)
from sb3_vlog.common.compact_buffer import KeyCodec

N_ACTIONS = 5


class RandomDictEnv(gym.Env):
    """Random Dict observations of every stored kind; terminates with probability ``terminate_prob``."""

    def __init__(self, terminate_prob: float = 0.15) -> None:
        self.observation_space = spaces.Dict(
            {
                "executor": spaces.Box(0, 2, (2, 3, 3), np.uint8),  # not binary: stored as is
                "oracle": spaces.Box(0, 1, (5, 7), bool),  # 35 bits: a partial last byte
                "flags": spaces.MultiBinary(3),
                "bits": spaces.Box(0, 1, (4,), np.uint8),
                "count": spaces.Discrete(4),
                "real": spaces.Box(-1.0, 1.0, (2,), np.float32),
            }
        )
        self.action_space = spaces.Discrete(N_ACTIONS)
        self.terminate_prob = terminate_prob

    def _obs(self) -> dict[str, Any]:
        rng = self.np_random
        return {
            "executor": rng.integers(0, 3, (2, 3, 3)).astype(np.uint8),
            "oracle": rng.random((5, 7)) < 0.5,
            "flags": rng.integers(0, 2, 3).astype(np.int8),
            "bits": rng.integers(0, 2, 4).astype(np.uint8),
            "count": int(rng.integers(4)),
            "real": rng.uniform(-1, 1, 2).astype(np.float32),
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        return self._obs(), {}

    def step(self, action):
        terminated = bool(self.np_random.random() < self.terminate_prob)
        return self._obs(), float(self.np_random.normal()), terminated, False, {}


def make_venv(n_envs: int, max_steps: int = 6) -> DummyVecEnv:
    return DummyVecEnv([lambda: TimeLimit(RandomDictEnv(), max_episode_steps=max_steps) for _ in range(n_envs)])


def assert_same_samples(ours: CompactDictReplayBuffer, ref: DictReplayBuffer, monkeypatch, env=None) -> None:
    """Every stored (slot, env) transition, sampled from both buffers, gives equal tensors of equal dtype."""
    assert ours.size() == ref.size() and ours.pos == ref.pos and ours.full == ref.full
    size = ref.size()
    batch_inds = np.repeat(np.arange(size), ref.n_envs)
    env_inds = np.tile(np.arange(ref.n_envs), size)
    with monkeypatch.context() as patch:
        patch.setattr(np.random, "randint", lambda *args, **kwargs: env_inds.copy())
        expected = ref._get_samples(batch_inds.copy(), env=env)
    got = ours._get_samples(batch_inds.copy(), env=env, env_indices=env_inds.copy())
    assert_samples_equal(got, expected)


def assert_samples_equal(got, expected) -> None:
    for field in ("observations", "next_observations"):
        got_obs, exp_obs = getattr(got, field), getattr(expected, field)
        assert got_obs.keys() == exp_obs.keys()
        for key in exp_obs:
            assert got_obs[key].dtype == exp_obs[key].dtype, (field, key)
            assert got_obs[key].shape == exp_obs[key].shape, (field, key)
            assert th.equal(got_obs[key], exp_obs[key]), (field, key)
    for field in ("actions", "dones", "rewards"):
        got_t, exp_t = getattr(got, field), getattr(expected, field)
        assert got_t.dtype == exp_t.dtype and got_t.shape == exp_t.shape, field
        assert th.equal(got_t, exp_t), field
    exp_masks = getattr(expected, "next_action_masks", None)
    if exp_masks is None:
        assert got.next_action_masks is None
    else:
        assert got.next_action_masks.dtype == th.bool
        assert th.equal(got.next_action_masks, exp_masks)


def pooled_count_from_reference(ref: DictReplayBuffer) -> int:
    """How many stored transitions (the newest excluded) have a next obs that is not the following slot's obs."""
    size, count = ref.size(), 0
    newest = (ref.pos - 1) % ref.buffer_size
    for slot in range(size):
        if slot == newest:
            continue
        following = (slot + 1) % ref.buffer_size
        for env_idx in range(ref.n_envs):
            same = all(
                np.array_equal(ref.next_observations[key][slot, env_idx], ref.observations[key][following, env_idx])
                for key in ref.observations
            )
            count += not same
    return count


def collect_sb3_style(venv, buffers, n_steps: int, rng: np.random.Generator, restart_prob: float = 0.0) -> dict[str, int]:
    """
    Step ``venv`` with random actions and add each step to every buffer the way SB3's
    ``OffPolicyAlgorithm._store_transition`` does (``terminal_observation`` replaces the next obs
    of envs that are done), with a random next-state action mask in ``infos``.
    ``restart_prob`` resets all envs between steps (as a new ``learn()`` call does), breaking the chain.
    """
    counts = {"terminated": 0, "truncated": 0, "restarts": 0}
    obs = venv.reset()
    for _ in range(n_steps):
        if rng.random() < restart_prob:
            obs = venv.reset()
            counts["restarts"] += 1
        actions = rng.integers(N_ACTIONS, size=venv.num_envs)
        new_obs, rewards, dones, infos = venv.step(actions)
        next_obs = deepcopy(new_obs)
        for i, done in enumerate(dones):
            if done and infos[i].get("terminal_observation") is not None:
                for key in next_obs:
                    next_obs[key][i] = infos[i]["terminal_observation"][key]
            if done:
                counts["truncated" if infos[i].get("TimeLimit.truncated") else "terminated"] += 1
            infos[i][NEXT_ACTION_MASK_KEY] = rng.random(N_ACTIONS) < 0.6
        for buffer in buffers:
            buffer.add(deepcopy(obs), deepcopy(next_obs), actions.copy(), rewards.copy(), dones.copy(), deepcopy(infos))
        obs = new_obs
    return counts


# ---------------------------------------------------------------------------- bit packing


@pytest.mark.parametrize(
    "space",
    [
        spaces.Box(0, 1, (93, 34), bool),
        spaces.Box(0, 1, (18, 34), bool),
        spaces.Box(0, 1, (5, 7), bool),
        spaces.Box(0, 1, (1,), bool),
        spaces.MultiBinary(13),
        spaces.MultiBinary((3, 4)),
        spaces.Box(0, 1, (4, 10, 10), np.uint8),
        spaces.Box(0, 1, (9,), np.int64),
    ],
)
def test_bitpack_round_trip(space):
    rng = np.random.default_rng(0)
    codec = KeyCodec("k", space)
    assert codec.packed
    values = (rng.random((6, *codec.shape)) < 0.5).astype(space.dtype)
    stored = codec.encode(values, 6)
    assert stored.dtype == np.uint8 and stored.shape == (6, (int(np.prod(codec.shape)) + 7) // 8)
    decoded = codec.decode(stored)
    assert decoded.dtype == space.dtype and decoded.shape == values.shape
    np.testing.assert_array_equal(decoded, values)
    # the same layout as numpy's packbits of the flattened observation
    np.testing.assert_array_equal(stored, np.packbits(values.reshape(6, -1).astype(bool), axis=1))


def test_binary_space_detection():
    assert is_binary_space(spaces.Box(0, 1, (3,), bool))
    assert is_binary_space(spaces.Box(0, 1, (3,), np.uint8))
    assert is_binary_space(spaces.MultiBinary(4))
    assert not is_binary_space(spaces.Box(0, 2, (3,), np.uint8))
    assert not is_binary_space(spaces.Box(0.0, 1.0, (3,), np.float32))
    assert not is_binary_space(spaces.Discrete(2))
    codec = KeyCodec("executor", spaces.Box(0, 2, (4, 10, 10), np.uint8))
    assert not codec.packed and codec.stored_nbytes == 400


def test_binary_key_rejects_other_values():
    codec = KeyCodec("bits", spaces.Box(0, 1, (4,), np.uint8))
    with pytest.raises(ValueError, match=r"'bits'.*values other than 0 and 1"):
        codec.encode(np.array([[0, 1, 2, 1]], dtype=np.uint8), 1)


# ---------------------------------------------------------------------------- against SB3's collect loop


@pytest.mark.parametrize("n_envs", [1, 3])
@pytest.mark.parametrize("handle_timeout_termination", [True, False])
def test_matches_dict_replay_buffer_in_sb3_collect_loop(n_envs, handle_timeout_termination, monkeypatch):
    """SB3's DQN collects the same random transitions into both buffers; learn() restarts break the chain."""
    buffer_size = 20 * n_envs
    models = {}
    for name, buffer_class in (("sb3", DictReplayBuffer), ("ours", CompactDictReplayBuffer)):
        models[name] = DQN(
            "MultiInputPolicy",
            make_venv(n_envs),
            buffer_size=buffer_size,
            learning_starts=10**6,
            replay_buffer_class=buffer_class,
            replay_buffer_kwargs={"handle_timeout_termination": handle_timeout_termination},
            policy_kwargs={"net_arch": [8]},
            seed=3,
            device="cpu",
        )
    ref, ours = models["sb3"].replay_buffer, models["ours"].replay_buffer
    assert isinstance(ours, CompactDictReplayBuffer) and not isinstance(ref, CompactDictReplayBuffer)
    checked_states = set()
    for chunk, reset in ((7, True), (9, False), (30, True), (11, False), (25, False)):
        for model in models.values():
            model.learn(total_timesteps=chunk * n_envs, reset_num_timesteps=reset)
        np.testing.assert_array_equal(ours.actions[..., 0], ref.actions[..., 0])  # same stream in both
        assert_same_samples(ours, ref, monkeypatch)
        assert ours.n_pooled_next_observations == pooled_count_from_reference(ref)
        checked_states.add(ours.full)
        # sample() draws random numbers exactly as SB3 does
        np.random.seed(chunk)
        expected = ref.sample(32)
        np.random.seed(chunk)
        assert_samples_equal(ours.sample(32), expected)
    assert checked_states == {False, True}  # before and after wrap-around
    assert (ref.dones * (1 - ref.timeouts)).sum() > 0  # terminations in the final buffer
    if handle_timeout_termination:
        assert (ref.dones * ref.timeouts).sum() > 0  # truncations, whose dones are masked
    else:
        assert ref.timeouts.sum() == 0


def test_matches_dict_replay_buffer_with_vec_normalize(monkeypatch):
    """Stored observations are the unnormalized ones; sample(env=VecNormalize) normalizes them as SB3 does."""
    models = {}
    for name, buffer_class in (("sb3", DictReplayBuffer), ("ours", CompactDictReplayBuffer)):
        venv = VecNormalize(make_venv(2), norm_obs_keys=["real", "executor"], norm_reward=True)
        models[name] = DQN(
            "MultiInputPolicy",
            venv,
            buffer_size=30,
            learning_starts=10**6,
            replay_buffer_class=buffer_class,
            policy_kwargs={"net_arch": [8]},
            seed=5,
            device="cpu",
        )
        models[name].learn(total_timesteps=50)
    ref, ours = models["sb3"].replay_buffer, models["ours"].replay_buffer
    vec_normalize = models["sb3"].get_vec_normalize_env()
    assert ref.full
    assert_same_samples(ours, ref, monkeypatch, env=vec_normalize)
    sample = ours._get_samples(np.array([0, 1]), env=vec_normalize, env_indices=np.array([0, 1]))
    assert sample.observations["real"].dtype == th.float32 and sample.observations["oracle"].dtype == th.bool


# ---------------------------------------------------------------------------- masks, chain breaks, several envs


@pytest.mark.parametrize("restart_prob", [0.0, 0.2])
@pytest.mark.parametrize("buffer_size", [3, 6, 36])  # 1, 2 and 12 slots per env
def test_matches_masked_buffer_with_next_action_masks(restart_prob, buffer_size, monkeypatch):
    rng = np.random.default_rng(1)
    venv = make_venv(3, max_steps=5)
    venv.seed(11)
    space, action_space = venv.observation_space, venv.action_space
    ref = MaskedDictReplayBuffer(buffer_size, space, action_space, device="cpu", n_envs=3, store_action_masks=True)
    ours = CompactDictReplayBuffer(buffer_size, space, action_space, device="cpu", n_envs=3, store_action_masks=True)
    counts = {"terminated": 0, "truncated": 0, "restarts": 0}
    for n_steps in (1, 4, 6, 20, 17):  # partly filled, full, several wrap-arounds
        new_counts = collect_sb3_style(venv, [ref, ours], n_steps, rng, restart_prob=restart_prob)
        counts = {key: counts[key] + new_counts[key] for key in counts}
        assert_same_samples(ours, ref, monkeypatch)
        assert ours.n_pooled_next_observations == pooled_count_from_reference(ref)
    assert counts["terminated"] > 0 and counts["truncated"] > 0
    assert (counts["restarts"] > 0) == (restart_prob > 0)


def test_unchained_and_constant_streams(monkeypatch):
    """Transitions whose next obs never / always equals the following obs: the side pool holds all / none of them."""
    space = RandomDictEnv().observation_space
    space.seed(0)
    rng = np.random.default_rng(2)

    def draw() -> dict[str, np.ndarray]:
        return {key: np.stack([np.asarray(space[key].sample()) for _ in range(2)]) for key in space}

    for constant in (False, True):
        ref = DictReplayBuffer(24, space, spaces.Discrete(N_ACTIONS), device="cpu", n_envs=2)
        ours = CompactDictReplayBuffer(24, space, spaces.Discrete(N_ACTIONS), device="cpu", n_envs=2)
        fixed = draw()
        for _ in range(30):
            obs, next_obs = (fixed, fixed) if constant else (draw(), draw())
            action, reward, done = rng.integers(N_ACTIONS, size=2), rng.random(2), rng.random(2) < 0.3
            infos = [{"TimeLimit.truncated": bool(rng.random() < 0.5)} for _ in range(2)]
            for buffer in (ref, ours):
                buffer.add(deepcopy(obs), deepcopy(next_obs), action, reward, done, infos)
        assert_same_samples(ours, ref, monkeypatch)
        assert ours.n_pooled_next_observations == (0 if constant else ours.buffer_size * 2 - 2)
        assert ours.n_pooled_next_observations == pooled_count_from_reference(ref)


# ---------------------------------------------------------------------------- memory, errors, state


def test_mahjong_shaped_memory_is_a_tenth_of_dict_replay_buffer():
    space = spaces.Dict({"observation": spaces.Box(0, 1, (93, 34), bool), "oracle": spaces.Box(0, 1, (18, 34), bool)})
    action_space = spaces.Discrete(54)
    ours = CompactDictReplayBuffer(1000, space, action_space, device="cpu", store_action_masks=True)
    ref = MaskedDictReplayBuffer(1000, space, action_space, device="cpu", store_action_masks=True)
    ref_nbytes = sum(a.nbytes for a in [*ref.observations.values(), *ref.next_observations.values()]) + sum(
        a.nbytes for a in (ref.actions, ref.rewards, ref.dones, ref.timeouts, ref.next_action_masks)
    )
    # per slot: 396 + 77 packed observation bytes, 7 mask bytes, 1 action, 4 reward, 1 done, 1 timeout, 4 next-ref;
    # per side-pool row: 396 + 77; plus the pending row index
    assert ours.nbytes == 1000 * 491 + ours._pool_capacity * 473 + 8
    rng = np.random.default_rng(0)
    obs = {key: rng.random((1, *sub.shape)) < 0.1 for key, sub in space.items()}
    for step in range(3000):  # episodes of 20 steps, three times around the ring
        next_obs = {key: rng.random((1, *sub.shape)) < 0.1 for key, sub in space.items()}
        done = np.array([step % 20 == 19])
        infos = [{NEXT_ACTION_MASK_KEY: rng.random(54) < 0.5}]
        ours.add(obs, next_obs, rng.integers(54, size=1), rng.random(1), done, infos)
        obs = {key: rng.random((1, *sub.shape)) < 0.1 for key, sub in space.items()} if done[0] else next_obs
    assert ours.n_pooled_next_observations == 49  # one in 20 stored transitions, the newest (pending) excluded
    assert ours.bytes_per_transition <= 0.1 * ref_nbytes / 1000
    assert ref_nbytes / 1000 >= 7548


def test_errors():
    space = RandomDictEnv().observation_space
    with pytest.raises(ValueError, match="optimize_memory_usage=False"):
        CompactDictReplayBuffer(10, space, spaces.Discrete(3), optimize_memory_usage=True)
    with pytest.raises(ValueError, match="Dict observation space"):
        CompactDictReplayBuffer(10, spaces.Box(0, 1, (3,)), spaces.Discrete(3))
    with pytest.raises(ValueError, match="nested"):
        CompactDictReplayBuffer(10, spaces.Dict({"a": spaces.Dict({"b": spaces.Discrete(2)})}), spaces.Discrete(3))
    assert compact_buffer_supported(space) and not compact_buffer_supported(spaces.Box(0, 1, (3,)))
    buffer = CompactDictReplayBuffer(10, space, spaces.Discrete(3), store_action_masks=True)
    obs = {key: np.asarray(space[key].sample())[None] for key in space}
    with pytest.raises(ValueError, match="next_action_mask"):
        buffer.add(obs, obs, np.array([1]), np.array([0.0]), np.array([False]), [{}])
    with pytest.raises(ValueError, match="outside the action space"):
        buffer.add(obs, obs, np.array([3]), np.array([0.0]), np.array([False]), [{NEXT_ACTION_MASK_KEY: [1, 1, 1]}])
    with pytest.raises(NotImplementedError, match="add"):
        buffer.extend(obs, obs, np.array([1]), np.array([0.0]), np.array([False]), [{}])


def test_pickle_and_reset(monkeypatch):
    rng = np.random.default_rng(4)
    venv = make_venv(2)
    venv.seed(0)
    ref = DictReplayBuffer(16, venv.observation_space, venv.action_space, device="cpu", n_envs=2)
    ours = CompactDictReplayBuffer(16, venv.observation_space, venv.action_space, device="cpu", n_envs=2)
    collect_sb3_style(venv, [ref, ours], 13, rng)
    restored = pickle.loads(pickle.dumps(ours))
    assert_same_samples(restored, ref, monkeypatch)
    ours.reset()
    ref.reset()
    assert ours.size() == 0 and ours.n_pooled_next_observations == 0
    collect_sb3_style(venv, [ref, ours], 5, rng)
    assert_same_samples(ours, ref, monkeypatch)
