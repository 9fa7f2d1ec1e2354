"""The speed-ups of the hot path give what SB3's general code gives: acting tensors, modes, the optimizer."""

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy

from sb3_vlog import VLOGDQN, BaselineDQN, MahjongCNN, MinAtarCNN
from sb3_vlog.common.latent import AdaptiveBeta
from sb3_vlog.envs.toy import OracleHintBandit


def toy_model(cls=VLOGDQN) -> VLOGDQN:
    return cls(
        "MultiInputPolicy",
        OracleHintBandit(n_contexts=8, n_actions=4),
        learning_starts=20,
        seed=0,
        policy_kwargs=dict(hidden_size=16),
    )


def test_obs_to_tensor_matches_sb3() -> None:
    policy = toy_model().policy
    space = policy.observation_space
    assert isinstance(space, spaces.Dict)
    single = {k: sub.sample() for k, sub in space.spaces.items()}
    batch = {k: np.stack([sub.sample() for _ in range(3)]) for k, sub in space.spaces.items()}
    for obs in (single, batch, {"observation": single["observation"]}):
        ours, ours_vec = policy.obs_to_tensor(obs)
        ref, ref_vec = BasePolicy.obs_to_tensor(policy, obs)
        assert ours_vec == ref_vec
        assert isinstance(ours, dict) and isinstance(ref, dict) and ours.keys() == ref.keys()
        for key in ref:
            assert ours[key].dtype == ref[key].dtype and ours[key].shape == ref[key].shape
            th.testing.assert_close(ours[key], ref[key])
    # a wrong shape still gets SB3's explanation
    with pytest.raises(ValueError, match="observation"):
        policy.obs_to_tensor({"observation": np.zeros((2, 3, 5), dtype=np.float32)})


def test_predict_leaves_the_observation_unchanged() -> None:
    model = toy_model()
    obs = {k: np.array(v) for k, v in model.observation_space.sample().items()}
    before = {k: v.copy() for k, v in obs.items()}
    model.predict(obs, deterministic=True)
    for key, value in before.items():
        np.testing.assert_array_equal(obs[key], value)


@pytest.mark.parametrize("cls", [VLOGDQN, BaselineDQN])
def test_training_mode_follows_predict_and_train(cls) -> None:
    model = toy_model(cls)
    model.learn(40)
    policy = model.policy
    model.predict(model.observation_space.sample(), deterministic=True)
    assert not policy.training and not policy.q_net.training
    assert all(not m.training for m in policy.q_net.modules())
    model.train(gradient_steps=1, batch_size=8)
    assert policy.training and all(m.training for m in policy.q_net.modules())
    assert all(not m.training for m in policy.q_net_target.modules())
    model.predict(model.observation_space.sample(), deterministic=True)
    assert all(not m.training for m in policy.q_net.modules())


def test_adam_is_fused_unless_the_kwargs_choose() -> None:
    assert toy_model().policy.optimizer.param_groups[0]["fused"]
    model = VLOGDQN(
        "MultiInputPolicy",
        OracleHintBandit(n_contexts=8, n_actions=4),
        policy_kwargs=dict(hidden_size=16, optimizer_kwargs=dict(foreach=True)),
    )
    group = model.policy.optimizer.param_groups[0]
    assert group["foreach"] and not group["fused"]
    assert model.policy.optimizer_kwargs == dict(foreach=True)  # what is saved is what the user gave


@pytest.mark.parametrize("batch", [1, 32])
def test_minatar_cnn_equals_its_layers(batch: int) -> None:
    space = spaces.Dict({"a": spaces.Box(0, 2, (4, 10, 10), np.uint8), "b": spaces.Box(0, 1, (4, 10, 10), bool)})
    cnn = MinAtarCNN(space)
    assert cnn._last_is_linear
    obs = {"a": th.randint(0, 3, (batch, 4, 10, 10)).float(), "b": th.randint(0, 2, (batch, 4, 10, 10)).float()}
    fast = cnn(obs)
    fast.pow(2).sum().backward()
    fast_grads = [p.grad.clone() for p in cnn.parameters()]
    cnn.zero_grad()
    ref = cnn.cnn(th.cat([obs["a"], obs["b"]], dim=1))  # the plain Sequential of the paper's layers
    ref.pow(2).sum().backward()
    th.testing.assert_close(fast, ref, rtol=1e-5, atol=1e-6)
    for p, g in zip(cnn.parameters(), fast_grads, strict=True):
        th.testing.assert_close(g, p.grad, rtol=1e-4, atol=1e-5)


