"""AsymmetricPPO and MaskableAsymmetricPPO: the actor never reads the oracle, the critic does; the SB3 API works."""

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.torch_layers import CombinedExtractor

from sb3_vlog import VLOGDQN
from sb3_vlog.common.torch_layers import MLPEncoder
from sb3_vlog.envs.point_mass import NoisyPointMassEnv
from sb3_vlog.envs.toy import MaskedHintEnv, OracleHintBandit
from sb3_vlog.experiments.algos import env_defaults, get_method, merge, method_names
from sb3_vlog.ppo import AsymmetricPPO, MaskableAsymmetricPPO

SMALL = dict(n_steps=32, batch_size=32, n_epochs=2, seed=0, device="cpu")
TOY = dict(n_contexts=8, n_actions=4)


def point_mass_obs(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "observation": rng.normal(size=(n, 2)).astype(np.float32),
        "oracle": rng.normal(size=(n, 4)).astype(np.float32),
    }


def test_actor_reads_executor_keys_and_critic_reads_all() -> None:
    model = AsymmetricPPO("MultiInputPolicy", NoisyPointMassEnv(), **SMALL)
    policy = model.policy
    assert list(policy.pi_features_extractor._observation_space.spaces) == ["observation"]
    assert list(policy.vf_features_extractor._observation_space.spaces) == ["observation", "oracle"]
    assert policy.pi_features_extractor is not policy.vf_features_extractor
    assert policy.mlp_extractor.policy_net[0].in_features == 2 and policy.mlp_extractor.value_net[0].in_features == 6

    obs = {k: th.as_tensor(v) for k, v in point_mass_obs(16).items()}
    obs["oracle"].requires_grad_(True)
    obs["observation"].requires_grad_(True)
    actions = th.as_tensor(np.random.default_rng(1).uniform(-1, 1, size=(16, 2)).astype(np.float32))
    values, log_prob, _ = policy.evaluate_actions(obs, actions)
    # the action distribution has no path from the oracle; the value has one
    (grad_exec, grad_oracle) = th.autograd.grad(log_prob.sum(), [obs["observation"], obs["oracle"]], allow_unused=True)
    assert grad_oracle is None and grad_exec is not None and grad_exec.abs().sum() > 0
    (value_grad,) = th.autograd.grad(values.sum(), [obs["oracle"]])
    assert value_grad.abs().sum() > 0


def test_action_does_not_depend_on_the_oracle() -> None:
    env = NoisyPointMassEnv()
    model = AsymmetricPPO("MultiInputPolicy", env, **SMALL).learn(64)
    obs = point_mass_obs(32)
    executor_only = {"observation": obs["observation"]}
    reference, _ = model.predict(executor_only, deterministic=True)
    assert reference.shape == (32, 2)
    for seed in range(3):
        other = dict(obs, oracle=np.random.default_rng(seed + 10).normal(scale=100.0, size=(32, 4)).astype(np.float32))
        np.testing.assert_array_equal(model.predict(other, deterministic=True)[0], reference)
        # the critic, on the other hand, sees the change
        tensors = {k: th.as_tensor(v) for k, v in other.items()}
        with th.no_grad():
            assert not th.allclose(
                model.policy.predict_values(tensors), model.policy.predict_values(model.policy.obs_to_tensor(obs)[0])
            )
    # stochastic actions from the same seed are the same with and without the oracle
    th.manual_seed(3)
    sampled_with, _ = model.predict(obs)
    th.manual_seed(3)
    sampled_without, _ = model.predict(executor_only)
    np.testing.assert_array_equal(sampled_with, sampled_without)
    # one observation (not vectorized)
    single, _ = model.predict({"observation": obs["observation"][0]}, deterministic=True)
    np.testing.assert_allclose(single, reference[0], rtol=1e-4, atol=1e-6)


def test_actor_latent_is_what_the_action_distribution_reads() -> None:
    model = AsymmetricPPO("MultiInputPolicy", NoisyPointMassEnv(), **SMALL)
    policy = model.policy
    obs = {k: th.as_tensor(v) for k, v in point_mass_obs(16).items()}
    with th.no_grad():
        latent = policy.actor_latent({"observation": obs["observation"]})  # no oracle needed
        assert latent.shape == (16, policy.mlp_extractor.latent_dim_pi)
        th.testing.assert_close(policy.actor_latent(obs), latent)
        # the mean action is the action net on that latent
        th.testing.assert_close(policy.get_distribution(obs).distribution.mean, policy.action_net(latent))


