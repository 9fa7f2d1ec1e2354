"""VLOGDQN: construction, acting without the oracle, the training step, masks, VecEnvs and callbacks."""

import copy
from pathlib import Path

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_vlog import VLOGDQN
from sb3_vlog.common.td import double_dqn_target
from sb3_vlog.envs.toy import MaskedHintEnv, OracleHintBandit

SMALL = dict(hidden_size=16)
TOY = dict(n_contexts=8, n_actions=4)


def toy_env() -> OracleHintBandit:
    return OracleHintBandit(**TOY)


def small_model(env=None, **kwargs) -> VLOGDQN:
    kwargs.setdefault("learning_starts", 20)
    kwargs.setdefault("policy_kwargs", SMALL)
    return VLOGDQN("MultiInputPolicy", env or toy_env(), seed=0, **kwargs)


def test_architecture_follows_the_paper() -> None:
    model = VLOGDQN("MultiInputPolicy", toy_env())
    net = model.q_net
    assert net.prior_head.mu.out_features == 128  # d_z = hidden / 2 with hidden 256
    assert net.posterior_head.mu.out_features == 128
    assert net.prior_keys == ("observation",) and net.posterior_keys == ("observation", "oracle")
    assert [m.out_features for m in net.decoder.body if isinstance(m, th.nn.Linear)] == [256, 256]
    assert net.decoder.advantage.out_features == 4 and net.decoder.value.out_features == 1
    # online and target are separate copies with equal weights
    assert net is not model.q_net_target
    for p, q in zip(net.parameters(), model.q_net_target.parameters(), strict=True):
        assert p.data_ptr() != q.data_ptr()
        th.testing.assert_close(p, q)
    # paper defaults
    assert (model.learning_rate, model.batch_size, model.gamma, model.learning_starts) == (1e-4, 128, 0.995, 50_000)
    assert (model.target_update_interval, model.exploration_initial_eps, model.exploration_final_eps) == (4000, 0.1, 0.1)
    assert model.beta == pytest.approx(1e-5) and model.target_kl == 50.0 and model.max_grad_norm is None


def test_no_oracle_ablation_reads_only_executor_keys() -> None:
    model = small_model(policy_kwargs=dict(hidden_size=16, posterior_input="executor"))
    assert model.q_net.posterior_keys == ("observation",)
    obs = {"observation": th.randn(4, 8)}  # no oracle key at all: a KeyError would mean it is read
    model.q_net.posterior(obs)
    model.q_net.prior(obs)


def test_bad_policy_arguments() -> None:
    with pytest.raises(ValueError, match="posterior_input"):
        small_model(policy_kwargs=dict(posterior_input="both"))
    with pytest.raises(ValueError, match="deterministic_latent"):
        small_model(policy_kwargs=dict(deterministic_latent="mode"))
    with pytest.raises(ValueError, match="disagree"):
        small_model(oracle_keys="oracle", policy_kwargs=dict(oracle_keys=("observation",)))


def test_predictions_do_not_depend_on_the_oracle() -> None:
    model = small_model()
    model.learn(200)
    rng = np.random.default_rng(0)
    executor = rng.normal(size=(32, 8)).astype(np.float32)
    base, _ = model.predict({"observation": executor}, deterministic=True)
    for _ in range(3):
        oracle = rng.normal(size=(32, 4)).astype(np.float32) * 100
        with_oracle, _ = model.predict({"observation": executor, "oracle": oracle}, deterministic=True)
        np.testing.assert_array_equal(with_oracle, base)
    # stochastic acting too: same seed, any oracle -> same actions
    th.manual_seed(3)
    a, _ = model.policy.predict({"observation": executor, "oracle": np.ones((32, 4), np.float32)})
    th.manual_seed(3)
    b, _ = model.policy.predict({"observation": executor})
    np.testing.assert_array_equal(a, b)
    # single observation
    single, _ = model.predict({"observation": executor[0]}, deterministic=True)
    assert single.shape == () and single == base[0]


def test_deterministic_latent_option() -> None:
    obs = {"observation": th.randn(64, 8)}
    mean_model = small_model()
    q1 = mean_model.q_net.acting_q_values(obs, deterministic=True)
    q2 = mean_model.q_net.acting_q_values(obs, deterministic=True)
    th.testing.assert_close(q1, q2)  # "mean" (default): the prior mean, reproducible
    th.testing.assert_close(q1, mean_model.q_net.decoder(mean_model.q_net.prior(obs).mean))
    assert not th.allclose(mean_model.q_net.acting_q_values(obs, deterministic=False), q1)  # not deterministic: a sample
    sample_model = small_model(policy_kwargs=dict(hidden_size=16, deterministic_latent="sample"))
    s1 = sample_model.q_net.acting_q_values(obs, deterministic=True)
    s2 = sample_model.q_net.acting_q_values(obs, deterministic=True)
    assert not th.allclose(s1, s2)  # "sample": z ~ p(z|x) even when deterministic, as the authors evaluate


