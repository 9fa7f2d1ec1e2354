"""SB3 compatibility: SB3's buffers, load(policy_kwargs=...), optimize_memory_usage, q_net, input scale, Gym-API hint."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.monitor import Monitor

from sb3_vlog import VLOGDQN, VLOGQRDQN, BaselineDQN, OracleDQN, SuphxDQN
from sb3_vlog.common.latent import LOG_SIGMA_MAX, LOG_SIGMA_MIN, GaussianLatentHead
from sb3_vlog.envs.toy import MaskedHintEnv, OracleHintBandit
from sb3_vlog.vlog.policies import VLOGPolicy

TOY = dict(n_contexts=8, n_actions=4)
SMALL = dict(learning_starts=20, train_freq=1, batch_size=16, seed=0)
ALGOS = [VLOGDQN, BaselineDQN, OracleDQN, SuphxDQN, VLOGQRDQN]


def _policy_kwargs(cls: type) -> dict[str, Any]:
    return dict(hidden_size=16, n_quantiles=5) if cls is VLOGQRDQN else dict(hidden_size=16)


class GoalHintEnv(gym.Env):
    """A goal-conditioned env (HER's Dict keys) with an oracle key: the desired goal, seen in training."""

    def __init__(self) -> None:
        box = spaces.Box(0.0, 1.0, (2,), np.float32)
        self.observation_space = spaces.Dict(
            {"observation": spaces.Box(0.0, 1.0, (4,), np.float32), "achieved_goal": box, "desired_goal": box, "oracle": box}
        )
        self.action_space = spaces.Discrete(3)
        self._t = 0
        self._goal = np.zeros(2, np.float32)

    def _obs(self) -> dict[str, np.ndarray]:
        achieved = self.np_random.random(2).astype(np.float32)
        return {
            "observation": self.np_random.random(4).astype(np.float32),
            "achieved_goal": achieved,
            "desired_goal": self._goal.copy(),
            "oracle": self._goal.copy(),
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict[str, np.ndarray], dict]:
        super().reset(seed=seed)
        self._goal = self.np_random.random(2).astype(np.float32)
        self._t = 0
        return self._obs(), {}

    def step(self, action: int) -> tuple[dict[str, np.ndarray], float, bool, bool, dict]:
        self._t += 1
        obs = self._obs()
        reward = float(self.compute_reward(obs["achieved_goal"], obs["desired_goal"], {}))
        return obs, reward, False, self._t >= 5, {"is_success": reward == 0.0}

    def compute_reward(self, achieved: np.ndarray, desired: np.ndarray, info: Any) -> np.ndarray:
        far = np.linalg.norm(np.asarray(achieved) - np.asarray(desired), axis=-1) > 0.3
        return -far.astype(np.float32)


@pytest.mark.parametrize("cls", ALGOS, ids=lambda c: c.__name__)
def test_sb3_dict_replay_buffer_trains_unmasked(cls: type) -> None:
    model = cls(
        "MultiInputPolicy",
        OracleHintBandit(**TOY),
        replay_buffer_class=DictReplayBuffer,
        policy_kwargs=_policy_kwargs(cls),
        **SMALL,
    )
    assert type(model.replay_buffer) is DictReplayBuffer
    model.learn(60)
    assert model._n_updates > 0 and np.isfinite(model.last_train_stats["loss"])


def test_her_replay_buffer_trains_with_eval_callback_success_logging(tmp_path: Path) -> None:
    model = VLOGDQN(
        "MultiInputPolicy",
        GoalHintEnv(),
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs=dict(n_sampled_goal=2),
        policy_kwargs=dict(hidden_size=16),
        **SMALL,
    )
    evaluation = EvalCallback(Monitor(GoalHintEnv()), eval_freq=30, n_eval_episodes=2, log_path=str(tmp_path), verbose=0)
    model.learn(60, callback=evaluation)
    assert isinstance(model.replay_buffer, HerReplayBuffer) and np.isfinite(model.last_train_stats["kl"])
    assert len(evaluation.evaluations_successes) == 2  # SB3's success logging read info["is_success"]


def test_sb3_buffer_refused_up_front_when_masks_are_needed() -> None:
    with pytest.raises(ValueError, match="cannot store the next state's mask"):
        VLOGDQN("MultiInputPolicy", MaskedHintEnv(), replay_buffer_class=DictReplayBuffer)


def test_load_accepts_the_constructor_policy_kwargs(tmp_path: Path) -> None:
    policy_kwargs = dict(hidden_size=16, net_arch=(16, 16))  # a tuple, stored as a JSON list
    model = VLOGDQN("MultiInputPolicy", OracleHintBandit(**TOY), policy_kwargs=policy_kwargs, oracle_keys=["oracle"], **SMALL)
    model.learn(30)
    model.save(tmp_path / "m.zip")
    loaded = VLOGDQN.load(tmp_path / "m.zip", env=OracleHintBandit(**TOY), policy_kwargs=policy_kwargs)
    assert loaded.policy.net_arch == [16, 16] and loaded.oracle_keys == ("oracle",)
    # oracle_keys given as a tuple or a list compare equal to the stored ones
    VLOGDQN.load(tmp_path / "m.zip", policy_kwargs={**policy_kwargs, "oracle_keys": ("oracle",)})
    VLOGDQN.load(tmp_path / "m", policy_kwargs={**policy_kwargs, "oracle_keys": ["oracle"]})
    with pytest.raises(ValueError, match=r"hidden_size: stored 16, given 32"):
        VLOGDQN.load(tmp_path / "m.zip", policy_kwargs=dict(hidden_size=32, net_arch=(16, 16)))


def test_load_with_policy_kwargs_holding_classes(tmp_path: Path) -> None:
    # policy_kwargs with a class are cloudpickled as a whole: tuples stay tuples there
    from sb3_vlog import MLPEncoder

    policy_kwargs = dict(hidden_size=16, features_extractor_class=MLPEncoder, features_extractor_kwargs=dict(features_dim=16))
    model = BaselineDQN("MultiInputPolicy", OracleHintBandit(**TOY), policy_kwargs=policy_kwargs, **SMALL)
    model.save(tmp_path / "b.zip")
    loaded = BaselineDQN.load(tmp_path / "b.zip", policy_kwargs=policy_kwargs)
    assert loaded.policy.features_extractor_class is MLPEncoder


def test_optimize_memory_usage() -> None:
    model = VLOGDQN("MultiInputPolicy", OracleHintBandit(**TOY), optimize_memory_usage=False)
    assert model.optimize_memory_usage is False
    with pytest.raises(ValueError, match=r"optimize_memory_usage=True is not supported.*Dict"):
        VLOGDQN("MultiInputPolicy", OracleHintBandit(**TOY), optimize_memory_usage=True)


@pytest.mark.parametrize("cls", ALGOS, ids=lambda c: c.__name__)
def test_q_net_predict_like_sb3(cls: type) -> None:
    model = cls("MultiInputPolicy", OracleHintBandit(**TOY), policy_kwargs=_policy_kwargs(cls), seed=0)
    rng = np.random.default_rng(0)
    obs = {
        "observation": rng.normal(size=(6, 8)).astype(np.float32),
        "oracle": np.eye(4, dtype=np.float32)[rng.integers(4, size=6)],
    }
    actions, state = model.q_net.predict(obs)
    assert state is None and actions.shape == (6,)
    np.testing.assert_array_equal(actions, model.predict(obs, deterministic=True)[0])
    single, _ = model.q_net.predict({k: v[0] for k, v in obs.items()})
    assert single.shape == () and single == actions[0]
    mask = np.zeros(4, dtype=bool)
    mask[1] = True
    assert (model.q_net_target.predict(obs, action_masks=np.tile(mask, (6, 1)))[0] == 1).all()


@pytest.mark.parametrize("cls", ALGOS, ids=lambda c: c.__name__)
def test_q_net_saves_and_loads_alone_like_sb3(cls: type, tmp_path: Path) -> None:
    # SB3's test_save_load_q_net: random weights, predict, q_net.save, QNetClass.load, same weights and actions
    model = cls("MultiInputPolicy", OracleHintBandit(**TOY), policy_kwargs=_policy_kwargs(cls), seed=0)
    q_net = model.q_net
    q_net.load_state_dict({name: th.rand_like(value) for name, value in q_net.state_dict().items()})
    params = {name: value.clone() for name, value in q_net.state_dict().items()}
    rng = np.random.default_rng(2)
    obs = {
        "observation": rng.normal(size=(10, 8)).astype(np.float32),
        "oracle": np.eye(4, dtype=np.float32)[rng.integers(4, size=10)],
    }
    selected, _ = q_net.predict(obs, deterministic=True)
    q_net.save(tmp_path / "q_net.pkl")
    loaded = type(q_net).load(tmp_path / "q_net.pkl")
    assert type(loaded) is type(q_net) and loaded is not q_net
    assert loaded.state_dict().keys() == params.keys()
    for name, value in loaded.state_dict().items():
        th.testing.assert_close(value, params[name])
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], selected)


