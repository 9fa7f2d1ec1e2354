"""Clear errors at construction for inputs that used to fail deep inside SB3 or torch (or silently)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from sb3_vlog import VLOGDQN, BaselineDQN, MinAtarCNN, MLPEncoder, OracleDQN
from sb3_vlog.envs.toy import OracleHintBandit

HINT = spaces.Box(0.0, 1.0, (3,), np.float32)


class SpaceEnv(gym.Env):
    """An env of any spaces, sampling them; it checks every action it gets."""

    def __init__(self, observation_space: spaces.Dict, action_space: spaces.Space) -> None:
        self.observation_space = observation_space
        self.action_space = action_space

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        assert self.action_space.contains(action), f"action {action} not in {self.action_space}"
        return self.observation_space.sample(), 0.0, False, False, {}


def _env(observation: spaces.Space, oracle: spaces.Space = HINT, actions: spaces.Space | None = None) -> SpaceEnv:
    return SpaceEnv(spaces.Dict({"observation": observation, "oracle": oracle}), actions or spaces.Discrete(3))


@pytest.mark.parametrize("bad", [None, 5])
def test_oracle_keys_none_or_not_names(bad: Any) -> None:
    with pytest.raises(ValueError, match="oracle_keys") as info:
        VLOGDQN("MultiInputPolicy", OracleHintBandit(), oracle_keys=bad)
    assert "('oracle',)" in str(info.value) or "key name" in str(info.value)


@pytest.mark.parametrize("cls", [VLOGDQN, BaselineDQN], ids=lambda c: c.__name__)
def test_discrete_actions_not_starting_at_0_are_refused(cls: type) -> None:
    with pytest.raises(ValueError, match=r"Discrete action space starting at 0, got Discrete\(4, start=5\).*TransformAction"):
        cls("MultiInputPolicy", _env(HINT, actions=spaces.Discrete(4, start=5)))


def test_the_wrapper_the_message_suggests_works() -> None:
    env = gym.wrappers.TransformAction(_env(HINT, actions=spaces.Discrete(4, start=5)), lambda a: a + 5, spaces.Discrete(4))
    VLOGDQN("MultiInputPolicy", env, learning_starts=5, batch_size=8, policy_kwargs=dict(hidden_size=8)).learn(20)


@pytest.mark.parametrize(
    "image",
    [
        spaces.Box(0, 255, (3, 8, 8), np.uint8),  # channels first
        spaces.Box(0, 255, (20, 40, 1), np.uint8),  # channels last (SB3 transposes it), too low
    ],
)
def test_small_images_for_nature_cnn_are_refused_naming_the_key(image: spaces.Box) -> None:
    with pytest.raises(ValueError, match=r"key 'observation' is an image of \d+x\d+ .*NatureCNN.*at least 36x36.*MinAtarCNN"):
        VLOGDQN("MultiInputPolicy", _env(image))
    with pytest.raises(ValueError, match=r"key 'oracle' is an image"):
        OracleDQN("MultiInputPolicy", _env(HINT, oracle=image))


def test_unnormalised_float_images_are_checked_too() -> None:
    image = spaces.Box(0.0, 1.0, (1, 10, 10), np.float32)
    VLOGDQN("MultiInputPolicy", _env(image), buffer_size=10, policy_kwargs=dict(hidden_size=8))  # flattened: fine
    with pytest.raises(ValueError, match="is an image of 10x10"):
        VLOGDQN("MultiInputPolicy", _env(image), policy_kwargs=dict(normalize_images=False))


def test_images_the_encoders_can_read_build() -> None:
    VLOGDQN("MultiInputPolicy", _env(spaces.Box(0, 255, (1, 36, 36), np.uint8)), buffer_size=10)
    small = spaces.Box(0, 1, (4, 10, 10), np.uint8)
    VLOGDQN(
        "MultiInputPolicy", _env(small, oracle=small), buffer_size=10, policy_kwargs=dict(features_extractor_class=MinAtarCNN)
    ).learn(5)


@pytest.mark.parametrize("extractor", [None, MLPEncoder], ids=["CombinedExtractor", "MLPEncoder"])
@pytest.mark.parametrize("key", ["observation", "oracle"])
def test_scalar_boxes_are_refused_naming_the_key(key: str, extractor: type | None) -> None:
    scalar = spaces.Box(0.0, 1.0, (), np.float32)
    env = _env(scalar) if key == "observation" else _env(HINT, oracle=scalar)
    kwargs = {} if extractor is None else dict(features_extractor_class=extractor)
    with pytest.raises(ValueError, match=rf"key '{key}' is a Box of shape \(\).*shape \(1,\)"):
        BaselineDQN("MultiInputPolicy", env, policy_kwargs=kwargs)
