"""VLOGQRDQN: the quantile decoder, the quantile target, acting, the runner, CLI and plots.

Its pinned training step is in tests/common/test_vlog_shared.py, beside VLOGDQN's.
"""

import json
from pathlib import Path

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env

from sb3_vlog.commands import main
from sb3_vlog.envs import HINT_BANDIT_ID, MASKED_HINT_ID, MAZE_ID
from sb3_vlog.envs.toy import MaskedHintEnv, OracleHintBandit
from sb3_vlog.experiments.algos import get_method, method_names
from sb3_vlog.experiments.runner import run_experiment
from sb3_vlog.qrdqn import VLOGQRDQN, quantile_double_dqn_target

TOY = dict(n_contexts=8, n_actions=4)


def small_model(env=None, n_quantiles: int = 8, **kwargs) -> VLOGQRDQN:
    kwargs.setdefault("learning_starts", 20)
    policy_kwargs = dict(hidden_size=16, n_quantiles=n_quantiles)
    return VLOGQRDQN("MultiInputPolicy", env or OracleHintBandit(**TOY), policy_kwargs=policy_kwargs, seed=0, **kwargs)


def test_architecture_and_defaults() -> None:
    model = VLOGQRDQN("MultiInputPolicy", OracleHintBandit(**TOY))
    assert model.n_quantiles == 200  # sb3-contrib's default
    net = model.q_net
    assert net.prior_head.mu.out_features == 128 and net.posterior_keys == ("observation", "oracle")
    assert [m.out_features for m in net.decoder.body if isinstance(m, th.nn.Linear)] == [256, 256]
    assert net.decoder.value.out_features == 200 and net.decoder.advantage.out_features == 200 * 4
    quantiles = net.decoder(th.randn(5, 128))
    assert quantiles.shape == (5, 200, 4)
    # dueling per quantile: the mean over actions of quantile i is V_i
    with th.no_grad():
        z = th.randn(5, 128)
        th.testing.assert_close(net.decoder(z).mean(dim=2), net.decoder.value(net.decoder.body(z)))
    assert (model.learning_rate, model.batch_size, model.gamma, model.target_update_interval) == (1e-4, 128, 0.995, 4000)
    assert model.beta == pytest.approx(1e-5) and model.target_kl == 50.0
    with pytest.raises(ValueError, match="n_quantiles"):
        small_model(n_quantiles=0)


def test_registered_as_a_method() -> None:
    assert "vlog-qrdqn" in method_names()
    spec = get_method("vlog-qrdqn")
    assert spec.algo_class is VLOGQRDQN and spec.vlog


def test_quantile_target_is_double_dqn_on_the_mean_and_masked() -> None:
    # 2 samples, 3 quantiles, 3 actions
    online = th.tensor(
        [
            [[0.0, 10.0, 1.0], [0.0, 10.0, 1.0], [0.0, 10.0, 1.0]],  # mean argmax 1 (invalid) -> 2 among {0, 2}
            [[9.0, 0.0, 0.0], [-9.0, 0.0, 3.0], [3.0, 0.0, 0.0]],  # means [1, 0, 1]: argmax 0 unmasked, 2 masked
        ]
    )
    target = th.arange(18, dtype=th.float32).view(2, 3, 3)
    masks = th.tensor([[True, False, True], [False, True, True]])
    y = quantile_double_dqn_target(online, target, th.ones(2, 1), th.tensor([[0.0], [1.0]]), 0.5, masks)
    th.testing.assert_close(y, th.tensor([[1.0 + 0.5 * 2.0, 1.0 + 0.5 * 5.0, 1.0 + 0.5 * 8.0], [1.0, 1.0, 1.0]]))
    y = quantile_double_dqn_target(online, target, th.zeros(2, 1), th.zeros(2, 1), 1.0)
    th.testing.assert_close(y, th.tensor([[1.0, 4.0, 7.0], [9.0, 12.0, 15.0]]))  # a* = 1 and 0, from the online mean


