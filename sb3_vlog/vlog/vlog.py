"""VLOGDQN: Variational Latent Oracle Guiding on double DQN (Han et al., ICLR 2022)."""

from __future__ import annotations

from typing import Any, ClassVar

import torch as th
from stable_baselines3.common.type_aliases import GymEnv

from sb3_vlog.common.base import GuidedDQNBase, ValueTerms
from sb3_vlog.common.buffers import OracleReplayBufferSamples
from sb3_vlog.common.vlog_core import VLOGMixin
from sb3_vlog.vlog.policies import MultiInputPolicy, VLOGPolicy, VLOGQNetwork


class VLOGDQN(VLOGMixin, GuidedDQNBase):
    """
    Variational Latent Oracle Guiding (VLOG) on double DQN.

    A prior encoder p(z|x) on the executor keys and a posterior encoder q(z|x_hat) on executor +
    oracle keys meet in a Gaussian latent that feeds one dueling Q decoder. Training regresses Q
    from posterior samples and pulls the prior towards the posterior with ``beta * KL``; beta adapts
    towards a KL target. The agent acts from the prior alone, so the oracle keys are never needed
    at ``predict`` time.

    Paper: https://openreview.net/forum?id=pjqqxepwoMy (Eq. 2 and 3, App. B-D).

    :param policy: ``"MultiInputPolicy"`` or a :class:`~sb3_vlog.vlog.policies.VLOGPolicy` (sub)class
    :param env: the environment (Dict observations: executor keys + ``oracle_keys``)
    :param beta_init: initial KL coefficient beta (1e-5)
    :param target_kl: the KL target of the adaptive beta (50 in every task of the paper);
        ``None`` keeps beta fixed at ``beta_init`` (the paper's fixed-beta runs, Fig. 6)
    :param kwargs: the DQN hyperparameters with the paper's defaults, see
        :class:`~sb3_vlog.common.base.GuidedDQNBase` (learning_rate=1e-4, batch_size=128,
        gamma=0.995, learning_starts=50_000, train_freq=4, target_update_interval=4_000,
        exploration eps 0.1, no gradient clipping, oracle_keys=("oracle",), ...)
    """

    policy_aliases: ClassVar[dict[str, type[VLOGPolicy]]] = {"MultiInputPolicy": MultiInputPolicy}  # type: ignore[assignment]
    policy: VLOGPolicy
    q_net: VLOGQNetwork  # type: ignore[assignment]
    q_net_target: VLOGQNetwork  # type: ignore[assignment]

    def __init__(
        self,
        policy: str | type[VLOGPolicy],
        env: GymEnv | str,
        beta_init: float = 1e-5,
        target_kl: float | None = 50.0,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        self.beta_init = beta_init
        self.target_kl = target_kl
        super().__init__(policy, env, _init_setup_model=False, **kwargs)
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        super()._setup_model()
        self._setup_beta()

    def value_terms(
        self, data: OracleReplayBufferSamples, with_target: bool = True, regularizer_scale: float = 1.0
    ) -> ValueTerms:
        """
        VLOG's part of the update (Eq. 2, App. B.1); :meth:`train` adds the Q regression
        ``L = mean 0.5 * (Q(z)[a] - y)^2 + beta * KL`` and then steps beta (Eq. 3).
        """
        beta = self.beta_coef.value  # a constant inside the main loss
        target = None
        if with_target:
            with th.no_grad():
                # double-DQN target from posterior samples:
                # z' ~ q_online(z|x_hat'), z'_tar ~ q_target(z|x_hat'), a* = argmax_a Q_online(z')[a],
                # y = r + (1 - done) * gamma * Q_target(z'_tar)[a*]   (masked: invalid actions never chosen)
                next_q_online = self.q_net.decoder(self.q_net.posterior(data.next_observations).rsample())
                next_q_target = self.q_net_target.decoder(self.q_net_target.posterior(data.next_observations).rsample())
                target = self.td_target(next_q_online, next_q_target, data)
        # z ~ q(z|x_hat) by reparameterisation: Q is regressed from posterior samples only
        posterior = self.q_net.posterior(data.observations)
        q_values = self.q_net.decoder(posterior.rsample())
        # KL(q(z|x_hat) || p(z|x)), summed over d_z, mean over the batch: the prior learns only through it
        kl = self.kl_term(posterior, self.q_net.prior(data.observations))
        return ValueTerms(q_values, target, regularizer_scale * beta * kl, {"kl": kl, "beta": beta})

    def _after_gradient_step(self, terms: ValueTerms) -> None:
        # Eq. 3 on the same batch: J_beta = -log_beta * (log10 KL - log10 KL_target)
        self.update_beta(terms.logs["kl"])

    def _optimizers(self) -> list[th.optim.Optimizer]:
        return [self.policy.optimizer, *self._beta_optimizers()]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "policy.optimizer", *self._beta_state_dicts()], []
