"""The noisy point mass: dynamics, the noisy executor, the exact oracle, episodes and the registered id."""

import gymnasium as gym
import numpy as np
import pytest

from sb3_vlog.envs import NOISY_POINT_MASS_ID
from sb3_vlog.envs.point_mass import NoisyPointMassEnv


def test_oracle_is_the_true_state_and_the_executor_a_noisy_position() -> None:
    env = NoisyPointMassEnv(obs_noise=0.5)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs) and env.action_space.shape == (2,)
    np.testing.assert_allclose(obs["oracle"][2:], 0.0)  # starts at rest
    errors = []
    for _ in range(400):
        obs, reward, _, truncated, _ = env.step(env.action_space.sample())
        position, velocity = obs["oracle"][:2], obs["oracle"][2:]
        np.testing.assert_allclose(position, env._position, rtol=1e-6)
        np.testing.assert_allclose(velocity, env._velocity, rtol=1e-6)
        assert reward == pytest.approx(-np.linalg.norm(env._position - env.goal))
        errors.append(obs["observation"] - position)
        if truncated:
            env.reset()
    errors = np.asarray(errors)
    assert np.all(np.abs(errors.mean(axis=0)) < 0.1) and np.all(np.abs(errors.std(axis=0) - 0.5) < 0.06)
    clean, _ = NoisyPointMassEnv(obs_noise=0.0).reset(seed=0)
    np.testing.assert_allclose(clean["observation"], clean["oracle"][:2])


def test_dynamics_episode_length_and_success() -> None:
    env = NoisyPointMassEnv(obs_noise=0.0, episode_length=5, dt=0.1, damping=2.0, max_accel=10.0)
    env.reset(seed=1)
    env._position = np.array([0.5, 0.0])
    env._velocity = np.array([0.0, 1.0])
    obs, _, terminated, truncated, _ = env.step(np.array([-1.0, 3.0]))  # the action is clipped to [-1, 1]
    velocity = 0.8 * np.array([0.0, 1.0]) + 0.1 * 10.0 * np.array([-1.0, 1.0])
    np.testing.assert_allclose(obs["oracle"], np.r_[np.array([0.5, 0.0]) + 0.1 * velocity, velocity], rtol=1e-6)
    assert not terminated and not truncated
    # steering towards the (exactly sensed) goal succeeds; the last step says so
    env.reset(seed=2)
    for _ in range(4):
        *_, truncated, info = env.step(-env._position)
        assert not truncated and "is_success" not in info
    far = NoisyPointMassEnv(obs_noise=0.0, episode_length=1)
    far.reset(seed=3)
    far._position = np.array([1.0, 1.0])
    *_, truncated, info = far.step(np.zeros(2))
    assert truncated and info["is_success"] is False
    controller = NoisyPointMassEnv(obs_noise=0.0)
    obs, _ = controller.reset(seed=4)
    for _ in range(controller.episode_length):
        obs, _, _, truncated, info = controller.step(np.clip(-2.0 * obs["observation"], -1, 1))
    assert truncated and info["is_success"] and info["distance"] < 0.05


def test_a_controller_on_the_noisy_executor_alone_solves_it() -> None:
    """The executor carries what the actor needs: a low-gain controller on the noisy position gets near the goal."""
    env = NoisyPointMassEnv()
    returns, successes = [], []
    for seed in range(40):
        obs, _ = env.reset(seed=seed)
        total, truncated = 0.0, False
        while not truncated:
            obs, reward, _, truncated, info = env.step(np.clip(-0.5 * obs["observation"], -1, 1))
            total += reward
        returns.append(total)
        successes.append(info["is_success"])
    random_return = -80.0  # a uniformly random policy: about -82
    assert np.mean(returns) > 0.25 * random_return and np.mean(successes) > 0.3


def test_registered_and_bad_arguments() -> None:
    env = gym.make(NOISY_POINT_MASS_ID, obs_noise=0.1)
    assert isinstance(env.unwrapped, NoisyPointMassEnv) and env.unwrapped.obs_noise == 0.1
    with pytest.raises(ValueError, match="obs_noise"):
        NoisyPointMassEnv(obs_noise=-1.0)
    with pytest.raises(ValueError, match="episode_length"):
        NoisyPointMassEnv(episode_length=0)
