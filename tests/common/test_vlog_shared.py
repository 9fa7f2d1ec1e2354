"""What VLOG adds is the same on every value method: one module, parametrized over VLOGDQN and VLOGQRDQN.

One training step pinned against a hand-written update whose only per-algorithm part is the value
loss and its target; the KL, the adaptive beta, fixed beta, save/load of beta, acting without the
oracle and action masks (the env's own ``action_masks()`` and sb3-contrib's ``ActionMasker`` with a callable).
"""

import copy
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from sb3_contrib.common.utils import quantile_huber_loss
from sb3_contrib.common.wrappers import ActionMasker
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import Logger
from torch.distributions import Normal, kl_divergence

import sb3_vlog.common.latent as latent_module
from sb3_vlog import VLOGDQN
from sb3_vlog.envs.toy import MaskedHintEnv, OracleHintBandit
from sb3_vlog.qrdqn import VLOGQRDQN

TOY = dict(n_contexts=8, n_actions=4)
ALGOS = {
    "vlog": (VLOGDQN, dict(hidden_size=16)),
    "vlog-qrdqn": (VLOGQRDQN, dict(hidden_size=16, n_quantiles=8)),
}


@pytest.fixture(params=list(ALGOS), ids=list(ALGOS))
def algo(request: pytest.FixtureRequest) -> tuple[type[VLOGDQN], dict[str, Any]]:
    return ALGOS[request.param]


def make(algo: tuple[type[VLOGDQN], dict[str, Any]], env: Any = None, **kwargs: Any) -> VLOGDQN:
    cls, policy_kwargs = algo
    kwargs.setdefault("learning_starts", 20)
    kwargs.setdefault("train_freq", 1)
    return cls("MultiInputPolicy", env or OracleHintBandit(**TOY), policy_kwargs=policy_kwargs, seed=0, **kwargs)


def fixed_batch(model: VLOGDQN, monkeypatch: pytest.MonkeyPatch, n: int = 32) -> Any:
    model.set_logger(Logger(folder=None, output_formats=[]))
    model.learn(60)
    data = model.replay_buffer.sample(n)
    monkeypatch.setattr(model.replay_buffer, "sample", lambda *args, **kwargs: data)
    return data


def dqn_value_loss(q: th.Tensor, next_online: th.Tensor, next_target: th.Tensor, data: Any, gamma: float) -> th.Tensor:
    """VLOGDQN (Eq. 2): a* = argmax Q_online(z'), y = r + (1 - d) gamma Q_target(z'_tar)[a*], mean 0.5 (Q(z)[a] - y)^2."""
    with th.no_grad():
        y = data.rewards + (1 - data.dones) * gamma * next_target.gather(1, next_online.argmax(1, keepdim=True))
    return (0.5 * (q.gather(1, data.actions.long()) - y) ** 2).mean()


def quantile_value_loss(q: th.Tensor, next_online: th.Tensor, next_target: th.Tensor, data: Any, gamma: float) -> th.Tensor:
    """VLOGQRDQN: a* = argmax of the mean over quantiles of theta_online(z'), sb3-contrib's quantile Huber loss."""
    rows = range(q.shape[0])
    with th.no_grad():
        a_star = next_online.mean(dim=1).argmax(dim=1)
        y = data.rewards + (1 - data.dones) * gamma * th.stack([next_target[i, :, a_star[i]] for i in rows])
    current = th.stack([q[i, :, int(data.actions[i])] for i in rows])
    return quantile_huber_loss(current, y, sum_over_quantiles=True)


VALUE_LOSSES = {VLOGDQN: dqn_value_loss, VLOGQRDQN: quantile_value_loss}