def test_policy_saves_and_loads_alone(tmp_path: Path) -> None:
    model = VLOGDQN("MultiInputPolicy", OracleHintBandit(**TOY), policy_kwargs=dict(hidden_size=16), seed=0)
    model.policy.save(str(tmp_path / "policy.pt"))
    policy = VLOGPolicy.load(str(tmp_path / "policy.pt"))
    obs = {"observation": np.random.default_rng(1).normal(size=(5, 8)).astype(np.float32)}
    np.testing.assert_array_equal(policy.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


@pytest.mark.parametrize("cls", ALGOS, ids=lambda c: c.__name__)
def test_tau_zero_is_accepted_and_freezes_the_target(cls: type) -> None:
    # SB3 accepts tau in [0, 1]; with 0 the polyak update leaves the target network as it was
    model = cls(
        "MultiInputPolicy",
        OracleHintBandit(**TOY),
        tau=0.0,
        target_update_interval=1,
        policy_kwargs=_policy_kwargs(cls),
        **SMALL,
    )
    before = [p.detach().clone() for p in model.q_net_target.parameters()]
    online = [p.detach().clone() for p in model.q_net.parameters()]
    model.learn(60)
    assert any(not th.equal(a, b) for a, b in zip(online, model.q_net.parameters(), strict=True))
    for a, b in zip(before, model.q_net_target.parameters(), strict=True):
        th.testing.assert_close(a, b, rtol=0, atol=0)
    for bad in (-0.1, 1.5):
        with pytest.raises(ValueError, match=r"tau must be in \[0, 1\]"):
            cls("MultiInputPolicy", OracleHintBandit(**TOY), tau=bad, policy_kwargs=_policy_kwargs(cls))


@pytest.mark.parametrize("cls", [VLOGDQN, VLOGQRDQN], ids=lambda c: c.__name__)
def test_set_parameters_exact_match_refuses_a_missing_object(cls: type, tmp_path: Path) -> None:
    # SB3's test_set_parameters: the last object (here beta's optimizer) left out, with exact_match=True
    model = cls("MultiInputPolicy", OracleHintBandit(**TOY), policy_kwargs=_policy_kwargs(cls), seed=0)
    params = model.get_parameters()
    assert list(params)[-1] == "beta_coef.optimizer"
    missing = {k: v for k, v in list(params.items())[:-1]}
    with pytest.raises(ValueError, match="Names of parameters do not match"):
        model.set_parameters(missing, exact_match=True)
    model.set_parameters(missing, exact_match=False)
    # load() still lets beta change kind: fixed -> adaptive starts beta's optimizer afresh, and back
    fixed = cls("MultiInputPolicy", OracleHintBandit(**TOY), policy_kwargs=_policy_kwargs(cls), target_kl=None, seed=0)
    fixed.save(tmp_path / "fixed.zip")
    adaptive = cls.load(tmp_path / "fixed.zip", target_kl=0.1)
    assert adaptive.beta_coef.optimizer is not None and adaptive.beta == pytest.approx(fixed.beta)
    model.save(tmp_path / "adaptive.zip")
    assert cls.load(tmp_path / "adaptive.zip", target_kl=None).beta_coef.optimizer is None


def test_predict_with_gym_reset_tuple_gets_sb3_hint() -> None:
    env = OracleHintBandit(**TOY)
    model = VLOGDQN("MultiInputPolicy", env, policy_kwargs=dict(hidden_size=16))
    reset = env.reset(seed=0)
    for predict in (model.predict, model.policy.predict, model.q_net.predict):
        with pytest.raises(ValueError, match="mixing Gym API"):
            predict(reset)  # type: ignore[operator]


@pytest.mark.parametrize("cls", ALGOS, ids=lambda c: c.__name__)
def test_predict_refuses_a_non_finite_observation(cls: type) -> None:
    model = cls("MultiInputPolicy", OracleHintBandit(**TOY), policy_kwargs=_policy_kwargs(cls), seed=0)
    rng = np.random.default_rng(0)
    obs = {"observation": rng.normal(size=(3, 8)).astype(np.float32), "oracle": np.eye(4, dtype=np.float32)[:3]}
    model.predict(obs, deterministic=True)
    for bad in (np.nan, np.inf):
        broken = {**obs, "observation": obs["observation"].copy()}
        broken["observation"][1, 2] = bad
        for predict in (model.predict, model.policy.predict, model.q_net.predict):
            with pytest.raises(ValueError, match=r"NaN or infinite values in \['observation'\]"):
                predict(broken, deterministic=True)
    if cls is not OracleDQN:  # the oracle is not acted on: a NaN there changes nothing
        hidden = {**obs, "oracle": np.full((3, 4), np.nan, np.float32)}
        np.testing.assert_array_equal(model.predict(hidden, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


def test_log_sigma_is_bounded_and_unchanged_inside_the_bounds() -> None:
    head = GaussianLatentHead(3, 8, 4)
    small = th.randn(16, 3)
    raw = head.log_sigma(head.hidden(small)) - 1.0
    assert (raw > LOG_SIGMA_MIN).all() and (raw < LOG_SIGMA_MAX).all()
    th.testing.assert_close(head(small).log_std, raw)  # the paper's head at unit-scale inputs
    huge = head(small * 1e4).log_std
    assert (huge >= LOG_SIGMA_MIN).all() and (huge <= LOG_SIGMA_MAX).all()


class ScaledHint(gym.ObservationWrapper):
    """The bandit with its oracle hint scaled to 0..255 and left unnormalised."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        hint = env.observation_space["oracle"]
        self.observation_space = spaces.Dict(
            {"observation": env.observation_space["observation"], "oracle": spaces.Box(0.0, 255.0, hint.shape, np.float32)}
        )

    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {"observation": observation["observation"], "oracle": observation["oracle"] * 255.0}


def test_unnormalised_float_oracle_warns_and_trains_finitely() -> None:
    env = ScaledHint(OracleHintBandit(n_contexts=16, n_actions=4))
    with pytest.warns(UserWarning, match=r"\['oracle'\] have bounds beyond"):
        model = VLOGDQN(
            "MultiInputPolicy", env, learning_starts=100, train_freq=1, batch_size=32, learning_rate=1e-3,
            policy_kwargs=dict(hidden_size=32), seed=0,
        )  # fmt: skip
    model.learn(400)  # without the bound the KL is inf at the first step and training stops
    assert np.isfinite(model.last_train_stats["kl"]) and model.last_train_stats["loss"] < 1e6


@pytest.mark.parametrize("env_id", ["sb3_vlog/Maze-v0", "sb3_vlog/NoisyMinAtar-Breakout-v0", None])
def test_paper_envs_do_not_warn(env_id: str | None, recwarn: pytest.WarningsRecorder) -> None:
    if env_id is None:
        env: gym.Env = OracleHintBandit(**TOY)
    else:
        if "MinAtar" in env_id:
            pytest.importorskip("minatar")
        import sb3_vlog.envs  # noqa: F401

        env = gym.make(env_id)
    VLOGDQN("MultiInputPolicy", env, buffer_size=100, policy_kwargs=dict(hidden_size=16))
    assert not [w for w in recwarn if "bounds beyond" in str(w.message)]
