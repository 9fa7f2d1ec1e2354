"""Noisy MinAtar: broken pixels, the clean-frame oracle, options, seeding."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_checker import check_env

pytest.importorskip("minatar")

import sb3_vlog.envs
from sb3_vlog.envs.minatar import BROKEN_VALUE, NoisyMinAtarEnv

GAMES = sb3_vlog.envs.MINATAR_GAMES


@pytest.mark.parametrize("game", GAMES)
def test_check_env_and_spaces(game):
    env = gym.make(f"sb3_vlog/NoisyMinAtar-{game}-v0")
    check_env(env.unwrapped)
    space = env.observation_space
    channels = env.unwrapped.n_channels
    assert space["observation"].shape == space["oracle"].shape == (channels, 10, 10)
    assert env.action_space.n == 6  # the paper's full action set


def _play(env: NoisyMinAtarEnv, steps: int, seed: int):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    frames = [obs]
    for _ in range(steps):
        obs, _, terminated, truncated, _ = env.step(int(rng.integers(env.action_space.n)))
        frames.append(obs)
        if terminated or truncated:
            obs, _ = env.reset()
            frames.append(obs)
    return frames


def test_broken_pixel_rate_and_clean_oracle():
    env = NoisyMinAtarEnv("Seaquest")
    obs, _ = env.reset(seed=0)
    masks = []
    rng = np.random.default_rng(0)
    for _ in range(500):
        noisy, clean = obs["observation"], obs["oracle"]
        clean_game = np.moveaxis(np.asarray(env.game.state(), dtype=bool), -1, 0)
        np.testing.assert_array_equal(clean, clean_game)  # the oracle is minatar's clean frame
        broken = noisy == BROKEN_VALUE
        mask = broken.any(axis=0)
        np.testing.assert_array_equal(broken, np.broadcast_to(mask, broken.shape))  # same mask in all channels
        np.testing.assert_array_equal(noisy[:, ~mask], clean[:, ~mask].astype(np.uint8))  # others keep 0/1
        np.testing.assert_array_equal(mask, env.broken_mask)
        masks.append(mask)
        obs, _, terminated, truncated, _ = env.step(int(rng.integers(6)))
        if terminated or truncated:
            obs, _ = env.reset()
    masks = np.array(masks)
    n = masks.size
    assert abs(masks.mean() - 1 / 8) < 4 * np.sqrt((1 / 8) * (7 / 8) / n)
    # fresh every step: consecutive masks agree only by chance (both broken with probability 1/64)
    both = (masks[1:] & masks[:-1]).mean()
    assert abs(both - 1 / 64) < 4 * np.sqrt((1 / 64) * (63 / 64) / masks[1:].size)


@pytest.mark.parametrize("prob", [0.0, 1.0])
def test_break_probability_extremes(prob):
    env = NoisyMinAtarEnv("Breakout", break_prob=prob)
    for obs in _play(env, 30, seed=1):
        if prob == 0.0:
            np.testing.assert_array_equal(obs["observation"], obs["oracle"].astype(np.uint8))
        else:
            assert (obs["observation"] == BROKEN_VALUE).all()


def test_fixed_mask_options():
    given = np.zeros((10, 10), dtype=bool)
    given[2, 3] = given[7, 7] = True
    env = NoisyMinAtarEnv("Asterix", fixed_mask=given)
    for obs in _play(env, 20, seed=2):
        np.testing.assert_array_equal((obs["observation"] == BROKEN_VALUE).all(axis=0), given)

    env = NoisyMinAtarEnv("Freeway", fixed_mask=True, break_prob=0.3)
    masks = [(obs["observation"] == BROKEN_VALUE).all(axis=0) for obs in _play(env, 20, seed=3)]
    assert all(np.array_equal(m, masks[0]) for m in masks) and 0 < masks[0].sum() < 100
    env.reset()
    assert not np.array_equal(env.broken_mask, masks[0])  # a new mask for the next episode


def test_reset_seed_reproduces_game_and_noise():
    def run(seed: int) -> list:
        return _play(NoisyMinAtarEnv("SpaceInvaders"), 200, seed)

    a, b, c = run(5), run(5), run(6)
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x["observation"], y["observation"])
        np.testing.assert_array_equal(x["oracle"], y["oracle"])
    assert any(not np.array_equal(x["observation"], z["observation"]) for x, z in zip(a, c, strict=False))
    # reseeding after other episodes replays the same episode (sticky-action memory is reset too)
    env = NoisyMinAtarEnv("SpaceInvaders")
    _play(env, 50, seed=9)
    again = _play(env, 40, seed=5)
    for x, y in zip(again, a[: len(again)], strict=True):
        np.testing.assert_array_equal(x["observation"], y["observation"])


def test_minatar_defaults_and_options():
    env = NoisyMinAtarEnv("Seaquest")
    assert env.game.sticky_action_prob == 0.1 and env.game.env.ramping is True
    env = NoisyMinAtarEnv("Seaquest", sticky_action_prob=0.0, difficulty_ramping=False)
    assert env.game.sticky_action_prob == 0.0 and env.game.env.ramping is False
    env = NoisyMinAtarEnv("Breakout", minimal_action_set=True)
    assert env.action_space.n == 3 and env.action_set == [0, 1, 3]  # n, l, r
    assert NoisyMinAtarEnv("space_invaders").game_name == "space_invaders"


def test_truncation_option():
    env = NoisyMinAtarEnv("Freeway", max_episode_steps=5)
    env.reset(seed=0)
    flags = [env.step(0)[3] for _ in range(5)]
    assert flags == [False] * 4 + [True]


def test_render_noisy_and_clean_side_by_side():
    env = NoisyMinAtarEnv("Breakout", render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (100, 210, 3) and img.dtype == np.uint8
    broken = env.broken_mask
    r, c = np.argwhere(broken)[0]
    assert tuple(img[r * 10 + 5, c * 10 + 5]) == (128, 128, 128)  # broken pixel grey on the left
    assert not (img[:, 110:] == 128).all(axis=2).any()  # the clean frame has no grey


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"game": "Pong"}, "unknown MinAtar game"),
        ({"break_prob": 1.5}, "break_prob"),
        ({"break_prob": -0.1}, "break_prob"),
        ({"sticky_action_prob": 2}, "sticky_action_prob"),
        ({"fixed_mask": np.zeros((3, 3), dtype=bool)}, "fixed_mask"),
        ({"max_episode_steps": 0}, "max_episode_steps"),
        ({"render_mode": "human"}, "render_mode"),
    ],
)
def test_bad_options_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        NoisyMinAtarEnv(**{"game": "Breakout", **kwargs})


def test_bad_option_through_gym_make():
    with pytest.raises(ValueError, match="break_prob"):
        gym.make("sb3_vlog/NoisyMinAtar-Breakout-v0", break_prob=2.0)


def test_reset_forgets_the_previous_sticky_action():
    fresh = NoisyMinAtarEnv("Breakout", sticky_action_prob=1.0, break_prob=0.0)  # always repeats the last action
    used = NoisyMinAtarEnv("Breakout", sticky_action_prob=0.0, break_prob=0.0)
    used.reset(seed=0)
    for _ in range(3):
        used.step(3)  # move right: minatar remembers 'r' as the last action
    used.game.sticky_action_prob = 1.0
    a, _ = fresh.reset(seed=11)
    b, _ = used.reset(seed=11)
    for _ in range(5):
        np.testing.assert_array_equal(a["oracle"], b["oracle"])
        a, b = fresh.step(1)[0], used.step(1)[0]
    np.testing.assert_array_equal(a["oracle"], b["oracle"])