def test_predict_needs_a_dict_with_the_executor_keys() -> None:
    model = AsymmetricPPO("MultiInputPolicy", NoisyPointMassEnv(), **SMALL)
    with pytest.raises(ValueError, match="needs a Dict observation"):
        model.predict(np.zeros(2, np.float32))
    with pytest.raises(ValueError, match="'observation' is needed"):
        model.predict({"oracle": np.zeros(4, np.float32)})


class BoxEnv(gym.Env):
    def __init__(self, observation_space: spaces.Space) -> None:
        self.observation_space = observation_space
        self.action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, True, False, {}


BOX = spaces.Box(0, 1, (3,), np.float32)
BAD_SPACES = {
    "not a Dict": (BOX, {}),
    "no oracle key": (spaces.Dict({"observation": BOX}), {}),
    "only oracle keys": (spaces.Dict({"oracle": BOX}), {}),
    "custom oracle key missing": (spaces.Dict({"observation": BOX, "oracle": BOX}), {"oracle_keys": ("privileged",)}),
}


@pytest.mark.parametrize("case", sorted(BAD_SPACES))
def test_bad_spaces_get_vlogdqns_errors(case: str) -> None:
    space, kwargs = BAD_SPACES[case]
    with pytest.raises(ValueError) as vlog_error:
        VLOGDQN("MultiInputPolicy", BoxEnv(space), **kwargs)
    for cls in (AsymmetricPPO, MaskableAsymmetricPPO):
        with pytest.raises(ValueError) as error:
            cls("MultiInputPolicy", BoxEnv(space), **kwargs)
        assert str(error.value) == str(vlog_error.value).replace("VLOGDQN", cls.__name__)


def test_argument_errors() -> None:
    env = OracleHintBandit(**TOY)
    with pytest.raises(ValueError, match="disagree"):
        AsymmetricPPO("MultiInputPolicy", env, policy_kwargs=dict(oracle_keys=("other",)))
    with pytest.raises(ValueError, match="share_features_extractor=True is not possible"):
        AsymmetricPPO("MultiInputPolicy", env, policy_kwargs=dict(share_features_extractor=True))
    with pytest.raises(ValueError, match="hidden_size must be >= 1"):
        AsymmetricPPO("MultiInputPolicy", env, policy_kwargs=dict(hidden_size=0))


def test_architecture_arguments() -> None:
    env = OracleHintBandit(**TOY)
    default = AsymmetricPPO("MultiInputPolicy", env).policy
    assert default.net_arch == dict(pi=[64, 64], vf=[64, 64])  # SB3's
    assert isinstance(default.pi_features_extractor, CombinedExtractor)
    sized = AsymmetricPPO("MultiInputPolicy", env, policy_kwargs=dict(hidden_size=32)).policy
    assert sized.net_arch == dict(pi=[32, 32], vf=[32, 32])
    assert [m.out_features for m in sized.mlp_extractor.value_net if isinstance(m, th.nn.Linear)] == [32, 32]
    arch = AsymmetricPPO("MultiInputPolicy", env, policy_kwargs=dict(hidden_size=32, net_arch=dict(pi=[8], vf=[16, 4]))).policy
    assert arch.mlp_extractor.latent_dim_pi == 8 and arch.mlp_extractor.latent_dim_vf == 4
    critic = AsymmetricPPO(
        "MultiInputPolicy",
        env,
        policy_kwargs=dict(critic_features_extractor_class=MLPEncoder, critic_features_extractor_kwargs=dict(features_dim=16)),
    ).policy
    assert isinstance(critic.vf_features_extractor, MLPEncoder) and critic.vf_features_extractor.features_dim == 16
    assert isinstance(critic.pi_features_extractor, CombinedExtractor)
    assert critic.mlp_extractor.value_net[0].in_features == 16


