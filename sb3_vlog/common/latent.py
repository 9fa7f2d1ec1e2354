"""The latent layer of VLOG: diagonal-Gaussian heads, their analytic KL and the adaptive beta.

These are the parts every VLOG algorithm shares whatever its value loss (DQN, QR-DQN, CQL, BC):
the single place where the KL and the beta rule are computed.
"""

from __future__ import annotations

import contextlib
import contextvars
import math
from collections.abc import Callable, Iterator
from typing import NamedTuple

import torch as th
from torch import nn

LOG_SIGMA_OFFSET = -1.0
"""Constant added to the log-sigma head, so that sigma starts near e^-1 (the authors' code)."""

LOG_SIGMA_MIN = -20.0
"""Lower bound of log-sigma (SB3's SAC bounds its log-std the same way)."""

LOG_SIGMA_MAX = 2.0
"""Upper bound of log-sigma (as SB3's SAC). Inside the bounds the head is the authors' (unclamped);
the bounds only act on inputs far from unit scale, where the KL would otherwise overflow."""


NoiseSource = Callable[[th.Tensor], th.Tensor]
"""Gives the standard-normal noise of one :meth:`DiagGaussian.rsample` call, shaped as its argument (the mean)."""

_NOISE_SOURCE: contextvars.ContextVar[NoiseSource | None] = contextvars.ContextVar("latent_noise", default=None)


@contextlib.contextmanager
def latent_noise(source: NoiseSource) -> Iterator[None]:
    """
    Inside the context, :meth:`~sb3_vlog.common.latent.DiagGaussian.rsample` takes its noise ``eps`` from ``source(mean)``
    instead of ``torch.randn_like(mean)``: how the seed batch (:mod:`sb3_vlog.common.seed_batch`)
    gives each seed its own noise under ``torch.func.vmap``, and how a test gives two computations
    the same noise. The update itself is unchanged.

    :param source: called with each sample's mean, returns a tensor of its shape
    """
    token = _NOISE_SOURCE.set(source)
    try:
        yield
    finally:
        _NOISE_SOURCE.reset(token)


def recorded_noise(shapes: list[tuple[int, ...]]) -> NoiseSource:
    """A noise source that draws ``torch.randn_like`` and appends each draw's shape to ``shapes``."""

    def source(mean: th.Tensor) -> th.Tensor:
        shapes.append(tuple(mean.shape))
        return th.randn_like(mean)

    return source


def replayed_noise(noise: list[th.Tensor]) -> NoiseSource:
    """A noise source that hands out ``noise`` in order (one tensor per ``rsample`` call)."""
    draws = iter(noise)

    def source(mean: th.Tensor) -> th.Tensor:
        try:
            return next(draws)
        except StopIteration:
            raise RuntimeError(f"latent_noise: more rsample() calls than the {len(noise)} noise tensors given.") from None

    return source


class DiagGaussian(NamedTuple):
    """A batch of diagonal Gaussians given by mean and log standard deviation."""

    mean: th.Tensor
    log_std: th.Tensor

    def rsample(self) -> th.Tensor:
        """A reparameterised sample ``mean + std * eps`` (gradients flow into both); ``eps`` from
        :func:`latent_noise` when it is set, else ``torch.randn_like``."""
        source = _NOISE_SOURCE.get()
        eps = th.randn_like(self.mean) if source is None else source(self.mean)
        return self.mean + self.log_std.exp() * eps


class GaussianLatentHead(nn.Module):
    """
    ``features -> Linear(hidden) + ReLU -> (mu = Linear(hidden, d_z), log_sigma = Linear(hidden, d_z) - 1)``,
    log_sigma clamped to [:data:`LOG_SIGMA_MIN`, :data:`LOG_SIGMA_MAX`] = [-20, 2], both in fp32
    (also under bf16 autocast, see :mod:`sb3_vlog.common.precision`). The authors do not
    clamp; at the paper's input scales log_sigma stays well inside the bounds, so the clamp changes
    nothing there, while an input far from unit scale (e.g. raw values up to 255) no longer makes
    ``exp(log_sigma)`` and the KL overflow to infinity.

    :param features_dim: size of the encoder's output
    :param hidden_size: the hidden layer size
    :param latent_dim: d_z
    """

    def __init__(self, features_dim: int, hidden_size: int, latent_dim: int) -> None:
        super().__init__()
        self.hidden = nn.Sequential(nn.Linear(features_dim, hidden_size), nn.ReLU())
        self.mu = nn.Linear(hidden_size, latent_dim)
        self.log_sigma = nn.Linear(hidden_size, latent_dim)

    def forward(self, features: th.Tensor) -> DiagGaussian:
        h = self.hidden(features)
        # in fp32 (a no-op unless under bf16 autocast): the sample, the clamp and the KL's exp/log terms
        mu, log_sigma = self.mu(h).float(), self.log_sigma(h).float()
        return DiagGaussian(mu, (log_sigma + LOG_SIGMA_OFFSET).clamp(LOG_SIGMA_MIN, LOG_SIGMA_MAX))


