"""The algorithm base of every sb3_vlog value-based method (a subclass of SB3's DQN).

It holds what the methods share and nothing of their losses: the Dict observation contract,
the paper's default hyperparameters, action masks (epsilon-random actions, greedy argmax and the
stored next-state mask for the bootstrap target), the replay-buffer choice and the gradient step.
Each method adds its :meth:`~GuidedDQNBase.value_terms` (its part of the update rule: the Q-values,
the TD target and a regularizer); the TD regression on top is the same for all, online
(:meth:`~GuidedDQNBase.train`) and offline (``sb3_vlog.offline``).
"""

from __future__ import annotations

import contextlib
import io
import json
import pathlib
from collections.abc import Iterable
from typing import Any, ClassVar, NamedTuple, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.save_util import json_to_data
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.dqn import DQN

from sb3_vlog.common.buffers import (
    NEXT_ACTION_MASK_KEY,
    MaskedDictReplayBuffer,
    OracleReplayBufferSamples,
    next_action_masks_of,
)
from sb3_vlog.common.compact_buffer import CompactDictReplayBuffer, compact_buffer_supported
from sb3_vlog.common.guards import check_finite_logs, check_int, check_range
from sb3_vlog.common.masking import check_action_masks, get_action_masks, is_masking_supported, sample_valid_actions
from sb3_vlog.common.oracle import DEFAULT_ORACLE_KEYS, ObservationSplit, normalize_oracle_keys
from sb3_vlog.common.policies import GuidedQPolicy
from sb3_vlog.common.precision import autocast_context, check_precision, resolve_precision
from sb3_vlog.common.save_util import (
    SAVED_CLASS_KEY,
    check_saved_class,
    class_path,
    policy_kwargs_differences,
    read_saved_data,
    save_model_atomically,
)
from sb3_vlog.common.subnormals import check_flush_denormal, flush_subnormals
from sb3_vlog.common.td import double_dqn_target

SelfGuidedDQNBase = TypeVar("SelfGuidedDQNBase", bound="GuidedDQNBase")
_T = TypeVar("_T")

MASK_AWARE_BUFFERS: tuple[type[ReplayBuffer], ...] = (MaskedDictReplayBuffer, CompactDictReplayBuffer)
"""Replay buffers that store the next state's action mask (``store_action_masks`` keyword)."""


PLACEHOLDER = "    {hyperparameters}\n"
"""The docstring line that :func:`document_hyperparameters` fills."""

HYPERPARAMETER_DOCS = """\
    :param learning_rate: learning rate of Adam (1e-4), constant or a schedule of the remaining progress
    :param buffer_size: size of the replay buffer (1,000,000, as SB3's DQN); the paper's replay holds the whole
        run: pass the training budget, as :func:`~sb3_vlog.experiments.runner.run_experiment` does
    :param learning_starts: env steps of uniformly random actions before learning starts (50,000)
    :param batch_size: minibatch size of each gradient step (128)
    :param tau: soft-update coefficient of the target network, in [0, 1] as SB3 (1 = the paper's hard copy, 0 never updates it)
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
    :param flush_denormal: run ``learn()`` with subnormal floats flushed to zero on the CPU (``True``, the
        default), restoring the previous mode after; Adam leaves the moments of zero-gradient weights
        subnormal for good, which made the maze's gradient steps twice as slow (see
        :mod:`sb3_vlog.common.subnormals`). ``False`` leaves torch's mode as it is
    :param stats_window_size: window size for the rollout logging
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments of the policy (see the policy class)
    :param verbose: verbosity level: 0 none, 1 info, 2 debug
    :param seed: seed for the pseudo random generators
    :param device: device (cpu, cuda, ...); ``"auto"`` uses the GPU if there is one
"""
"""The ``:param:`` lines of the DQN hyperparameters every value method takes (4-space indented)."""


def document_hyperparameters(cls: type[_T]) -> type[_T]:
    """
    Fill the ``{hyperparameters}`` line of ``cls``'s docstring with :data:`HYPERPARAMETER_DOCS`,
    so that each algorithm with an explicit signature documents the shared arguments once.
    """
    if cls.__doc__ is None:  # python -OO strips docstrings
        return cls
    if PLACEHOLDER not in cls.__doc__:
        raise ValueError(f"{cls.__name__}'s docstring has no {PLACEHOLDER.strip()!r} line to fill.")
    cls.__doc__ = cls.__doc__.replace(PLACEHOLDER, HYPERPARAMETER_DOCS)
    return cls


