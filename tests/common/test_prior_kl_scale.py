"""The prior's step (``prior_kl_scale``): ``"unit"`` gives the prior ``dKL/dtheta`` without beta, ``"beta"`` the paper's.

Pinned on both online VLOG algorithms (the KL term lives once, in ``VLOGMixin.kl_term``):

- the posterior's and the decoder's gradients are identical under ``"unit"`` and ``"beta"``, the
  prior's differ by exactly the factor ``1 / beta``;
- where ``beta * |g| >> eps``, one Adam step gives the same parameters under either setting;
- at beta 1e-20 the prior still moves towards a fixed posterior under ``"unit"``, not under ``"beta"``;
- the option is saved with the model; a file saved before it loads with ``"beta"`` and says so.
"""

import json
import warnings
import zipfile
from pathlib import Path
from typing import Any

import pytest
import torch as th
from stable_baselines3.common.logger import Logger

import sb3_vlog.common.latent as latent_module
from sb3_vlog import VLOGDQN
from sb3_vlog.envs.toy import OracleHintBandit
from sb3_vlog.qrdqn import VLOGQRDQN

ALGOS = {"vlog": (VLOGDQN, dict(hidden_size=16)), "vlog-qrdqn": (VLOGQRDQN, dict(hidden_size=16, n_quantiles=8))}


@pytest.fixture(params=list(ALGOS), ids=list(ALGOS))
def algo(request: pytest.FixtureRequest) -> tuple[type[VLOGDQN], dict[str, Any]]:
    return ALGOS[request.param]


def make(algo: tuple[type[VLOGDQN], dict[str, Any]], **kwargs: Any) -> VLOGDQN:
    cls, policy_kwargs = algo
    kwargs.setdefault("learning_starts", 20)
    kwargs.setdefault("train_freq", 1)
    return cls("MultiInputPolicy", OracleHintBandit(n_contexts=8, n_actions=4), policy_kwargs=policy_kwargs, seed=0, **kwargs)


def part_of(name: str) -> str:
    """Which side a parameter of the Q network belongs to: prior, posterior or decoder."""
    for part in ("prior", "posterior", "decoder"):
        if name.startswith(part):
            return part
    raise AssertionError(f"unexpected parameter {name}")


def gradients(model: VLOGDQN, data: Any) -> dict[str, th.Tensor]:
    """The gradient of one training loss (value loss + regulariser) on ``data``, per parameter name."""
    model.q_net.zero_grad(set_to_none=True)
    terms = model.value_terms(data)
    (model.value_loss(terms, data) + terms.regularizer).backward()
    return {name: p.grad.clone() for name, p in model.q_net.named_parameters() if p.grad is not None}


def batch(model: VLOGDQN, n: int = 32) -> Any:
    model.set_logger(Logger(folder=None, output_formats=[]))
    model.learn(60)
    return model.replay_buffer.sample(n)


def test_only_the_priors_gradient_changes_by_one_over_beta(algo, monkeypatch: pytest.MonkeyPatch) -> None:
    beta = 1e-3
    model = make(algo, beta_init=beta, target_kl=None)
    data = batch(model)
    monkeypatch.setattr(latent_module.th, "randn_like", lambda t: th.full_like(t, 0.3))  # the same latent noise
    model.prior_kl_scale = "beta"
    paper = gradients(model, data)
    model.prior_kl_scale = "unit"
    unit = gradients(model, data)
    assert paper.keys() == unit.keys()
    parts = {part_of(name) for name in paper}
    assert parts == {"prior", "posterior", "decoder"}
    for name, g in paper.items():
        if part_of(name) == "prior":
            th.testing.assert_close(unit[name] * beta, g, rtol=1e-4, atol=1e-6 * float(g.abs().max()))  # fp32 rounding
            assert unit[name].abs().max() > 0
        else:
            th.testing.assert_close(unit[name], g, rtol=1e-6, atol=0.0)  # posterior and decoder: identical


def test_the_loss_value_is_the_papers_under_both_settings(algo, monkeypatch: pytest.MonkeyPatch) -> None:
    model = make(algo, beta_init=0.05, target_kl=None)
    data = batch(model)
    monkeypatch.setattr(latent_module.th, "randn_like", lambda t: th.full_like(t, 0.3))
    values = {}
    for scale in ("beta", "unit"):
        model.prior_kl_scale = scale
        with th.no_grad():
            terms = model.value_terms(data)
        values[scale] = (float(terms.regularizer), float(terms.logs["kl"]))
    assert values["unit"] == pytest.approx(values["beta"], rel=1e-6)
    assert values["beta"][0] == pytest.approx(0.05 * values["beta"][1], rel=1e-5)  # beta * KL


