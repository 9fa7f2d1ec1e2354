"""SuphxDQN: oracle guiding by oracle dropout (the Suphx-style method of the VLOG paper)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from sb3_vlog.baseline.baseline import BaselineDQN
from sb3_vlog.common.base import document_hyperparameters
from sb3_vlog.common.buffers import OracleReplayBufferSamples
from sb3_vlog.common.oracle import DEFAULT_ORACLE_KEYS
from sb3_vlog.common.policies import DeterministicQPolicy
from sb3_vlog.suphx.policies import SuphxPolicy


def oracle_keep_probability(progress: float, fade_fraction: float = 2.0 / 3.0) -> float:
    """
    The probability that an oracle element is kept: ``max(1 - progress / fade_fraction, 0)``.

    With the paper's ``fade_fraction = 2/3`` this is ``max(1 - 1.5 t / T, 0)``: the oracle fades
    out linearly and is gone after two thirds of training.

    :param progress: t / T, the fraction of the training budget done, in [0, 1]
    :param fade_fraction: the fraction of training after which the oracle is gone
    """
    return max(1.0 - progress / fade_fraction, 0.0)


@document_hyperparameters
class SuphxDQN(BaselineDQN):
    """
    The Suphx-style method (Sec. 5.2, App. A): the Baseline network fed ``concat(x, delta * o)``,
    ``o`` the oracle part and ``delta`` an element-wise Bernoulli gate with keep probability
    ``g = max(1 - 1.5 t / T, 0)`` (t = env steps so far, T = the ``learn`` budget). Each sampled
    transition uses the same ``delta`` for x_hat and x_hat'.

    Acting: zeros in place of the oracle, in rollouts as in :meth:`predict` (evaluation,
    deployment), as the paper's authors do; the oracle is only read by the gradient steps. With
    ``rollout_oracle=True`` rollouts during ``learn`` see the faded oracle instead (a fresh gate
    at the current ``g`` each step, so after 2/3 of training they see none); :meth:`predict`
    still never reads it.

    :param policy: ``"MultiInputPolicy"`` or a policy class
    :param env: the environment (Dict observations: executor keys + ``oracle_keys``)
    :param fade_fraction: fraction of training after which the oracle is fully dropped (2/3)
    :param rollout_oracle: let training rollouts act on the faded oracle (default ``False``: zeros,
        the paper's behaviour)
    {hyperparameters}
    :param _init_setup_model: whether to build the networks at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[DeterministicQPolicy]]] = {"MultiInputPolicy": SuphxPolicy}  # type: ignore[assignment]
    legacy_policy_module = "sb3_vlog.baseline.policies"  # where the policy lived before it had its own policies.py

    policy: SuphxPolicy

    def __init__(
        self,
        policy: str | type[SuphxPolicy],
        env: GymEnv | str,
        fade_fraction: float = 2.0 / 3.0,
        rollout_oracle: bool = False,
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
        if not 0 < fade_fraction <= 1:
            raise ValueError(f"fade_fraction must be in (0, 1], got {fade_fraction}.")
        self.fade_fraction = fade_fraction
        self.rollout_oracle = rollout_oracle
        super().__init__(
            policy,
            env,
            _init_setup_model=_init_setup_model,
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

    @property
    def keep_probability(self) -> float:
        """The current probability g that an oracle element is kept."""
        return oracle_keep_probability(1.0 - self._current_progress_remaining, self.fade_fraction)

    def _gates(self, data: OracleReplayBufferSamples) -> dict[str, th.Tensor]:
        g = self.keep_probability
        return {
            key: th.bernoulli(th.full(data.observations[key].shape, g, device=self.device)) for key in self.policy.gated_keys
        }

    def _sample_action(self, learning_starts: int, action_noise: Any = None, n_envs: int = 1) -> tuple[np.ndarray, np.ndarray]:
        if not getattr(self, "rollout_oracle", False):  # the paper: zeros for the oracle when acting
            return super()._sample_action(learning_starts, action_noise, n_envs)
        self.policy.oracle_keep_prob = self.keep_probability  # rollouts see the faded oracle
        try:
            return super()._sample_action(learning_starts, action_noise, n_envs)
        finally:
            self.policy.oracle_keep_prob = None  # predict() outside rollouts: zeros for the oracle

    def train(self, gradient_steps: int, batch_size: int = 128) -> None:
        super().train(gradient_steps, batch_size)
        self.logger.record("train/oracle_keep_probability", self.keep_probability)
