"""Save / load: networks, optimizers, beta and its optimizer come back; training goes on."""

from pathlib import Path

import numpy as np
import pytest
import torch as th

from sb3_vlog import VLOGDQN
from sb3_vlog.envs.toy import MaskedHintEnv, OracleHintBandit

TOY = dict(n_contexts=8, n_actions=4)


def make(**kwargs) -> VLOGDQN:
    return VLOGDQN(
        "MultiInputPolicy",
        OracleHintBandit(**TOY),
        learning_starts=20,
        train_freq=1,
        learning_rate=1e-2,  # so that beta visibly moves in a few steps
        policy_kwargs=dict(hidden_size=16),
        seed=0,
        **kwargs,
    )


def test_round_trip(tmp_path: Path) -> None:
    model = make()
    model.learn(300)
    beta = model.beta
    assert beta != pytest.approx(1e-5)  # it adapted
    obs = {"observation": np.random.default_rng(0).normal(size=(64, 8)).astype(np.float32)}
    before, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "vlog.zip")

    loaded = VLOGDQN.load(tmp_path / "vlog.zip", env=OracleHintBandit(**TOY))
    after, _ = loaded.predict(obs, deterministic=True)
    np.testing.assert_array_equal(after, before)
    assert loaded.beta == pytest.approx(beta, rel=1e-7)
    assert loaded.target_kl == 50.0 and loaded.oracle_keys == ("oracle",)
    for a, b in zip(model.q_net_target.parameters(), loaded.q_net_target.parameters(), strict=True):
        th.testing.assert_close(a, b)
    # optimizers restored, beta's included
    for original, restored in (
        (model.policy.optimizer, loaded.policy.optimizer),
        (model.beta_coef.optimizer, loaded.beta_coef.optimizer),
    ):
        assert original is not None and restored is not None
        s1, s2 = original.state_dict()["state"], restored.state_dict()["state"]
        assert s1.keys() == s2.keys() and len(s1) > 0
        for k in s1:
            th.testing.assert_close(s1[k]["exp_avg"], s2[k]["exp_avg"])
    # still adapting
    loaded.learn(200, reset_num_timesteps=False)
    assert loaded.beta != pytest.approx(beta, rel=1e-6)
    assert loaded.beta_coef.log_beta.requires_grad


def test_load_without_env_for_deployment(tmp_path: Path) -> None:
    model = make()
    model.learn(100)
    model.save(tmp_path / "m.zip")
    deployed = VLOGDQN.load(tmp_path / "m.zip")
    assert deployed.env is None
    obs = {"observation": np.ones(8, np.float32)}  # executor only
    np.testing.assert_array_equal(deployed.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


def test_fixed_beta_round_trip(tmp_path: Path) -> None:
    model = make(target_kl=None, beta_init=0.25)
    model.learn(60)
    model.save(tmp_path / "fixed.zip")
    loaded = VLOGDQN.load(tmp_path / "fixed.zip", env=OracleHintBandit(**TOY))
    assert loaded.beta == pytest.approx(0.25) and loaded.target_kl is None
    loaded.learn(60, reset_num_timesteps=False)
    assert loaded.beta == pytest.approx(0.25)


def test_masked_model_round_trip(tmp_path: Path) -> None:
    model = VLOGDQN("MultiInputPolicy", MaskedHintEnv(), learning_starts=20, policy_kwargs=dict(hidden_size=16), seed=0)
    model.learn(100)
    model.save(tmp_path / "masked.zip")
    loaded = VLOGDQN.load(tmp_path / "masked.zip", env=MaskedHintEnv())
    assert loaded.use_action_masks
    loaded.learn(100, reset_num_timesteps=False)  # MaskedHintEnv raises on an invalid action


def test_beta_can_change_kind_on_load(tmp_path: Path) -> None:
    adaptive = make()
    adaptive.learn(200)
    adaptive.save(tmp_path / "adaptive")
    fixed = VLOGDQN.load(tmp_path / "adaptive", env=OracleHintBandit(**TOY), target_kl=None)
    assert fixed.beta == pytest.approx(adaptive.beta) and fixed.beta_coef.optimizer is None
    before = fixed.beta
    fixed.learn(100, reset_num_timesteps=False)
    assert fixed.beta == before  # now fixed
    fixed.save(tmp_path / "fixed")
    again = VLOGDQN.load(tmp_path / "fixed", env=OracleHintBandit(**TOY), target_kl=50.0)
    assert again.beta == pytest.approx(before) and again.beta_coef.optimizer is not None
    again.learn(100, reset_num_timesteps=False)
    assert again.beta != before  # adaptive again, its optimizer started afresh


def test_beta_lives_on_the_model_device() -> None:
    model = make()
    assert model.beta_coef.log_beta.device == model.device
    group = model.beta_coef.optimizer.param_groups[0]["params"]
    assert group[0] is model.beta_coef.log_beta