def test_one_adam_step_is_the_papers_where_beta_times_gradient_dwarfs_eps(algo, monkeypatch: pytest.MonkeyPatch) -> None:
    """
    Adam's first step is ``lr * g / (|g| + eps)`` per element, so the two settings differ by about
    ``eps / (beta * |g|)`` of the step: where ``beta * |g| >= 1e-5`` (1,000 x Adam's eps 1e-8) the
    parameters after one step agree within ``1e-3 * lr``.
    """
    lr, beta = 1e-3, 0.1
    model = make(algo, beta_init=beta, target_kl=None, learning_rate=lr)
    data = batch(model)
    monkeypatch.setattr(latent_module.th, "randn_like", lambda t: th.full_like(t, 0.3))
    start = {k: v.clone() for k, v in model.policy.state_dict().items()}
    after: dict[str, dict[str, th.Tensor]] = {}
    grads: dict[str, dict[str, th.Tensor]] = {}
    for scale in ("beta", "unit"):
        model.policy.load_state_dict(start)
        model.policy.optimizer = th.optim.Adam(model.q_net.parameters(), lr=lr)  # a fresh Adam (eps 1e-8) for both
        model.prior_kl_scale = scale
        grads[scale] = gradients(model, data)
        model.policy.optimizer.step()
        after[scale] = {name: p.detach().clone() for name, p in model.q_net.named_parameters()}
    checked = total = 0
    for name, g in grads["beta"].items():
        large = g.abs() >= 1e-5
        th.testing.assert_close(after["unit"][name][large], after["beta"][name][large], rtol=0.0, atol=1e-3 * lr)
        if part_of(name) == "prior":
            checked += int(large.sum())
            total += int((g != 0).sum())
    assert checked > 0.5 * total  # most of the prior's moving elements are in the compared set


@pytest.mark.parametrize("scale", ["unit", "beta"])
def test_at_beta_1e_20_only_unit_still_moves_the_prior(algo, scale: str) -> None:
    """A fixed posterior, beta 1e-20: 300 Adam steps on the KL term alone lower it under "unit", not under "beta"."""
    model = make(algo, beta_init=1e-20, target_kl=None, learning_rate=1e-3, prior_kl_scale=scale)
    data = batch(model, n=64)
    posterior_before = [p.detach().clone() for p in model.q_net.posterior_head.parameters()]
    optimizer = th.optim.Adam(model.q_net.parameters(), lr=1e-3)  # Adam as the policy's (eps 1e-8), no momentum yet
    kls = []
    for _ in range(300):
        posterior = model.q_net.posterior(data.observations)
        regularizer, kl = model.kl_term(posterior, model.q_net.prior(data.observations), model.beta_coef.value)
        optimizer.zero_grad(set_to_none=True)
        regularizer.backward()
        optimizer.step()
        kls.append(float(kl))
    for before, p in zip(posterior_before, model.q_net.posterior_head.parameters(), strict=True):
        th.testing.assert_close(p.detach(), before, rtol=0.0, atol=1e-9)  # the posterior stays where it was
    if scale == "unit":
        assert kls[-1] < 0.5 * kls[0]
    else:
        assert kls[-1] == pytest.approx(kls[0], rel=1e-3)


def test_the_option_is_checked_saved_and_loaded(algo, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"prior_kl_scale must be 'beta'.*or 'unit'.*got 'one'"):
        make(algo, prior_kl_scale="one")
    assert make(algo).prior_kl_scale == "beta"  # the default: the paper's numerics
    cls = algo[0]
    for scale in ("unit", "beta"):
        make(algo, prior_kl_scale=scale).save(tmp_path / scale)
        assert cls.load(tmp_path / scale).prior_kl_scale == scale


def test_a_model_saved_before_the_option_loads_with_the_papers_numerics(algo, tmp_path: Path) -> None:
    cls = algo[0]
    make(algo).save(tmp_path / "new.zip")
    with zipfile.ZipFile(tmp_path / "new.zip") as src, zipfile.ZipFile(tmp_path / "old.zip", "w") as dst:
        for item in src.infolist():
            raw = src.read(item.filename)
            if item.filename == "data":
                data = json.loads(raw)
                del data["prior_kl_scale"]  # what a file of an earlier sb3_vlog holds
                raw = json.dumps(data).encode()
            dst.writestr(item, raw)
    with pytest.warns(UserWarning, match="saved before the prior_kl_scale option.*prior_kl_scale='beta'"):
        old = cls.load(tmp_path / "old.zip")
    assert old.prior_kl_scale == "beta"
    with warnings.catch_warnings():  # asked for explicitly: no warning
        warnings.simplefilter("error")
        assert cls.load(tmp_path / "old.zip", prior_kl_scale="unit").prior_kl_scale == "unit"
