"""The observation contract: which keys are executor / oracle, and clear errors for bad spaces."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.env_checker import check_env

from sb3_vlog import VLOGDQN, OracleObservationWrapper
from sb3_vlog.common.oracle import ObservationSplit, normalize_oracle_keys
from sb3_vlog.envs.toy import OracleHintBandit

BOX = spaces.Box(0, 1, (3,), np.float32)


def test_split_keeps_space_order() -> None:
    space = spaces.Dict({"b": BOX, "oracle": BOX, "a": BOX})
    split = ObservationSplit.from_space(space, ("oracle",))
    assert split.executor_keys == ("a", "b") or split.executor_keys == tuple(k for k in space.spaces if k != "oracle")
    assert split.oracle_keys == ("oracle",)
    assert split.all_keys == (*split.executor_keys, "oracle")
    obs = {k: np.zeros(3) for k in space.spaces}
    assert set(split.executor(obs)) == set(split.executor_keys)


@pytest.mark.parametrize(
    "space, keys, match",
    [
        (BOX, ("oracle",), r"needs a gymnasium.spaces.Dict.*OracleObservationWrapper"),
        (
            spaces.Dict({"obs": BOX}),
            ("oracle",),
            r"oracle key\(s\) \['oracle'\] not in the observation space, which has keys \['obs'\]",
        ),
        (spaces.Dict({"oracle": BOX}), ("oracle",), r"at least one executor key"),
        (spaces.Dict({"obs": BOX, "oracle": spaces.Dict({"x": BOX})}), ("oracle",), r"nested Dict"),
    ],
)
def test_bad_spaces_raise_clear_errors(space: spaces.Space, keys: tuple, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ObservationSplit.from_space(space, keys)


def test_bad_oracle_keys() -> None:
    with pytest.raises(ValueError, match="empty"):
        normalize_oracle_keys(())
    with pytest.raises(ValueError, match="duplicates"):
        normalize_oracle_keys(("a", "a"))
    assert normalize_oracle_keys("hidden") == ("hidden",)


class _BoxEnv(gym.Env):
    """An env with a Box observation that exposes get_oracle_obs(), as pymahjong does."""

    def __init__(self) -> None:
        self.observation_space = BOX
        self.action_space = spaces.Discrete(2)
        self.oracle_observation_space = spaces.Box(0, 5, (2,), np.float32)
        self.t = 0

    def get_oracle_obs(self) -> np.ndarray:
        return np.array([self.t, 1.0], np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self.np_random.random(3).astype(np.float32), {}

    def step(self, action):
        self.t += 1
        return self.np_random.random(3).astype(np.float32), 0.0, self.t >= 5, False, {}


def test_algorithm_rejects_non_dict_env_with_a_fix() -> None:
    with pytest.raises(ValueError, match="OracleObservationWrapper"):
        VLOGDQN("MultiInputPolicy", _BoxEnv())


def test_algorithm_rejects_missing_oracle_key() -> None:
    with pytest.raises(ValueError, match=r"not in the observation space, which has keys \['observation', 'oracle'\]"):
        VLOGDQN("MultiInputPolicy", OracleHintBandit(), oracle_keys=("hint",))


def test_wrapper_from_get_oracle_obs_passes_check_env() -> None:
    env = OracleObservationWrapper(_BoxEnv())
    check_env(env, warn=True)
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"observation", "oracle"}
    obs, *_ = env.step(0)
    np.testing.assert_array_equal(obs["oracle"], [1.0, 1.0])


def test_wrapper_with_callable_and_explicit_space() -> None:
    env = OracleObservationWrapper(
        _BoxEnv(), oracle_space=spaces.Box(-10, 10, (1,), np.float32), oracle_fn=lambda e: [-e.t], oracle_key="hint"
    )
    check_env(env, warn=True)
    env.reset(seed=1)
    obs, *_ = env.step(1)
    np.testing.assert_array_equal(obs["hint"], [-1.0])
    VLOGDQN("MultiInputPolicy", env, oracle_keys="hint", learning_starts=5).learn(20)


def test_wrapper_errors() -> None:
    class NoOracleSpace(_BoxEnv):
        def __init__(self) -> None:
            super().__init__()
            del self.oracle_observation_space

    with pytest.raises(ValueError, match="needs the oracle's space: pass oracle_space="):
        OracleObservationWrapper(NoOracleSpace())
    with pytest.raises(ValueError, match=r"has no get_oracle_obs\(\) method; pass oracle_fn="):
        OracleObservationWrapper(gym.make("CartPole-v1"), oracle_space=BOX)
    with pytest.raises(ValueError, match="already has the key 'oracle'"):
        OracleObservationWrapper(OracleHintBandit(), oracle_space=BOX, oracle_fn=lambda e: np.zeros(3))