def test_q_loss_sends_no_gradient_into_the_prior() -> None:
    model = small_model()
    obs = {"observation": th.randn(16, 8), "oracle": th.randn(16, 4)}
    model.q_net.zero_grad()
    q = model.q_net.decoder(model.q_net.posterior(obs).rsample())
    (q**2).mean().backward()
    prior_params = [*model.q_net.prior_encoder.parameters(), *model.q_net.prior_head.parameters()]
    assert all(p.grad is None or p.grad.abs().sum() == 0 for p in prior_params)
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in model.q_net.posterior_head.parameters())
    # ...while the KL term reaches both sides
    model.q_net.zero_grad()
    model.kl_term(model.q_net.posterior(obs), model.q_net.prior(obs), model.beta_coef.value)[0].backward()
    assert all(p.grad is not None for p in model.q_net.prior_head.parameters())
    assert all(p.grad is not None for p in model.q_net.posterior_head.parameters())


def test_target_network_is_hard_copied_every_interval() -> None:
    model = small_model(target_update_interval=50, learning_starts=10, train_freq=1)
    model.learn(49)
    online_49 = copy.deepcopy(model.q_net.state_dict())
    target_49 = copy.deepcopy(model.q_net_target.state_dict())
    assert any(not th.equal(online_49[k], target_49[k]) for k in online_49)
    # the 50th env step copies the online weights (then that step's gradient step changes the online ones)
    model.learn(1, reset_num_timesteps=False)
    target_50 = model.q_net_target.state_dict()
    for key, value in online_49.items():
        th.testing.assert_close(target_50[key], value)


def test_double_dqn_target_respects_masks() -> None:
    q_online = th.tensor([[0.0, 10.0, 1.0], [5.0, 0.0, 0.0]])
    q_target = th.tensor([[3.0, 100.0, 2.0], [7.0, 1.0, 4.0]])
    masks = th.tensor([[True, False, True], [False, True, True]])
    y = double_dqn_target(q_online, q_target, th.ones(2, 1), th.zeros(2, 1), 0.5, masks)
    # row 0: valid {0, 2}, argmax online -> 2, target 2.0; row 1: valid {1, 2}, online tie -> 1, target 1.0
    th.testing.assert_close(y, th.tensor([[1.0 + 0.5 * 2.0], [1.0 + 0.5 * 1.0]]))
    y_unmasked = double_dqn_target(q_online, q_target, th.ones(2, 1), th.tensor([[0.0], [1.0]]), 0.5)
    th.testing.assert_close(y_unmasked, th.tensor([[1.0 + 0.5 * 100.0], [1.0]]))


def test_masks_are_honoured_including_epsilon_steps() -> None:
    """MaskedHintEnv raises on an invalid action: 1,500 steps with random, epsilon and greedy actions."""
    env = make_vec_env(MaskedHintEnv, n_envs=2, seed=0)
    model = VLOGDQN(
        "MultiInputPolicy",
        env,
        learning_starts=300,
        train_freq=1,
        exploration_initial_eps=0.5,
        exploration_final_eps=0.5,
        policy_kwargs=SMALL,
        seed=0,
    )
    assert model.use_action_masks
    model.learn(1_500)
    # the buffer kept the next state's mask of every transition (truncations: the final state's, from info)
    data = model.replay_buffer.sample(512)
    assert data.next_action_masks is not None
    th.testing.assert_close(data.next_action_masks, data.next_observations["observation"] > 0.5)
    # and predict honours masks for single and batched observations
    single_env = MaskedHintEnv()
    obs, _ = single_env.reset(seed=1)
    for _ in range(300):
        action, _ = model.predict(obs, action_masks=single_env.action_masks())
        obs, *_ = single_env.step(int(action))


def test_predict_rejects_bad_masks() -> None:
    model = small_model(env=MaskedHintEnv())
    obs = {"observation": np.ones(5, np.float32)}
    with pytest.raises(ValueError, match="allow no action"):
        model.predict(obs, action_masks=np.zeros(5, bool))
    with pytest.raises(ValueError, match=r"expected \(1, 5\)"):
        model.predict(obs, action_masks=np.ones(4, bool))


def test_vecenv_callbacks_tensorboard_progress_bar(tmp_path: Path) -> None:
    env = make_vec_env(OracleHintBandit, n_envs=3, seed=0, env_kwargs=TOY)
    eval_env = make_vec_env(OracleHintBandit, n_envs=1, seed=1, env_kwargs=TOY)
    callback = EvalCallback(eval_env, eval_freq=100, n_eval_episodes=5, log_path=str(tmp_path / "eval"))
    model = small_model(env=env, tensorboard_log=str(tmp_path / "tb"))
    model.learn(600, callback=callback, progress_bar=True)
    assert (tmp_path / "eval" / "evaluations.npz").exists()
    assert list((tmp_path / "tb").glob("VLOGDQN_1/events.out.tfevents.*"))
    mean, _ = evaluate_policy(model, eval_env, n_eval_episodes=5)
    assert np.isfinite(mean)


def test_predict_accepts_executor_only_observations() -> None:
    """A deployment env that only returns the executor key: predict needs nothing else."""
    model = small_model()
    env = toy_env()
    obs, _ = env.reset(seed=0)
    executor_only = {"observation": obs["observation"]}
    action, _ = model.predict(executor_only, deterministic=True)
    assert 0 <= int(action) < 4


@pytest.mark.skipif(not th.cuda.is_available(), reason="no CUDA device on this machine")
def test_runs_on_cuda() -> None:
    model = small_model(device="cuda")
    model.learn(100)
    assert next(model.q_net.parameters()).is_cuda