@pytest.mark.parametrize("prior_kl_scale", ["unit", "beta"])
def test_train_step_matches_the_update_rule(algo, prior_kl_scale: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """
    One gradient step equals a hand-written Eq. 2 / Eq. 3 step (fixed noise, fixed batch); only the
    value loss differs. ``"beta"``: loss ``L_Q + beta * KL(q || p)``; ``"unit"``: the gradient of
    ``L_Q + beta * KL(q || sg p) + KL(sg q || p)``, the logged loss still ``L_Q + beta * KL``.
    """
    model = make(algo, batch_size=8, gamma=0.9, learning_rate=1e-3, beta_init=0.1, prior_kl_scale=prior_kl_scale)
    data = fixed_batch(model, monkeypatch, n=8)
    data = data._replace(dones=th.tensor([[0.0], [1.0]] * 4))  # exercise the bootstrap
    monkeypatch.setattr(model.replay_buffer, "sample", lambda *args, **kwargs: data)
    monkeypatch.setattr(latent_module.th, "randn_like", lambda t: th.full_like(t, 0.5))
    net, target_net = copy.deepcopy(model.q_net), copy.deepcopy(model.q_net_target)
    log_beta = model.beta_coef.log_beta.detach().clone()

    def z(dist: Any) -> th.Tensor:  # mean + sigma * eps with eps = 0.5
        return dist.mean + dist.log_std.exp() * 0.5

    with th.no_grad():
        next_online = net.decoder(z(net.posterior(data.next_observations)))
        next_target = target_net.decoder(z(target_net.posterior(data.next_observations)))
    post, prior = net.posterior(data.observations), net.prior(data.observations)
    q_loss = VALUE_LOSSES[type(model)](net.decoder(z(post)), next_online, next_target, data, 0.9)

    def kl_of(q: Any, p: Any) -> th.Tensor:
        return kl_divergence(Normal(q.mean, q.log_std.exp()), Normal(p.mean, p.log_std.exp())).sum(-1).mean()

    def sg(dist: Any) -> Any:
        return type(dist)(dist.mean.detach(), dist.log_std.detach())

    kl = kl_of(post, prior)
    if prior_kl_scale == "beta":
        loss = q_loss + log_beta.exp() * kl
    else:
        loss = q_loss + log_beta.exp() * kl_of(post, sg(prior)) + kl_of(sg(post), prior)
    reference = th.optim.Adam(net.parameters(), lr=1e-3)
    reference.load_state_dict(copy.deepcopy(model.policy.optimizer.state_dict()))
    reference.zero_grad()
    loss.backward()
    reference.step()

    model.train(gradient_steps=1, batch_size=8)
    logged = model.logger.name_to_value
    paper_loss = q_loss + log_beta.exp() * kl  # the value logged under both settings
    for name, value in {"q_loss": q_loss, "kl": kl, "loss": paper_loss, "beta": log_beta.exp()}.items():
        assert logged[f"train/{name}"] == pytest.approx(value.item(), rel=1e-5), name
    for p_model, p_ref in zip(model.q_net.parameters(), net.parameters(), strict=True):
        th.testing.assert_close(p_model, p_ref, rtol=1e-5, atol=1e-6)
    for p_model, p_ref in zip(model.q_net_target.parameters(), target_net.parameters(), strict=True):
        th.testing.assert_close(p_model, p_ref)  # a gradient step leaves the target network alone
    moved = model.beta_coef.log_beta.item() - log_beta.item()  # Eq. 3: against the sign of log10 KL - log10 50
    assert np.sign(moved) == np.sign(np.log10(kl.item()) - np.log10(50.0))


def test_kl_is_torch_kl_summed_over_dims(algo, monkeypatch: pytest.MonkeyPatch) -> None:
    model = make(algo)
    data = fixed_batch(model, monkeypatch)
    with th.no_grad():
        post, prior = model.q_net.posterior(data.observations), model.q_net.prior(data.observations)
        q, p = Normal(post.mean, post.log_std.exp()), Normal(prior.mean, prior.log_std.exp())
        reference = kl_divergence(q, p).sum(-1).mean()
        th.testing.assert_close(model.kl_term(post, prior, model.beta_coef.value)[1], reference)
    model.train(gradient_steps=1, batch_size=32)  # logs the KL of the batch before the step
    assert model.logger.name_to_value["train/kl"] == pytest.approx(reference.item(), rel=1e-5)


@pytest.mark.parametrize("target_kl", [1e-4, 1e6], ids=["kl_above_target", "kl_below_target"])
def test_beta_takes_one_adam_step_against_the_kl_gap(algo, target_kl: float, monkeypatch: pytest.MonkeyPatch) -> None:
    """Eq. 3: the first Adam step of log_beta has size lr, upwards when KL > target, downwards when below."""
    model = make(algo, target_kl=target_kl, learning_rate=1e-3)
    fixed_batch(model, monkeypatch)
    model.beta_coef.optimizer = th.optim.Adam([model.beta_coef.log_beta], lr=1e-3)  # a fresh Adam: its first step is lr
    before = model.beta_coef.log_beta.item()
    model.train(gradient_steps=1, batch_size=32)
    kl = model.logger.name_to_value["train/kl"]
    direction = 1.0 if kl > target_kl else -1.0
    assert direction == (1.0 if target_kl < 1 else -1.0)  # the two cases really are above / below
    assert model.beta_coef.log_beta.item() - before == pytest.approx(direction * 1e-3, rel=1e-3)
    # and over a run it keeps going the same way
    model.learn(200, reset_num_timesteps=False)
    assert (model.beta > 1e-5) == (target_kl < 1)


def test_fixed_beta_stays(algo) -> None:
    model = make(algo, target_kl=None, beta_init=0.5)
    model.learn(150)
    assert model.beta == pytest.approx(0.5)
    assert model.beta_coef.optimizer is None and not model.beta_coef.log_beta.requires_grad


def test_save_load_restores_beta_and_keeps_adapting(algo, tmp_path: Path) -> None:
    model = make(algo, learning_rate=1e-2)
    model.learn(300)
    beta = model.beta
    assert beta != pytest.approx(1e-5)
    obs = {"observation": np.random.default_rng(0).normal(size=(64, 8)).astype(np.float32)}
    before, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "model.zip")
    cls = type(model)
    loaded = cls.load(tmp_path / "model.zip", env=OracleHintBandit(**TOY))
    assert type(loaded) is cls and type(loaded.policy) is type(model.policy)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], before)
    assert loaded.beta == pytest.approx(beta, rel=1e-7)
    s1, s2 = model.beta_coef.optimizer.state_dict()["state"], loaded.beta_coef.optimizer.state_dict()["state"]
    assert s1.keys() == s2.keys() and len(s1) == 1
    th.testing.assert_close(s1[0]["exp_avg"], s2[0]["exp_avg"])
    th.testing.assert_close(s1[0]["exp_avg_sq"], s2[0]["exp_avg_sq"])
    for a, b in zip(model.q_net_target.parameters(), loaded.q_net_target.parameters(), strict=True):
        th.testing.assert_close(a, b)
    loaded.learn(200, reset_num_timesteps=False)
    assert loaded.beta != pytest.approx(beta, rel=1e-6)
    # deployment: no env, executor-only observations
    deployed = cls.load(tmp_path / "model.zip")
    np.testing.assert_array_equal(deployed.predict(obs, deterministic=True)[0], before)