class DeterministicLatentHead(nn.Module):
    """The Baseline's latent layer: ``features -> Linear(hidden) + ReLU`` (size hidden)."""

    def __init__(self, features_dim: int, hidden_size: int) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(features_dim, hidden_size), nn.ReLU())

    def forward(self, features: th.Tensor) -> th.Tensor:
        return self.net(features)


def gaussian_kl(q: DiagGaussian, p: DiagGaussian) -> th.Tensor:
    """
    KL(q || p) of two diagonal Gaussians, summed over the latent dimensions (one value per sample):

    ``sum_i [ log s_p - log s_q + (s_q^2 + (m_q - m_p)^2) / (2 s_p^2) - 1/2 ]``

    :param q: the posterior q(z | x_hat)
    :param p: the prior p(z | x)
    :return: a tensor of shape (batch,)
    """
    var_ratio = (2.0 * (q.log_std - p.log_std)).exp()  # s_q^2 / s_p^2
    mean_term = (q.mean - p.mean).pow(2) * (-2.0 * p.log_std).exp()  # (m_q - m_p)^2 / s_p^2
    return (p.log_std - q.log_std + 0.5 * (var_ratio + mean_term) - 0.5).sum(dim=-1)


class AdaptiveBeta(nn.Module):
    """
    The KL coefficient beta = exp(log_beta) and its update rule (paper Eq. 3, App. D).

    After each main step, on the same batch, log_beta takes one step of its own Adam on

    ``J_beta = -log_beta * (log10(max(KL, 1e-9)) - log10(KL_target))``

    with the bracket held constant: a KL above the target raises beta, below it lowers it.
    With ``target_kl=None`` beta stays at ``beta_init``.

    :param beta_init: initial beta (1e-5 in the paper)
    :param target_kl: KL target (50 in every task of the paper); ``None`` keeps beta fixed
    :param learning_rate: learning rate of beta's Adam (the paper: the same as the networks')
    :param device: where log_beta lives (its optimizer is built on it, after the parameter exists there)
    """

    def __init__(
        self,
        beta_init: float = 1e-5,
        target_kl: float | None = 50.0,
        learning_rate: float = 1e-4,
        device: th.device | str = "cpu",
    ) -> None:
        super().__init__()
        if not (beta_init > 0 and math.isfinite(beta_init)):
            raise ValueError(f"beta_init must be finite and > 0 (beta = exp(log_beta)), got {beta_init}.")
        if target_kl is not None and not (target_kl > 0 and math.isfinite(target_kl)):
            raise ValueError(f"target_kl must be finite and > 0, or None (fixed beta), got {target_kl}.")
        self.target_kl = target_kl
        self.log_beta = nn.Parameter(
            th.tensor(math.log(beta_init), dtype=th.float32, device=device), requires_grad=target_kl is not None
        )
        self.optimizer: th.optim.Optimizer | None = (
            th.optim.Adam([self.log_beta], lr=learning_rate) if target_kl is not None else None
        )

    @property
    def adaptive(self) -> bool:
        """Whether beta adapts to the KL target."""
        return self.target_kl is not None

    @property
    def value(self) -> th.Tensor:
        """beta as a tensor without gradient (a constant inside the main loss)."""
        return self.log_beta.detach().exp()

    def gap(self, kl: th.Tensor) -> th.Tensor:
        """The bracket ``log10(max(KL, 1e-9)) - log10(KL_target)``, without gradient."""
        assert self.target_kl is not None
        return th.log10(kl.detach().clamp_min(1e-9)) - math.log10(self.target_kl)

    def loss(self, kl: th.Tensor) -> th.Tensor:
        """``J_beta`` for a batch-mean KL; the bracket is held constant (no gradient into the networks)."""
        return -self.log_beta * self.gap(kl)

    def update(self, kl: th.Tensor) -> None:
        """
        One step of beta's optimizer towards the KL target (no-op when beta is fixed), on the
        gradient of :meth:`loss`, ``dJ_beta / dlog_beta = -gap``, written directly (no autograd pass).
        """
        if self.optimizer is None:
            return
        self.log_beta.grad = -self.gap(kl.to(self.log_beta.device)).reshape(self.log_beta.shape)
        self.optimizer.step()
