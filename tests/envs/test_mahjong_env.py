"""One-seat Riichi Mahjong on pymahjong: masks, full hands, seeding, opponents, errors."""

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.env_checker import check_env

pytest.importorskip("pymahjong")

import sb3_vlog.envs  # noqa: F401
from sb3_vlog.envs.mahjong import (
    ACTION_MEANINGS,
    N_ACTIONS,
    LegalActionSpace,
    SingleSeatMahjongEnv,
    with_global_numpy_seed,
)

RIICHI, PASS_RIICHI, ANKAN, KAKAN = 48, 52, 45, 47


def _play_hand(env: SingleSeatMahjongEnv, rng: np.random.Generator, seed=None, probe_illegal: bool = False):
    """Play one hand with a random masked agent, checking masks at every decision; return (steps, reward, info)."""
    obs, info = env.reset(seed=seed)
    steps, terminated = 0, False
    while not terminated:
        mask = env.action_masks()
        table = env.table
        np.testing.assert_array_equal(mask, table.get_valid_actions(nhot=True))  # pymahjong's legal actions
        np.testing.assert_array_equal(info["action_mask"], mask)
        np.testing.assert_array_equal(obs["observation"], table.get_obs(0))
        np.testing.assert_array_equal(obs["oracle"], table.get_oracle_obs(0))
        if probe_illegal and not table.riichi_stage2:
            # pymahjong refuses (without changing its state) every action outside the mask
            for a in np.flatnonzero(~mask):
                if a in (RIICHI, PASS_RIICHI):
                    continue
                with pytest.raises(ValueError, match="Not an action"):
                    table.step(0, int(a))
        obs, reward, terminated, truncated, info = env.step(int(rng.choice(np.flatnonzero(mask))))
        assert not truncated
        steps += 1
        if not terminated:
            assert reward == 0.0
    assert env.action_masks().all() and info["action_mask"].all()  # terminal: no legal action, all-ones mask
    return steps, reward, info


def test_spaces_and_action_table():
    env = gym.make("sb3_vlog/Mahjong-v0")
    assert env.observation_space["observation"] == spaces.Box(0, 1, (93, 34), dtype=bool)
    assert env.observation_space["oracle"] == spaces.Box(0, 1, (18, 34), dtype=bool)
    assert env.action_space == spaces.Discrete(54) and len(ACTION_MEANINGS) == N_ACTIONS
    assert ACTION_MEANINGS[48] == "riichi" and ACTION_MEANINGS[53] == "pass response"


def test_check_env():
    check_env(SingleSeatMahjongEnv())


def test_random_masked_agent_plays_many_full_hands():
    env = SingleSeatMahjongEnv(reward_scale=1e-3)
    rng = np.random.default_rng(0)
    lengths = []
    for hand in range(30):
        steps, reward, info = _play_hand(env, rng, seed=hand, probe_illegal=hand < 5)
        lengths.append(steps)
        assert info["payoff"] == info["scores"][0] - 25_000
        assert reward == pytest.approx(info["payoff"] * 1e-3)
        assert isinstance(info["result"], str) and len(info["scores"]) == 4
    assert min(lengths) >= 1 and np.mean(lengths) > 5


def test_reset_seed_reproduces_hand():
    def run(seed: int) -> list:
        env = SingleSeatMahjongEnv()
        rng = np.random.default_rng(123)
        obs, info = env.reset(seed=seed)
        record = [obs["observation"].copy(), obs["oracle"].copy(), info["oya"]]
        for _ in range(3):  # this hand and the two after it (reset without a seed continues the stream)
            terminated = False
            while not terminated:
                obs, reward, terminated, _, info = env.step(int(rng.choice(np.flatnonzero(env.action_masks()))))
                record += [obs["observation"].copy(), obs["oracle"].copy(), reward]
            obs, info = env.reset()
            record += [obs["observation"].copy(), info["oya"]]
        return record

    a, b, c = run(7), run(7), run(8)
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert len(a) != len(c) or any(not np.array_equal(x, z) for x, z in zip(a, c, strict=False))


def test_kans_are_seeded_and_leave_the_global_generator_alone():
    """pymahjong draws the tile of ankan / kakan from numpy's global generator; the env seeds it from its own."""

    def run(seed: int) -> tuple[list, int]:
        env = SingleSeatMahjongEnv()
        rng = np.random.default_rng(0)
        record, kans = [], 0
        env.reset(seed=seed)
        for _ in range(10):
            terminated = False
            while not terminated:
                mask = env.action_masks()
                kan = [a for a in (ANKAN, KAKAN) if mask[a]]
                kans += bool(kan)
                action = kan[0] if kan else int(rng.choice(np.flatnonzero(mask)))
                obs, _, terminated, _, _ = env.step(action)
                record.append(obs["observation"].copy())
            env.reset()
        return record, kans

    np.random.seed(0)
    expected = np.random.random()
    np.random.seed(0)
    first, kans = run(0)
    assert np.random.random() == expected  # the global generator did not move
    assert kans >= 1
    np.random.seed(99)  # a different global state does not change the hands
    second, _ = run(0)
    assert len(first) == len(second) and all(np.array_equal(x, y) for x, y in zip(first, second, strict=True))