class ValueTerms(NamedTuple):
    """
    What one method contributes to a gradient step on a minibatch.

    :param q_values: Q(., a) for every action, (batch, n_actions), with gradient (a distributional
        method: its value distribution, e.g. QR-DQN's quantiles, (batch, n_quantiles, n_actions))
    :param target: the TD target y, (batch, 1), without gradient (None when not asked for;
        QR-DQN: the target quantiles, (batch, n_quantiles))
    :param regularizer: a scalar added to the loss (VLOG: beta * KL; OPD: mu * distillation; else 0)
    :param logs: scalar tensors to log under ``train/<name>``
    """

    q_values: th.Tensor
    target: th.Tensor | None
    regularizer: th.Tensor
    logs: dict[str, th.Tensor]


@document_hyperparameters
class GuidedDQNBase(DQN):
    """
    Base of sb3_vlog's DQN-family algorithms, with the VLOG paper's defaults (App. B).

    :param policy: the policy model to use (``"MultiInputPolicy"`` or a policy class)
    :param env: the environment to learn from: its observation space is a Dict of executor
        keys and oracle keys (see ``oracle_keys``)
    {hyperparameters}
    :param _init_setup_model: whether or not to build the network at the creation of the instance
    """

    policy: GuidedQPolicy  # type: ignore[assignment]
    policy_aliases: ClassVar[dict[str, type[GuidedQPolicy]]] = {}  # type: ignore[assignment]
    seed_batch_supported: ClassVar[bool] = False
    """Whether :class:`~sb3_vlog.common.seed_batch.SeedBatch` trains this class (set on the class itself:
    a subclass that changes the update is refused until it says so)."""

    def __init__(
        self,
        policy: str | type[GuidedQPolicy],
        env: GymEnv | str,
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
        owner = type(self).__name__
        if optimize_memory_usage:
            raise ValueError(
                f"{owner}: optimize_memory_usage=True is not supported: SB3 offers it for non-Dict observations only "
                "(ReplayBuffer), and oracle-guided observations are Dicts. The default replay buffer "
                "(sb3_vlog.common.buffers.CompactDictReplayBuffer) already stores each observation once and "
                "bit-packs binary keys; leave optimize_memory_usage=False."
            )
        if not callable(learning_rate):
            check_range("learning_rate", learning_rate, 0.0, float("inf"), owner, low_open=True)
        buffer_size = check_int("buffer_size", buffer_size, 1, owner)
        learning_starts = check_int("learning_starts", learning_starts, 0, owner)
        batch_size = check_int("batch_size", batch_size, 1, owner)
        check_range("tau", tau, 0.0, 1.0, owner, hint="1 is the hard target copy of the paper, 0 never updates the target.")
        check_range("gamma", gamma, 0.0, 1.0, owner, hint="It is the discount factor.")
        if isinstance(train_freq, tuple):
            if len(train_freq) != 2 or train_freq[1] not in ("step", "episode"):
                raise ValueError(f"{owner}: train_freq must be an int or (n, 'step' | 'episode'), got {train_freq!r}.")
            train_freq = (check_int("train_freq[0]", train_freq[0], 1, owner), train_freq[1])
        else:
            train_freq = check_int("train_freq", train_freq, 1, owner)
        gradient_steps = check_int("gradient_steps", gradient_steps, 1, owner, allowed=(-1,))
        target_update_interval = check_int("target_update_interval", target_update_interval, 1, owner)
        check_range("exploration_fraction", exploration_fraction, 0.0, 1.0, owner)
        check_range("exploration_initial_eps", exploration_initial_eps, 0.0, 1.0, owner, hint="It is a probability.")
        check_range("exploration_final_eps", exploration_final_eps, 0.0, 1.0, owner, hint="It is a probability.")
        if max_grad_norm is not None:
            check_range("max_grad_norm", max_grad_norm, 0.0, float("inf"), owner, low_open=True, hint="None clips nothing.")
        stats_window_size = check_int("stats_window_size", stats_window_size, 1, owner)
        self.oracle_keys = normalize_oracle_keys(oracle_keys)
        self.precision = check_precision(precision, owner)
        self.flush_denormal = check_flush_denormal(flush_denormal, owner)
        self._run_precision = "fp32"  # set by _setup_model (see run_precision)
        setattr(self, SAVED_CLASS_KEY, class_path(type(self)))  # saved: load() refuses a file of another class
        policy_kwargs = dict(policy_kwargs or {})
        if "oracle_keys" in policy_kwargs and normalize_oracle_keys(policy_kwargs["oracle_keys"]) != self.oracle_keys:
            raise ValueError(
                f"oracle_keys={self.oracle_keys} and policy_kwargs['oracle_keys']={policy_kwargs['oracle_keys']} disagree; "
                "set oracle_keys on the algorithm only."
            )
        policy_kwargs["oracle_keys"] = self.oracle_keys
        self.use_action_masks = False
        self._last_action_masks: np.ndarray | None = None
        self.last_train_stats: dict[str, float] = {}
        """The means logged by the last ``train()`` call (e.g. ``"loss"``, ``"kl"``)."""
        super().__init__(
            policy,  # type: ignore[arg-type]
            env,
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
            target_update_interval=target_update_interval,
            exploration_fraction=exploration_fraction,
            exploration_initial_eps=exploration_initial_eps,
            exploration_final_eps=exploration_final_eps,
            max_grad_norm=max_grad_norm,  # type: ignore[arg-type]
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
        )
        if _init_setup_model:
            self._setup_model()

    # ------------------------------------------------------------------ setup
    def _setup_model(self) -> None:
        self.oracle_keys = normalize_oracle_keys(self.oracle_keys)  # saved as a JSON list
        self.split = ObservationSplit.from_space(self.observation_space, self.oracle_keys, owner=type(self).__name__)
        if self.env is not None:
            self.use_action_masks = is_masking_supported(self.env)
        if self.use_action_masks and not isinstance(self.action_space, spaces.Discrete):
            raise ValueError(f"action masks need a Discrete action space, got {self.action_space}.")
        self._choose_replay_buffer()
        super()._setup_model()
        self._run_precision = resolve_precision(self.precision, self.device, type(self).__name__)

    def _choose_replay_buffer(self) -> None:
        """Default to a buffer that stores next-state masks; refuse a custom one that cannot when masks are used."""
        if self.replay_buffer_class is None:
            compact = compact_buffer_supported(self.observation_space) and not self.optimize_memory_usage
            self.replay_buffer_class = CompactDictReplayBuffer if compact else MaskedDictReplayBuffer
        kwargs = dict(self.replay_buffer_kwargs or {})
        if issubclass(self.replay_buffer_class, MASK_AWARE_BUFFERS):
            kwargs["store_action_masks"] = self.use_action_masks
        elif self.use_action_masks:
            raise ValueError(
                f"the env has action masks but replay_buffer_class={self.replay_buffer_class.__name__} cannot store "
                "the next state's mask that the masked target needs; use sb3_vlog.common.buffers.MaskedDictReplayBuffer "
                "(or leave replay_buffer_class=None)."
            )
        self.replay_buffer_kwargs = kwargs

    def _setup_learn(self, *args: Any, **kwargs: Any) -> tuple[int, BaseCallback]:
        self._last_action_masks = None  # the env is reset: masks are read again
        return super()._setup_learn(*args, **kwargs)

    # ----------------------------------------------------------------- acting
    def _current_action_masks(self) -> np.ndarray | None:
        """Masks of the current observations of the training env (None without masks)."""
        if not self.use_action_masks:
            return None
        if self._last_action_masks is None:
            assert self.env is not None
            self._last_action_masks = check_action_masks(get_action_masks(self.env), self.n_envs, self._n_actions)
        return self._last_action_masks

    @property
    def _n_actions(self) -> int:
        assert isinstance(self.action_space, spaces.Discrete)
        return int(self.action_space.n)

    def _sample_action(
        self,
        learning_starts: int,
        action_noise: Any = None,
        n_envs: int = 1,
    ) -> tuple[np.ndarray, np.ndarray]:
        masks = self._current_action_masks()
        if self.num_timesteps < learning_starts:
            if masks is None:
                action = np.array([self.action_space.sample() for _ in range(n_envs)])
            else:
                action = sample_valid_actions(masks)
        else:
            assert self._last_obs is not None, "self._last_obs was not set"
            action, _ = self.predict(self._last_obs, deterministic=False, action_masks=masks)  # type: ignore[arg-type]
        return action, action

    def predict(  # type: ignore[override]
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
        action_masks: np.ndarray | None = None,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """
        Epsilon-greedy action(s) (greedy with ``deterministic=True``), never reading the oracle keys
        (except for methods that act on the oracle, which say so).

        :param observation: a single or vectorized Dict observation, with or without the oracle keys
        :param state: unused (returned as is)
        :param episode_start: unused
        :param deterministic: greedy actions (epsilon = 0), with the policy's deterministic latent
        :param action_masks: valid actions, (n_actions,) or (n_envs, n_actions); the random and the
            greedy actions both respect it
        :return: the action(s) and ``state``
        """
        actions, state = self.policy.predict(observation, state, episode_start, deterministic, action_masks=action_masks)
        if deterministic:
            return actions, state
        return self.explore(actions, action_masks), state

    def explore(self, actions: np.ndarray, action_masks: np.ndarray | None = None) -> np.ndarray:
        """
        Epsilon-greedy on top of greedy ``actions``: each is replaced by a random (valid) action with
        probability ``exploration_rate`` (what ``predict`` does with ``deterministic=False``).

        :param actions: greedy actions, (n,) for a vectorized observation or () for one
        :param action_masks: valid actions, (n_actions,) or (n, n_actions), or None
        :return: the actions, of the same shape
        """
        if self.exploration_rate <= 0:
            return actions
        # the greedy actions already have the batch shape: (n,) for a vectorized observation, () for one
        vectorized = actions.ndim > 0
        n_batch = actions.shape[0] if vectorized else 1
        explore = np.random.random_sample(n_batch) < self.exploration_rate
        if not explore.any():
            return actions
        if action_masks is None:
            random_actions = np.array([self.action_space.sample() for _ in range(n_batch)])
        else:
            random_actions = sample_valid_actions(check_action_masks(action_masks, n_batch, self._n_actions))
        if not vectorized:
            return np.array(random_actions[0])
        return np.where(explore, random_actions, actions)

    def _store_transition(
        self,
        replay_buffer: ReplayBuffer,
        buffer_action: np.ndarray,
        new_obs: np.ndarray | dict[str, np.ndarray],
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        if self.use_action_masks:
            assert self.env is not None
            masks = check_action_masks(get_action_masks(self.env), self.n_envs, self._n_actions)
            for i, info in enumerate(infos):
                next_mask = masks[i]
                if dones[i]:
                    # the env was reset: masks[i] belongs to the new episode. An env can give the
                    # final state's mask as info["action_mask"]; otherwise every action is allowed
                    # in the (truncation-only) bootstrap, a terminal having no bootstrap at all.
                    final = info.get("action_mask")
                    next_mask = np.asarray(final, dtype=bool) if final is not None else np.ones(self._n_actions, bool)
                info[NEXT_ACTION_MASK_KEY] = next_mask
            self._last_action_masks = masks
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)

    # --------------------------------------------------------------- training
    def value_terms(
        self, data: OracleReplayBufferSamples, with_target: bool = True, regularizer_scale: float = 1.0
    ) -> ValueTerms:
        """
        The method's part of a gradient step on ``data``.

        :param data: a minibatch
        :param with_target: compute the TD target (offline behaviour cloning needs none)
        :param regularizer_scale: a factor on the regularizer (behaviour cloning divides VLOG's KL by ``|A|``)
        """
        raise NotImplementedError

    def td_target(self, next_q_online: th.Tensor, next_q_target: th.Tensor, data: OracleReplayBufferSamples) -> th.Tensor:
        """
        The TD target from the next state's online and target-network values: double DQN, masked
        with the next state's action mask. A distributional method overrides it with :meth:`value_loss`.

        :param next_q_online: the online network's values at the next state
        :param next_q_target: the target network's values at the next state
        :param data: the minibatch (rewards, dones, next-state masks)
        """
        masks = next_action_masks_of(data)  # None for SB3's own buffers (DictReplayBuffer, HerReplayBuffer)
        return double_dqn_target(next_q_online, next_q_target, data.rewards, data.dones, self.gamma, masks)

    def value_loss(self, terms: ValueTerms, data: OracleReplayBufferSamples) -> th.Tensor:
        """
        The regression of the value on the TD target: ``mean_batch 0.5 * (Q[a] - y)^2`` on the taken
        action. A distributional method overrides it (e.g. the quantile Huber loss of QR-DQN).
        """
        assert terms.target is not None
        q_taken = terms.q_values.gather(1, data.actions.long())
        return 0.5 * (q_taken - terms.target).pow(2).mean()

    def _after_gradient_step(self, terms: ValueTerms) -> None:
        """Called after each gradient step with its terms (VLOG steps beta here)."""

    def train(self, gradient_steps: int, batch_size: int = 128) -> None:
        """
        ``gradient_steps`` gradient steps on minibatches of the replay buffer (SB3 calls it from
        ``learn``). Each step: :meth:`~sb3_vlog.common.base.GuidedDQNBase.value_terms`, the loss
        :meth:`~sb3_vlog.common.base.GuidedDQNBase.value_loss` plus the terms' regularizer (for VLOG
        ``beta * KL``, Eq. 2) under :meth:`~sb3_vlog.common.base.GuidedDQNBase.autocast`, one
        optimizer step, then ``_after_gradient_step`` (VLOG's beta step, Eq. 3). The means of the
        losses and of the terms' logs go to ``train/<name>`` and ``last_train_stats``.

        :param gradient_steps: how many gradient steps
        :param batch_size: the minibatch size
        """
        self.policy.set_training_mode(True)
        self._update_learning_rate(self._optimizers())
        logs: dict[str, list[th.Tensor]] = {}

        for _ in range(gradient_steps):
            data: OracleReplayBufferSamples = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[assignment,union-attr]
            loss, q_loss, terms = self.step_losses(data)
            self._gradient_step(loss)
            self._after_gradient_step(terms)  # VLOG, Eq. 3: the beta step
            for name, value in {"loss": loss, "q_loss": q_loss, **terms.logs}.items():
                logs.setdefault(name, []).append(value.detach())

        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self._record_means(logs)

    def step_losses(self, data: OracleReplayBufferSamples) -> tuple[th.Tensor, th.Tensor, ValueTerms]:
        """
        The losses of one gradient step on ``data``, under :meth:`autocast`: the terms of
        :meth:`value_terms`, the regression :meth:`value_loss` and the total ``loss = q_loss +
        regularizer`` (VLOG, Eq. 2: ``L = L_Q + beta * KL``). :meth:`train` and the seed batch
        (:class:`~sb3_vlog.common.seed_batch.SeedBatch`, which runs it under ``torch.func.vmap``) both call it.

        :param data: a minibatch
        :return: ``(loss, q_loss, terms)``
        """
        with self.autocast():  # precision="bf16": the networks in bf16, their outputs and the losses in fp32
            terms = self.value_terms(data)
            assert terms.target is not None
            q_loss = self.value_loss(terms, data)  # mean_batch 0.5 * (Q[a] - y)^2 (distributional methods: theirs)
            loss = q_loss + terms.regularizer  # VLOG, Eq. 2: L = L_Q + beta * KL
        return loss, q_loss, terms

    def autocast(self) -> contextlib.AbstractContextManager[Any]:
        """
        The context of a gradient step's forward pass (the backward pass follows its dtypes): bf16
        autocast with ``precision="bf16"`` on a device with bf16 units, else nothing. Online
        (:meth:`train`) and offline (``sb3_vlog.offline``) training both run their losses in it.
        """
        return autocast_context(self._run_precision, self.device)

    @property
    def run_precision(self) -> str:
        """The precision the gradient steps run in: ``precision``, or ``"fp32"`` where the device has no bf16 units."""
        return self._run_precision

    def _optimizers(self) -> list[th.optim.Optimizer]:
        """Every optimizer that follows the learning-rate schedule."""
        return [self.policy.optimizer]

    def _gradient_step(self, loss: th.Tensor) -> None:
        """One step of the policy's optimizer on ``loss`` (clipping only if ``max_grad_norm`` is set)."""
        self.policy.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.max_grad_norm is not None:
            th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
        self.policy.optimizer.step()

    def _record_means(self, values: dict[str, list[th.Tensor]]) -> None:
        """
        Log the mean of each list of scalar tensors under ``train/<name>`` (one device sync) and
        keep them in :attr:`last_train_stats`.

        :raises FloatingPointError: when a mean is NaN or infinite (the loss, the KL, beta, ...): the
            message names the first gradient step where a term went non-finite, and the terms
        """
        names = list(values)
        means = th.stack([th.stack(values[n]).mean() for n in names]).cpu().numpy()
        check_finite_logs(values, means, type(self).__name__, self._n_updates, env_step=self.num_timesteps)
        self.last_train_stats = {name: float(mean) for name, mean in zip(names, means, strict=True)}
        for name, mean in self.last_train_stats.items():
            self.logger.record(f"train/{name}", mean)

    def learn(
        self: SelfGuidedDQNBase,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfGuidedDQNBase:
        """
        Train for ``total_timesteps`` env steps (SB3's ``learn``).

        :raises FloatingPointError: when a training term (loss, KL, beta, ...) becomes NaN or
            infinite; it is checked on the means logged after every ``train()`` call, with no
            extra device synchronisation
        """
        check_int("total_timesteps", total_timesteps, 0, type(self).__name__)
        with flush_subnormals(self.flush_denormal):
            return super().learn(
                total_timesteps=total_timesteps,
                callback=callback,
                log_interval=log_interval,
                tb_log_name=tb_log_name or type(self).__name__,
                reset_num_timesteps=reset_num_timesteps,
                progress_bar=progress_bar,
            )

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_last_action_masks", "split", "_run_precision"]

    def save(
        self,
        path: str | pathlib.Path | io.BufferedIOBase,
        exclude: Iterable[str] | None = None,
        include: Iterable[str] | None = None,
    ) -> None:
        """
        SB3's ``save``, atomic for a path: the zip is written to a temporary file beside ``path`` and
        renamed over it, so a failed save (e.g. a full disk) leaves the previous file loadable.

        :param path: the file (``"model"`` is saved as ``model.zip``, as SB3), or an open binary file
        :param exclude: attributes not to save, besides the default ones
        :param include: attributes to save even if excluded by default
        """
        save_model_atomically(lambda file: super(GuidedDQNBase, self).save(file, exclude, include), path)

    legacy_policy_module: ClassVar[str | None] = None
    """The module of the default policy in files saved before sb3_vlog stored the saving class, when it moved since."""

    @classmethod
    def _expected_policy_module(cls) -> str | None:
        if cls.legacy_policy_module is not None:
            return cls.legacy_policy_module
        policy = cls.policy_aliases.get("MultiInputPolicy")
        return policy.__module__ if policy is not None else None

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfGuidedDQNBase],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfGuidedDQNBase:
        """
        Load a model saved by this class (SB3's ``load``).

        Unlike SB3's ``load``, it first checks which class saved the file and refuses a file saved
        by another class (another sb3_vlog method, or SB3's DQN), naming both. ``policy_kwargs``, when
        given, are compared with the stored ones after adding the stored ``oracle_keys`` (and with
        tuples equal to lists), so the constructor's ``policy_kwargs`` are accepted.

        .. warning::

            A saved model holds cloudpickled entries that run code when loaded (as in SB3): load
            only files you trust.

        :param path: the saved zip, or an open binary file
        :param env: the env to run the loaded model on (``None``: to act only)
        :param device: torch device
        :param custom_objects: objects to use instead of the stored ones (SB3's)
        :param print_system_info: print the system info of the save and of this machine
        :param force_reset: reset the env before training goes on
        :param kwargs: attributes to change when loading (SB3's)
        :raises ValueError: for a file saved by another class, or ``policy_kwargs`` that differ from the stored ones
        """
        data = read_saved_data(path)
        if data is not None:
            name = getattr(path, "name", path) if isinstance(path, io.IOBase) else str(path)
            check_saved_class(cls, data, str(name), cls._expected_policy_module())
            if kwargs.get("policy_kwargs") is not None and "policy_kwargs" in data:
                stored = json_to_data(json.dumps({"policy_kwargs": data["policy_kwargs"]}), custom_objects)["policy_kwargs"]
                stored = {k: v for k, v in dict(stored).items() if k != "device"}  # as SB3, which drops it
                given = dict(kwargs["policy_kwargs"])
                if "oracle_keys" not in given and "oracle_keys" in stored:
                    given["oracle_keys"] = stored["oracle_keys"]  # set by the algorithm, not by the user
                diff = policy_kwargs_differences(given, stored)
                if diff:
                    raise ValueError(
                        f"{name}: the given policy_kwargs differ from the stored ones ({'; '.join(diff)}). load() rebuilds "
                        "the saved networks: leave policy_kwargs out, or give those the model was built with."
                    )
                del kwargs["policy_kwargs"]  # equal: the stored ones are used
        model = super().load(
            path,
            env=env,
            device=device,
            custom_objects=custom_objects,
            print_system_info=print_system_info,
            force_reset=force_reset,
            **kwargs,
        )
        model._after_load(data, kwargs)
        return model

    def _after_load(self, data: dict[str, Any] | None, overrides: dict[str, Any]) -> None:
        """
        Called by :meth:`load` on the loaded model with the file's raw ``data`` entry and the
        attributes given to ``load``: a class fills in options that older files lack (VLOG's
        ``prior_kl_scale``).
        """
