"""What every VLOG algorithm adds to its value method, whatever the value loss (DQN, QR-DQN, CQL, BC).

:class:`VLOGMixin` is the single place where the KL term and the adaptive-beta rule enter an
algorithm: ``kl_term`` (Eq. 2's regulariser, with the prior's step chosen by ``prior_kl_scale``),
``update_beta`` (Eq. 3), the ``beta`` property and how beta and its optimizer are saved (as SB3's
SAC saves ``log_ent_coef``).

The prior's step (``prior_kl_scale``)
-------------------------------------
The prior encoder learns only through the KL term. With the paper's loss ``L_Q + beta * KL`` its
gradient is ``beta * dKL/dtheta_prior``, and Adam's step for a gradient ``beta * g`` is
``lr * m_g / (sqrt(v_g) + eps / beta)``: the prior runs with an effective epsilon of ``eps / beta``.
The adaptive beta falls below 1e-8 on the maze, and with PyTorch's default ``eps=1e-8`` the prior's
steps then shrink with beta while the posterior and the decoder keep learning (on the maze VLOG
still solved both seeds run at beta 1e-10, an effective epsilon of 100).

- ``"beta"`` (the default): the paper's loss as written, ``beta * KL(q || p)`` (the authors'
  numerics).
- ``"unit"``: the regulariser's gradient is that of ``beta * KL(q || sg(p)) + KL(sg(q) || p)``
  (``sg`` = stop-gradient), its value the paper's ``beta * KL``. The KL, the beta step (Eq. 3)
  and the gradients of the posterior and of the decoder are exactly the paper's; the prior gets
  ``dKL/dtheta_prior`` without the factor beta. Under Adam this is the paper's update with the
  prior's epsilon no longer divided by beta, the same step wherever ``beta * |g| >> eps``.
  (Separate weights on the two sides of a KL are established practice, e.g. DreamerV2's KL
  balancing.)

``"unit"`` was briefly the default during 0.2.0's development. On the maze at Adam's default
epsilon (2 seeds each, 2M env steps) the paper's ``"beta"`` solved both seeds and ended at
success 1.00 while ``"unit"`` solved one and lost it, so the paper's numerics are the default again
and ``"unit"`` is an option (docs/results.md holds the runs).
"""

from __future__ import annotations

import warnings
from contextvars import ContextVar
from typing import Any

import torch as th
from stable_baselines3.common.type_aliases import Schedule, TensorDict

from sb3_vlog.common.latent import AdaptiveBeta, DiagGaussian, gaussian_kl

PRIOR_KL_SCALES = ("beta", "unit")
"""The choices of ``prior_kl_scale``: the prior's KL gradient times beta (the paper's, default), or without beta."""

LEGACY_PRIOR_KL_SCALE = "beta"
"""What a model saved before ``prior_kl_scale`` existed was trained with (the paper's loss)."""


def check_prior_kl_scale(value: Any, owner: str) -> str:
    """``value`` if it is one of :data:`PRIOR_KL_SCALES`, else a ``ValueError`` naming the choices."""
    if value not in PRIOR_KL_SCALES:
        raise ValueError(
            f"{owner}: prior_kl_scale must be 'beta' (the paper's beta * KL, the default) or 'unit' (the prior's "
            f"KL gradient without beta), got {value!r}."
        )
    return str(value)


_LOADING_SAVED_MODEL: ContextVar[bool] = ContextVar("sb3_vlog_loading_saved_model", default=False)
"""True while :meth:`VLOGMixin.load` rebuilds a model, whose beta may change kind (see :meth:`VLOGMixin.set_parameters`)."""


def _detached(dist: DiagGaussian) -> DiagGaussian:
    return DiagGaussian(dist.mean.detach(), dist.log_std.detach())


