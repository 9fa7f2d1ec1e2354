"""Nothing silent: non-finite training values stop learn() naming the step and the term; bad arguments are refused."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th

from sb3_vlog import OPDDQN, VLOGDQN, VLOGQRDQN, BaselineDQN, SuphxDQN
from sb3_vlog.common.guards import check_finite_logs
from sb3_vlog.envs.toy import OracleHintBandit

TOY = dict(n_contexts=8, n_actions=4)
SMALL = dict(learning_starts=20, train_freq=1, batch_size=16, policy_kwargs=dict(hidden_size=16), seed=0)


class NanRewardAfter(gym.Wrapper):
    """The bandit, whose reward becomes NaN from env step ``start`` on."""

    def __init__(self, env: gym.Env, start: int) -> None:
        super().__init__(env)
        self.start = start
        self.t = 0

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.t += 1
        return obs, (float("nan") if self.t >= self.start else float(reward)), terminated, truncated, info


@pytest.mark.parametrize("cls", [VLOGDQN, BaselineDQN, VLOGQRDQN], ids=lambda c: c.__name__)
def test_nan_reward_stops_learn_naming_step_and_term(cls: type) -> None:
    kwargs = dict(SMALL, policy_kwargs=dict(hidden_size=16, n_quantiles=5) if cls is VLOGQRDQN else dict(hidden_size=16))
    model = cls("MultiInputPolicy", NanRewardAfter(OracleHintBandit(**TOY), start=40), **kwargs)
    with pytest.raises(
        FloatingPointError, match=r"training stopped at gradient step \d+ \(env step \d+\): non-finite .*loss=nan"
    ):
        model.learn(400)
    assert model.num_timesteps < 400  # it stopped, it did not train on


class InfOracleAfter(gym.ObservationWrapper):
    """The bandit, whose oracle key becomes inf from the ``start``-th observation on."""

    def __init__(self, env: gym.Env, start: int) -> None:
        super().__init__(env)
        self.start = start
        self.t = 0

    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        self.t += 1
        if self.t < self.start:
            return observation
        return {**observation, "oracle": np.full_like(observation["oracle"], np.inf)}


def test_non_finite_observation_stops_learn_naming_step_and_term() -> None:
    model = VLOGDQN("MultiInputPolicy", InfOracleAfter(OracleHintBandit(**TOY), start=60), **SMALL)
    stopped = r"training stopped at gradient step \d+ \(env step \d+\): non-finite loss=nan"
    with pytest.raises(FloatingPointError, match=stopped):
        model.learn(400)
    assert model.num_timesteps < 400  # it stopped, it did not train on


def test_the_check_reads_only_the_logged_means() -> None:
    # finite means: nothing is read per step (the per-step lists are not even tensors here)
    check_finite_logs({"loss": "not read"}, np.array([1.0]), "X", last_step=3)  # type: ignore[dict-item]
    values = {
        "loss": [th.tensor(1.0), th.tensor(2.0), th.tensor(float("nan"))],
        "kl": [th.tensor(1.0)] * 2 + [th.tensor(float("inf"))],
    }
    means = np.array([float("nan"), float("inf")])
    with pytest.raises(FloatingPointError, match=r"gradient step 10 \(env step 99\): non-finite loss=nan, kl=inf"):
        check_finite_logs(values, means, "VLOGDQN", last_step=10, env_step=99)


def test_beta_overflow_is_caught() -> None:
    model = VLOGDQN("MultiInputPolicy", OracleHintBandit(**TOY), **SMALL)
    model.beta_coef.log_beta.data.fill_(1e4)  # beta = exp(1e4) = inf
    with pytest.raises(FloatingPointError, match="beta=inf"):
        model.learn(60)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(batch_size=0), "batch_size must be an integer >= 1"),
        (dict(batch_size=1.5), "batch_size must be an integer"),
        (dict(gamma=1.5), r"gamma must be in \[0, 1\]"),
        (dict(gamma=float("nan")), "gamma must be"),
        (dict(exploration_final_eps=2), r"exploration_final_eps must be in \[0, 1\]"),
        (dict(exploration_initial_eps=-0.1), "exploration_initial_eps"),
        (dict(exploration_fraction=1.5), "exploration_fraction"),
        (dict(buffer_size=0), "buffer_size must be an integer >= 1"),
        (dict(learning_starts=-1), "learning_starts must be an integer >= 0"),
        (dict(learning_rate=0.0), "learning_rate must be > 0"),
        (dict(learning_rate=float("inf")), "learning_rate must be > 0"),
        (dict(tau=-0.1), r"tau must be in \[0, 1\]"),
        (dict(train_freq=0), "train_freq must be an integer >= 1"),
        (dict(train_freq=(4, "hour")), "train_freq must be an int or"),
        (dict(gradient_steps=0), r"gradient_steps must be an integer >= 1 \(or -1\)"),
        (dict(target_update_interval=0), "target_update_interval"),
        (dict(max_grad_norm=-1.0), "max_grad_norm"),
        (dict(beta_init=float("inf")), "beta_init must be finite"),
        (dict(target_kl=float("nan")), "target_kl must be finite"),
    ],
)
def test_arguments_out_of_range_are_refused(kwargs: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        VLOGDQN("MultiInputPolicy", OracleHintBandit(**TOY), **kwargs)


def test_valid_edge_arguments_are_accepted() -> None:
    model = BaselineDQN(
        "MultiInputPolicy", OracleHintBandit(**TOY), gamma=1.0, learning_starts=5e4, gradient_steps=-1,
        exploration_initial_eps=0.0, exploration_final_eps=1.0, train_freq=(1, "episode"), buffer_size=1,
    )  # fmt: skip
    assert model.learning_starts == 50_000 and isinstance(model.learning_starts, int)


def test_method_arguments_are_refused() -> None:
    with pytest.raises(ValueError, match="mu must be >= 0"):
        OPDDQN("MultiInputPolicy", OracleHintBandit(**TOY), mu=float("nan"))
    with pytest.raises(ValueError, match="fade_fraction"):
        SuphxDQN("MultiInputPolicy", OracleHintBandit(**TOY), fade_fraction=0.0)
    model = VLOGDQN("MultiInputPolicy", OracleHintBandit(**TOY), **SMALL)
    with pytest.raises(ValueError, match="total_timesteps must be an integer >= 0"):
        model.learn(-5)