def test_predictions_do_not_depend_on_the_oracle(algo) -> None:
    model = make(algo)
    model.learn(200)
    rng = np.random.default_rng(0)
    executor = rng.normal(size=(32, 8)).astype(np.float32)
    base, _ = model.predict({"observation": executor}, deterministic=True)
    for _ in range(3):
        oracle = rng.normal(size=(32, 4)).astype(np.float32) * 100
        np.testing.assert_array_equal(model.predict({"observation": executor, "oracle": oracle}, deterministic=True)[0], base)
    th.manual_seed(3)
    a, _ = model.policy.predict({"observation": executor, "oracle": np.ones((32, 4), np.float32)})
    th.manual_seed(3)
    b, _ = model.policy.predict({"observation": executor})
    np.testing.assert_array_equal(a, b)


def test_masks_are_honoured(algo) -> None:
    """MaskedHintEnv raises on an invalid action: random, epsilon and greedy actions over 1,000 steps, 2 envs."""
    env = make_vec_env(MaskedHintEnv, n_envs=2, seed=0)
    model = make(algo, env=env, learning_starts=300, exploration_initial_eps=0.5, exploration_final_eps=0.5)
    assert model.use_action_masks
    model.learn(1_000)
    data = model.replay_buffer.sample(256)
    th.testing.assert_close(data.next_action_masks, data.next_observations["observation"] > 0.5)
    single = MaskedHintEnv()
    obs, _ = single.reset(seed=1)
    for _ in range(200):
        action, _ = model.predict(obs, deterministic=True, action_masks=single.action_masks())
        obs, *_ = single.step(int(action))


class ForbidActions(gym.Wrapper):
    """Raises on the actions the mask callable forbids, so a run that completes never took one."""

    def __init__(self, env: gym.Env, allowed: np.ndarray) -> None:
        super().__init__(env)
        self.allowed = allowed

    def step(self, action: Any) -> Any:
        if not self.allowed[int(action)]:
            raise ValueError(f"forbidden action {int(action)}")
        return self.env.step(action)


def test_sb3_contrib_action_masker_with_a_callable(algo) -> None:
    """sb3-contrib's ActionMasker(env, callable) is how an env without action_masks() gets masks."""
    allowed = np.array([False, True, False, True])

    def make_env() -> gym.Env:
        return ActionMasker(ForbidActions(OracleHintBandit(**TOY), allowed), lambda env: allowed.copy())

    env = make_vec_env(make_env, n_envs=2, seed=0)
    model = make(algo, env=env, learning_starts=100, exploration_initial_eps=0.5, exploration_final_eps=0.5)
    assert model.use_action_masks
    model.learn(400)
    # greedy acting with the callable's mask
    obs = {"observation": np.random.default_rng(1).normal(size=(64, 8)).astype(np.float32)}
    masked, _ = model.predict(obs, deterministic=True, action_masks=np.tile(allowed, (64, 1)))
    assert allowed[masked].all()
