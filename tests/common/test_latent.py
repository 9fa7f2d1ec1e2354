"""The latent layer: analytic KL, the Gaussian head and the adaptive-beta rule."""

import math

import pytest
import torch as th
from torch.distributions import Normal, kl_divergence

from sb3_vlog.common.latent import LOG_SIGMA_OFFSET, AdaptiveBeta, DiagGaussian, GaussianLatentHead, gaussian_kl


def test_kl_equals_torch_kl_summed_over_dims() -> None:
    gen = th.Generator().manual_seed(0)
    q = DiagGaussian(th.randn(16, 7, generator=gen), th.randn(16, 7, generator=gen) * 0.5)
    p = DiagGaussian(th.randn(16, 7, generator=gen), th.randn(16, 7, generator=gen) * 0.5)
    expected = kl_divergence(Normal(q.mean, q.log_std.exp()), Normal(p.mean, p.log_std.exp())).sum(-1)
    th.testing.assert_close(gaussian_kl(q, p), expected, rtol=1e-5, atol=1e-5)
    assert gaussian_kl(q, q).abs().max() < 1e-6


def test_head_has_log_sigma_offset() -> None:
    head = GaussianLatentHead(4, 8, 3)
    for layer in (head.log_sigma,):
        th.nn.init.zeros_(layer.weight)
        th.nn.init.zeros_(layer.bias)
    dist = head(th.randn(5, 4))
    th.testing.assert_close(dist.log_std, th.full((5, 3), LOG_SIGMA_OFFSET))


def test_rsample_is_reparameterised() -> None:
    mean = th.zeros(3, requires_grad=True)
    log_std = th.zeros(3, requires_grad=True)
    DiagGaussian(mean, log_std).rsample().sum().backward()
    assert mean.grad is not None and log_std.grad is not None
    th.testing.assert_close(mean.grad, th.ones(3))


@pytest.mark.parametrize("kl, direction", [(500.0, +1), (5.0, -1)])
def test_beta_moves_towards_the_kl_target(kl: float, direction: int) -> None:
    beta = AdaptiveBeta(beta_init=1e-5, target_kl=50.0, learning_rate=1e-2)
    before = math.log(beta.value.item())
    for _ in range(10):
        beta.update(th.tensor(kl))
    after = math.log(beta.value.item())
    assert direction * (after - before) > 0.05
    # the first Adam step moves log_beta by lr in the sign of the gap
    fresh = AdaptiveBeta(beta_init=1e-5, target_kl=50.0, learning_rate=1e-2)
    fresh.update(th.tensor(kl))
    assert math.log(fresh.value.item()) - math.log(1e-5) == pytest.approx(direction * 1e-2, rel=1e-3)


def test_beta_loss_formula() -> None:
    beta = AdaptiveBeta(beta_init=0.1, target_kl=50.0)
    loss = beta.loss(th.tensor(500.0))
    assert loss.item() == pytest.approx(-math.log(0.1) * (math.log10(500.0) - math.log10(50.0)), rel=1e-5)
    # KL below 1e-9 is clamped
    assert beta.loss(th.tensor(0.0)).item() == pytest.approx(-math.log(0.1) * (-9 - math.log10(50.0)), rel=1e-5)


def test_fixed_beta_never_moves() -> None:
    beta = AdaptiveBeta(beta_init=0.3, target_kl=None)
    beta.update(th.tensor(1e6))
    assert beta.value.item() == pytest.approx(0.3)
    assert beta.optimizer is None and not beta.adaptive


@pytest.mark.parametrize("kwargs", [dict(beta_init=0.0), dict(beta_init=-1.0), dict(target_kl=0.0)])
def test_bad_beta_arguments(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        AdaptiveBeta(**kwargs)
