"""SuphxDQN: oracle guiding by oracle dropout (the Suphx-style method of the VLOG paper)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from sb3_vlog.baseline.baseline import BaselineDQN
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
    :param learning_rate: learning rate of Adam (1e-4), constant or a schedule of the remaining progress
    :param buffer_size: size of the replay buffer (1,000,000, as SB3's DQN); the paper's replay holds the whole
        run: pass the training budget, as :func:`~sb3_vlog.experiments.runner.run_experiment` does
    :param learning_starts: env steps of uniformly random actions before learning starts (50,000)
    :param batch_size: minibatch size of each gradient step (128)
    :param tau: soft-update coefficient of the target network (1 = the paper's hard copy)
    :param gamma: discount factor (0.995)
    :param train_freq: update the model every ``train_freq`` steps (4)
    :param gradient_steps: gradient steps after each rollout (1)
    :param replay_buffer_class: replay buffer class; ``None`` picks
        :class:`~sb3_vlog.common.buffers.CompactDictReplayBuffer` (each observation stored once,
        binary keys bit-packed) where the space allows it, else
        :class:`~sb3_vlog.common.buffers.MaskedDictReplayBuffer`; both store next-state action masks.
        SB3's own Dict buffers (``DictReplayBuffer``, ``HerReplayBuffer``) work too, with the
        unmasked target; an env with action masks refuses them (they cannot store the next mask)
    :param replay_buffer_kwargs: keyword arguments of the replay buffer
    :param optimize_memory_usage: SB3's memory-saving replay layout; only ``False`` is accepted
        (SB3 offers it for non-Dict observations only; the default
        :class:`~sb3_vlog.common.buffers.CompactDictReplayBuffer` already stores each observation once)
    :param target_update_interval: env steps between target-network updates (4,000 = 1,000 gradient steps)
    :param exploration_fraction: fraction of training over which epsilon goes from its initial to its final value
    :param exploration_initial_eps: initial epsilon (0.1: the paper's constant epsilon)
    :param exploration_final_eps: final epsilon (0.1)
    :param max_grad_norm: gradient-norm clipping; ``None`` (the paper) clips nothing
    :param oracle_keys: the observation keys only available in training; every other key is executor
    :param precision: ``"fp32"`` (default) or ``"bf16"``: the forward and backward passes of each
        gradient step run under bf16 autocast, the weights, the optimizer state, the TD target and
        the losses staying fp32 (see :mod:`sb3_vlog.common.precision`); several times faster for
        wide layers on a CPU with AMX or AVX-512-BF16 units or a GPU with bf16. Where the device
        has no bf16 units it warns once and runs in fp32. Saved with the model
    :param stats_window_size: window size for the rollout logging
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments of the policy (see the policy class)
    :param verbose: verbosity level: 0 none, 1 info, 2 debug
    :param seed: seed for the pseudo random generators
    :param device: device (cpu, cuda, ...); ``"auto"`` uses the GPU if there is one
    :param _init_setup_model: whether to build the networks at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[DeterministicQPolicy]]] = {"MultiInputPolicy": SuphxPolicy}  # type: ignore[assignment]

    @classmethod
    def _expected_policy_module(cls) -> str | None:
        # Files saved before sb3_vlog stored the saving class name the policy's module of then.
        return "sb3_vlog.baseline.policies"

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
