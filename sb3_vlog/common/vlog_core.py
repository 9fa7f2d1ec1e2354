"""What every VLOG algorithm adds to its value method, whatever the value loss (DQN, QR-DQN, CQL, BC).

:class:`VLOGMixin` is the single place where the KL term and the adaptive-beta rule enter an
algorithm: ``kl_term`` (Eq. 2's regulariser), ``update_beta`` (Eq. 3), the ``beta`` property and
how beta and its optimizer are saved (as SB3's SAC saves ``log_ent_coef``).
"""

from __future__ import annotations

import torch as th
from stable_baselines3.common.type_aliases import Schedule, TensorDict

from sb3_vlog.common.latent import AdaptiveBeta, DiagGaussian, gaussian_kl


class VLOGMixin:
    """
    Adaptive beta and the KL term for an SB3 algorithm (mixed in before the SB3 base class).

    The host sets ``beta_init`` and ``target_kl`` in its constructor and calls
    :meth:`_setup_beta` from ``_setup_model``.
    """

    beta_init: float
    target_kl: float | None
    beta_coef: AdaptiveBeta
    lr_schedule: Schedule
    device: th.device

    def _setup_beta(self) -> None:
        """Build ``beta_coef``, the :class:`~sb3_vlog.common.latent.AdaptiveBeta` of ``beta_init`` and ``target_kl``."""
        self.beta_coef = AdaptiveBeta(self.beta_init, self.target_kl, learning_rate=self.lr_schedule(1), device=self.device)

    def set_parameters(
        self,
        load_path_or_dict: str | TensorDict,
        exact_match: bool = True,
        device: th.device | str = "auto",
    ) -> None:
        """
        SB3's ``set_parameters``, where beta may change kind on load: a save with an adaptive beta
        loaded with ``target_kl=None`` keeps its beta and drops beta's optimizer state; a save with
        a fixed beta loaded with a ``target_kl`` starts beta's optimizer afresh.
        """
        if isinstance(load_path_or_dict, dict):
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

    @staticmethod
    def kl_term(posterior: DiagGaussian, prior: DiagGaussian) -> th.Tensor:
        """KL(q(z|x_hat) || p(z|x)), summed over the latent dims and averaged over the batch (Eq. 2)."""
        return gaussian_kl(posterior, prior).mean()

    def update_beta(self, kl: th.Tensor) -> None:
        """After the main step: one step of beta towards the KL target (Eq. 3); no-op for a fixed beta."""
        self.beta_coef.update(kl)

    def _beta_optimizers(self) -> list[th.optim.Optimizer]:
        return [] if self.beta_coef.optimizer is None else [self.beta_coef.optimizer]

    def _beta_state_dicts(self) -> list[str]:
        return ["beta_coef"] + (["beta_coef.optimizer"] if self.beta_coef.optimizer is not None else [])