class VLOGMixin:
    """
    Adaptive beta and the KL term for an SB3 algorithm (mixed in before the SB3 base class).

    The host sets ``beta_init``, ``target_kl`` and ``prior_kl_scale`` in its constructor and calls
    :meth:`_setup_beta` from ``_setup_model``.
    """

    beta_init: float
    target_kl: float | None
    prior_kl_scale: str
    beta_coef: AdaptiveBeta
    lr_schedule: Schedule
    device: th.device

    def _setup_beta(self) -> None:
        """Build ``beta_coef``, the :class:`~sb3_vlog.common.latent.AdaptiveBeta` of ``beta_init`` and ``target_kl``."""
        self.beta_coef = AdaptiveBeta(self.beta_init, self.target_kl, learning_rate=self.lr_schedule(1), device=self.device)

    @classmethod
    def load(cls, *args: Any, **kwargs: Any) -> Any:
        """The host's ``load``, during which beta may change kind (see :meth:`set_parameters`)."""
        token = _LOADING_SAVED_MODEL.set(True)
        try:
            return super().load(*args, **kwargs)  # type: ignore[misc]
        finally:
            _LOADING_SAVED_MODEL.reset(token)

    def set_parameters(
        self,
        load_path_or_dict: str | TensorDict,
        exact_match: bool = True,
        device: th.device | str = "auto",
    ) -> None:
        """
        SB3's ``set_parameters``. Only while :meth:`load` rebuilds a saved model may beta change
        kind: a save with an adaptive beta loaded with ``target_kl=None`` keeps its beta and drops
        beta's optimizer state; a save with a fixed beta loaded with a ``target_kl`` starts beta's
        optimizer afresh. Called directly, it is SB3's: with ``exact_match=True`` a missing or
        extra object (e.g. ``beta_coef.optimizer``) raises ``ValueError``.
        """
        if isinstance(load_path_or_dict, dict) and _LOADING_SAVED_MODEL.get():
            params: TensorDict = dict(load_path_or_dict)
            if self.beta_coef.optimizer is None:
                params.pop("beta_coef.optimizer", None)
            elif "beta_coef.optimizer" not in params and "beta_coef" in params:
                params["beta_coef.optimizer"] = self.beta_coef.optimizer.state_dict()  # type: ignore[assignment]
            load_path_or_dict = params
        super().set_parameters(load_path_or_dict, exact_match=exact_match, device=device)  # type: ignore[misc]

    @property
    def beta(self) -> float:
        """The current KL coefficient beta = exp(log_beta)."""
        return float(self.beta_coef.value)

    def kl_term(self, posterior: DiagGaussian, prior: DiagGaussian, beta: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """
        Eq. 2's regulariser and its KL: ``KL(q(z|x_hat) || p(z|x))``, summed over the latent dims and
        averaged over the batch, weighted by beta as ``prior_kl_scale`` says (see the module docstring).

        :param posterior: q(z | x_hat)
        :param prior: p(z | x)
        :param beta: the KL coefficient, a constant (no gradient)
        :return: ``(regulariser, kl)``: the term to add to the loss and the KL's value (without gradient)
        """
        if self.prior_kl_scale == "beta":
            kl = gaussian_kl(posterior, prior).mean()
            return beta * kl, kl.detach()  # the paper's beta * KL(q || p): the prior's gradient carries beta
        # beta * KL(q || sg(p)) + KL(sg(q) || p): the posterior's gradient as the paper's, the prior's without beta;
        # the prior side's value is taken out again, so the loss reads the paper's L_Q + beta * KL
        kl_posterior_side = gaussian_kl(posterior, _detached(prior)).mean()
        kl_prior_side = gaussian_kl(_detached(posterior), prior).mean()
        return beta * kl_posterior_side + (kl_prior_side - kl_prior_side.detach()), kl_posterior_side.detach()

    def _after_load(self, data: dict[str, Any] | None, overrides: dict[str, Any]) -> None:
        """A model saved before ``prior_kl_scale`` existed was trained with the paper's loss: keep it, and say so."""
        if data is not None and "prior_kl_scale" not in data and "prior_kl_scale" not in overrides:
            self.prior_kl_scale = LEGACY_PRIOR_KL_SCALE
            warnings.warn(
                f"{type(self).__name__}: this model was saved before the prior_kl_scale option; it goes on with "
                "prior_kl_scale='beta' (the paper's beta * KL, with which it was trained, and the default). Pass "
                "prior_kl_scale='unit' to load() to train on with the prior's step without beta.",
                UserWarning,
                stacklevel=3,
            )

    def update_beta(self, kl: th.Tensor) -> None:
        """After the main step: one step of beta towards the KL target (Eq. 3); no-op for a fixed beta."""
        self.beta_coef.update(kl)

    def _beta_optimizers(self) -> list[th.optim.Optimizer]:
        return [] if self.beta_coef.optimizer is None else [self.beta_coef.optimizer]

    def _beta_state_dicts(self) -> list[str]:
        return ["beta_coef"] + (["beta_coef.optimizer"] if self.beta_coef.optimizer is not None else [])