def test_save_load_keeps_the_oracle_keys_and_the_actions(tmp_path: Path) -> None:
    base = NoisyPointMassEnv()
    space = spaces.Dict({"observation": base.observation_space["observation"], "privileged": base.observation_space["oracle"]})
    env = gym.wrappers.TransformObservation(
        base, lambda o: {"observation": o["observation"], "privileged": o["oracle"]}, space
    )
    model = AsymmetricPPO(
        "MultiInputPolicy",
        env,
        oracle_keys="privileged",
        policy_kwargs=dict(critic_features_extractor_class=MLPEncoder, critic_features_extractor_kwargs=dict(features_dim=8)),
        **SMALL,
    ).learn(64)
    obs = {"observation": point_mass_obs(8)["observation"]}
    before = model.predict(obs, deterministic=True)[0]
    model.save(tmp_path / "asym.zip")
    loaded = AsymmetricPPO.load(tmp_path / "asym.zip", device="cpu")
    assert loaded.oracle_keys == ("privileged",) and loaded.split.oracle_keys == ("privileged",)
    assert isinstance(loaded.policy.vf_features_extractor, MLPEncoder)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], before)
    for key, value in model.policy.state_dict().items():
        th.testing.assert_close(loaded.policy.state_dict()[key], value)
    loaded.set_env(env)
    loaded.learn(64, reset_num_timesteps=False)  # goes on training
    assert loaded.num_timesteps == 64 + 64


class CountSteps(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.calls = 0
        self.rollouts = 0

    def _on_step(self) -> bool:
        self.calls += 1
        return True

    def _on_rollout_end(self) -> None:
        self.rollouts += 1


def test_vec_envs_and_callbacks() -> None:
    vec_env = make_vec_env(NoisyPointMassEnv, n_envs=3, seed=0)
    callback = CountSteps()
    model = AsymmetricPPO("MultiInputPolicy", vec_env, n_steps=16, batch_size=24, n_epochs=1, seed=0, device="cpu")
    model.learn(96, callback=callback)
    assert model.num_timesteps == 96 and callback.calls == 32 and callback.rollouts == 2
    assert model.rollout_buffer.observations["oracle"].shape == (16 * 3, 4)  # the rollout keeps the oracle for the critic
    actions, _ = model.predict({"observation": vec_env.reset()["observation"]})
    assert actions.shape == (3, 2) and np.all(np.abs(actions) <= 1.0)


def test_masked_variant_acts_among_valid_actions_without_the_oracle() -> None:
    env = MaskedHintEnv(n_actions=6)  # raises on an invalid action, so training never sends one
    model = MaskableAsymmetricPPO("MultiInputPolicy", env, **SMALL).learn(128)
    policy = model.policy
    assert list(policy.pi_features_extractor._observation_space.spaces) == ["observation"]
    assert list(policy.vf_features_extractor._observation_space.spaces) == ["observation", "oracle"]
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        mask = env.action_masks()
        action, _ = model.predict({"observation": obs["observation"]}, action_masks=mask)
        assert mask[int(action)]
        flipped, _ = model.predict(dict(obs, oracle=1.0 - obs["oracle"]), action_masks=mask, deterministic=True)
        greedy, _ = model.predict({"observation": obs["observation"]}, action_masks=mask, deterministic=True)
        assert int(flipped) == int(greedy)
        obs, *_ = env.step(int(action))


def test_plain_variant_warns_on_a_masked_env() -> None:
    with pytest.warns(UserWarning, match="MaskableAsymmetricPPO"):
        AsymmetricPPO("MultiInputPolicy", MaskedHintEnv(), **SMALL)


def test_registered_methods_build_as_the_runner_builds_them() -> None:
    assert {"asym-ppo", "asym-ppo-masked"} <= set(method_names())
    spec = get_method("asym-ppo")
    assert spec.algo_class is AsymmetricPPO and not spec.replay_buffer and not spec.vlog
    assert get_method("asym-ppo-masked").algo_class is MaskableAsymmetricPPO
    assert get_method("vlog").replay_buffer
    import sb3_vlog.envs  # noqa: F401

    for env_id, algo in (("sb3_vlog/Maze-v0", "asym-ppo"), ("sb3_vlog/MaskedHint-v0", "asym-ppo-masked")):
        spec = get_method(algo)
        params = merge({"policy_kwargs": merge(env_defaults(env_id), spec.policy_kwargs)}, {"buffer_size": 500})
        env = gym.make(env_id)
        model = spec.algo_class("MultiInputPolicy", env, seed=0, tensorboard_log=None, verbose=0, device="cpu", **params)
        assert model.policy.net_arch == dict(pi=[256, 256], vf=[256, 256])  # hidden_size of the env defaults
        assert model.n_steps == 2048  # buffer_size is not the rollout's size
        if "Maze" in env_id:  # the paper's maze encoder on both sides
            assert isinstance(model.policy.pi_features_extractor, MLPEncoder)
            assert isinstance(model.policy.vf_features_extractor, MLPEncoder)