def test_minatar_cnn_other_frame_sizes_use_the_layers() -> None:
    cnn = MinAtarCNN(spaces.Box(0, 1, (3, 12, 12), np.float32))
    assert not cnn._last_is_linear and cnn.features_dim == 256 * 2 * 2
    x = th.rand(5, 3, 12, 12)
    th.testing.assert_close(cnn(x), cnn.cnn(x))


@pytest.mark.parametrize("kl", [500.0, 5.0, 0.0])
def test_beta_update_is_the_autograd_step_on_its_loss(kl: float) -> None:
    fast, ref = AdaptiveBeta(1e-3, 50.0, learning_rate=1e-2), AdaptiveBeta(1e-3, 50.0, learning_rate=1e-2)
    assert fast.optimizer is not None and ref.optimizer is not None
    for _ in range(3):
        fast.update(th.tensor(kl))
        ref.optimizer.zero_grad()
        ref.loss(th.tensor(kl)).backward()
        ref.optimizer.step()
        assert fast.log_beta.item() == pytest.approx(ref.log_beta.item(), abs=1e-7)
        assert fast.log_beta.grad is not None and ref.log_beta.grad is not None
        assert fast.log_beta.grad.item() == pytest.approx(ref.log_beta.grad.item(), abs=1e-7)


def test_fused_adam_only_where_the_installed_torch_has_it(monkeypatch) -> None:
    from sb3_vlog import VLOGDQN
    from sb3_vlog.common import policies
    from sb3_vlog.envs.toy import OracleHintBandit

    monkeypatch.setattr(policies, "_FUSED_ADAM", {"cpu": False})  # as on torch < 2.4, which has no fused CPU Adam
    plain = VLOGDQN("MultiInputPolicy", OracleHintBandit(), policy_kwargs=dict(hidden_size=8), device="cpu")
    assert not plain.policy.optimizer.defaults["fused"]
    monkeypatch.setattr(policies, "_FUSED_ADAM", {})
    fused = VLOGDQN("MultiInputPolicy", OracleHintBandit(), policy_kwargs=dict(hidden_size=8), device="cpu")
    assert fused.policy.optimizer.defaults["fused"] == policies.fused_adam_supported("cpu")


@pytest.mark.parametrize("batch", [1, 16])
@pytest.mark.parametrize("dict_space", [True, False])
def test_mahjong_cnn_equals_its_layers(batch: int, dict_space: bool) -> None:
    if dict_space:
        space = spaces.Dict({"a": spaces.Box(0, 1, (93, 34), bool), "b": spaces.Box(0, 1, (18, 34), bool)})
        obs = {"a": th.randint(0, 2, (batch, 93, 34)).float(), "b": th.randint(0, 2, (batch, 18, 34)).float()}
        joined = th.cat([obs["a"], obs["b"]], dim=1)
    else:
        space = spaces.Box(0, 1, (93, 34), np.float32)
        obs = joined = th.rand(batch, 93, 34)
    cnn = MahjongCNN(space)
    fast = cnn(obs)
    fast.pow(2).sum().backward()
    fast_grads = [p.grad.clone() for p in cnn.parameters()]
    cnn.zero_grad()
    ref = cnn.cnn(joined)  # the plain Sequential of the paper's layers
    ref.pow(2).sum().backward()
    assert fast.shape == ref.shape == (batch, cnn.features_dim)
    th.testing.assert_close(fast, ref, rtol=1e-5, atol=1e-6)
    for p, g in zip(cnn.parameters(), fast_grads, strict=True):
        th.testing.assert_close(g, p.grad, rtol=1e-4, atol=1e-5)
