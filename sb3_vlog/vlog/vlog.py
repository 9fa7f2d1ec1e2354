"""VLOGDQN: Variational Latent Oracle Guiding on double DQN (Han et al., ICLR 2022)."""

from __future__ import annotations

from typing import Any, ClassVar

import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from sb3_vlog.common.base import GuidedDQNBase, ValueTerms, document_hyperparameters
from sb3_vlog.common.buffers import OracleReplayBufferSamples
from sb3_vlog.common.oracle import DEFAULT_ORACLE_KEYS
from sb3_vlog.common.vlog_core import VLOGMixin, check_prior_kl_scale
from sb3_vlog.vlog.policies import MultiInputPolicy, VLOGPolicy, VLOGQNetwork


@document_hyperparameters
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
    :param prior_kl_scale: how the prior encoder's gradient is weighted. ``"beta"`` (default):
        the paper's ``beta * KL(q || p)`` as the authors compute it; under Adam the prior's
        effective epsilon is ``eps / beta``, so its steps shrink once beta falls below about
        ``eps``. ``"unit"``: the regulariser is ``beta * KL(q || sg(p)) + KL(sg(q) || p)``, so the
        prior gets ``dKL/dtheta`` without beta while the KL, beta's step and every other gradient
        are the paper's (the prior's effective epsilon is ``eps`` at any beta). On the maze at
        Adam's default epsilon, ``"beta"`` solved both seeds run, ending at success 1.00; ``"unit"``
        solved one and lost it (docs: Results), hence the default.
        With ``max_grad_norm`` set, the prior's larger gradient under ``"unit"`` counts in the
        clipped norm.
    {hyperparameters}
    :param _init_setup_model: whether to build the networks at the creation of the instance
    """

    seed_batch_supported: ClassVar[bool] = True  # sb3_vlog.common.seed_batch.SeedBatch runs it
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
        prior_kl_scale: str = "beta",
        learning_rate: float | Schedule = 1e-4,
        buffer_size: int = 1_000_000,
        learning_starts: int = 50_000,
        batch_size: int = 128,
        tau: float = 1.0,
        gamma: float = 0.995,
        train_freq: int | tuple[int, str] = 4,
        gradient_steps: int = 1,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        target_update_interval: int = 4_000,
        exploration_fraction: float = 0.1,
        exploration_initial_eps: float = 0.1,
        exploration_final_eps: float = 0.1,
        max_grad_norm: float | None = None,
        oracle_keys: str | tuple[str, ...] | list[str] = DEFAULT_ORACLE_KEYS,
        precision: str = "fp32",
        flush_denormal: bool = True,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        self.beta_init = beta_init
        self.target_kl = target_kl
        self.prior_kl_scale = check_prior_kl_scale(prior_kl_scale, type(self).__name__)
        super().__init__(
            policy,
            env,
            _init_setup_model=False,
            learning_rate=learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            target_update_interval=target_update_interval,
            exploration_fraction=exploration_fraction,
            exploration_initial_eps=exploration_initial_eps,
            exploration_final_eps=exploration_final_eps,
            max_grad_norm=max_grad_norm,
            oracle_keys=oracle_keys,
            precision=precision,
            flush_denormal=flush_denormal,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
        )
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
        ``L = mean 0.5 * (Q(z)[a] - y)^2 + beta * KL`` and then steps beta (Eq. 3). With
        ``prior_kl_scale="unit"`` the regulariser is ``beta * KL(q || sg(p)) + KL(sg(q) || p)``:
        the same value of KL, the prior's gradient without beta.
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
        regularizer, kl = self.kl_term(posterior, self.q_net.prior(data.observations), beta)
        return ValueTerms(q_values, target, regularizer_scale * regularizer, {"kl": kl, "beta": beta})

    def _after_gradient_step(self, terms: ValueTerms) -> None:
        # Eq. 3 on the same batch: J_beta = -log_beta * (log10 KL - log10 KL_target)
        self.update_beta(terms.logs["kl"])

    def _optimizers(self) -> list[th.optim.Optimizer]:
        return [self.policy.optimizer, *self._beta_optimizers()]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "policy.optimizer", *self._beta_state_dicts()], []