def test_acting_is_the_argmax_of_the_mean_over_quantiles() -> None:
    model = small_model()
    model.learn(100)
    obs = {"observation": th.randn(64, 8)}
    with th.no_grad():
        q = model.q_net.decoder(model.q_net.prior(obs).mean).mean(dim=1)
    th.testing.assert_close(model.q_net.acting_q_values(obs, deterministic=True), q)
    actions, _ = model.predict({"observation": obs["observation"].numpy()}, deterministic=True)
    np.testing.assert_array_equal(actions, q.argmax(1).numpy())
    masks = np.zeros((64, 4), bool)
    masks[:, 0] = masks[np.arange(64), np.argsort(q.numpy(), 1)[:, 1]] = True  # action 0 and the second-worst
    masked, _ = model.predict({"observation": obs["observation"].numpy()}, deterministic=True, action_masks=masks)
    np.testing.assert_array_equal(masked, np.where(masks, q.numpy(), -np.inf).argmax(1))


def test_vecenv_tensorboard_progress_bar(tmp_path: Path) -> None:
    env = make_vec_env(OracleHintBandit, n_envs=3, seed=0, env_kwargs=TOY)
    model = small_model(env=env, tensorboard_log=str(tmp_path / "tb"))
    model.learn(300, progress_bar=True)
    assert list((tmp_path / "tb").glob("VLOGQRDQN_1/events.out.tfevents.*"))
    assert np.isfinite(model.last_train_stats["q_loss"])


def test_runner_cli_and_plots(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    hp = {"learning_starts": 50, "train_freq": 1, "policy_kwargs": {"hidden_size": 16, "n_quantiles": 8}}
    bandit = tmp_path / "bandit"
    result = run_experiment(HINT_BANDIT_ID, "vlog-qrdqn", steps=300, out_dir=bandit, hyperparams=hp, eval_freq=100)
    assert len(result.timesteps) == 3 and result.final_beta is not None and result.final_kl is not None
    assert json.loads((tmp_path / "bandit" / "result.json").read_text())["algo"] == "vlog-qrdqn"
    loaded = VLOGQRDQN.load(tmp_path / "bandit" / "model.zip")
    assert loaded.n_quantiles == 8
    masked = run_experiment(
        MASKED_HINT_ID, "vlog-qrdqn", steps=200, out_dir=tmp_path / "masked", hyperparams=hp, eval_freq=100, n_eval_episodes=2
    )
    assert len(masked.timesteps) == 2  # MaskedHintEnv raises on an invalid action, in evaluation too

    out = tmp_path / "maze"
    code = main(
        ["train", "--env", MAZE_ID, "--algo", "vlog-qrdqn", "--steps", "200", "--out", str(out), "--no-progress",
         "--eval-freq", "100", "--eval-episodes", "1", "--env-kwargs", "max_episode_steps=30",
         "--hp", "learning_starts=50", "policy_kwargs.hidden_size=16", "policy_kwargs.n_quantiles=4"]
    )  # fmt: skip
    assert code == 0 and "vlog-qrdqn" in capsys.readouterr().out
    assert (out / "model.zip").exists()
    assert main(["plot", str(tmp_path), "--out", str(tmp_path / "plots"), "--pca"]) == 0
    assert (tmp_path / "plots" / "maze_latent_pca.png").stat().st_size > 0
    assert list((tmp_path / "plots").glob("*OracleHintBandit*.png"))


@pytest.mark.skipif(not th.cuda.is_available(), reason="no CUDA device on this machine")
def test_runs_on_cuda_with_masks() -> None:
    model = small_model(env=MaskedHintEnv(), device="cuda", train_freq=1)
    model.learn(150)
    assert next(model.q_net.parameters()).is_cuda and np.isfinite(model.last_train_stats["q_loss"])