def test_with_global_numpy_seed_restores_the_global_generator():
    np.random.seed(0)
    expected = np.random.random(3)
    np.random.seed(0)
    a = with_global_numpy_seed(5, lambda: np.random.randint(1 << 30, size=4))
    b = with_global_numpy_seed(5, lambda: np.random.randint(1 << 30, size=4))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(np.random.random(3), expected)


def test_kan_steps_draw_the_global_generator_from_the_env_seed(monkeypatch):
    """Where pymahjong would draw the kan tile from np.random, the draw follows the env's seed."""

    def draws(seed: int) -> list:
        env = SingleSeatMahjongEnv()
        env.reset(seed=seed)
        out = []
        monkeypatch.setattr(env.table, "step", lambda seat, action: out.append((action, np.random.randint(1 << 30))))
        for action in (ANKAN, KAKAN, ANKAN):
            env._table_step(0, action)
        return out

    np.random.seed(1)
    first = draws(4)
    np.random.seed(2)
    assert draws(4) == first
    assert draws(5) != first


def test_callable_and_model_opponents():
    seen = []

    def first_legal(obs, mask):
        assert set(obs) == {"observation", "oracle"}
        assert obs["observation"].shape == (93, 34) and obs["oracle"].shape == (18, 34)
        assert mask.dtype == bool and mask.shape == (54,) and mask.any()
        seen.append(1)
        return int(np.flatnonzero(mask)[0])

    class Model:
        def __init__(self):
            self.calls = 0

        def predict(self, observation, state=None, episode_start=None, deterministic=False, action_masks=None):
            assert deterministic is True and action_masks is not None
            self.calls += 1
            return np.array(np.flatnonzero(action_masks)[-1]), None

    model = Model()
    env = SingleSeatMahjongEnv(opponents=[first_legal, model, "random"])
    rng = np.random.default_rng(2)
    for hand in range(3):
        _play_hand(env, rng, seed=hand)
    assert len(seen) > 10 and model.calls > 10


def test_illegal_opponent_action_raises():
    def illegal(obs, mask):
        return int(np.flatnonzero(~mask)[0])

    env = SingleSeatMahjongEnv(opponents=illegal, oya=1)  # seat 1 deals, so it decides before the agent
    with pytest.raises(ValueError, match="opponent at seat 1 chose action"):
        env.reset(seed=0)


def test_illegal_agent_action_raises():
    env = SingleSeatMahjongEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="illegal"):
        env.step(int(np.flatnonzero(~env.action_masks())[0]))
    with pytest.raises(ValueError, match="one integer"):
        env.step(np.array([1, 2]))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"opponents": "mahjong_VLOG_CQL.pth"}, "opponent for seat 1"),
        ({"opponents": ["random", "random"]}, "sequence of 3"),
        ({"opponents": [1, 2, 3]}, "opponent for seat 1"),
        ({"oya": 4}, "oya"),
        ({"game_wind": "middle"}, "game_wind"),
        ({"reward_scale": 0.0}, "reward_scale"),
        ({"render_mode": "human"}, "render_mode"),
    ],
)
def test_bad_options_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SingleSeatMahjongEnv(**kwargs)


def test_reset_options():
    env = SingleSeatMahjongEnv()
    _, info = env.reset(seed=0, options={"oya": 2})
    assert info["oya"] == 2
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"dealer": 1})
    with pytest.raises(ValueError, match="no hand in progress"):
        SingleSeatMahjongEnv().step(0)


def test_legal_action_space_samples_legal_actions_and_pickles():
    env = SingleSeatMahjongEnv()
    env.reset(seed=3)
    for _ in range(50):
        assert env.action_masks()[env.action_space.sample()]
    for clone in (pickle.loads(pickle.dumps(env.action_space)), copy.deepcopy(env.action_space)):
        assert isinstance(clone, LegalActionSpace) and clone == spaces.Discrete(54)
        assert 0 <= clone.sample() < 54


def test_render_ansi():
    env = SingleSeatMahjongEnv(render_mode="ansi")
    env.reset(seed=0)
    text = env.render()
    assert "seat 0 (agent)" in text and "seat 3" in text
