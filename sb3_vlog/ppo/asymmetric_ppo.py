"""AsymmetricPPO: PPO whose critic reads the oracle keys and whose actor reads the executor keys only.

Asymmetric actor-critic (Pinto et al., *Asymmetric Actor Critic for Image-Based Robot Learning*,
RSS 2018): the value function is only needed in training, so it may read privileged information
(the simulator state, the opponents' hands); the policy, which is deployed, reads what the agent
will have. PPO's update is unchanged: the advantages come from the critic's values, the clipped
surrogate from the actor's log-probabilities.
"""

from __future__ import annotations

import io
import pathlib
import warnings
from collections.abc import Iterable
from typing import Any, ClassVar, TypeVar

from sb3_contrib import MaskablePPO
from stable_baselines3 import PPO
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv

from sb3_vlog.common.masking import is_masking_supported
from sb3_vlog.common.oracle import DEFAULT_ORACLE_KEYS, ObservationSplit, normalize_oracle_keys
from sb3_vlog.common.save_util import save_model_atomically
from sb3_vlog.common.subnormals import check_flush_denormal, flush_subnormals
from sb3_vlog.ppo.policies import (
    AsymmetricActorCriticPolicy,
    MaskableAsymmetricActorCriticPolicy,
    MaskableMultiInputPolicy,
    MultiInputPolicy,
)

SelfAsymmetric = TypeVar("SelfAsymmetric", bound="AsymmetricOnPolicyMixin")


class AsymmetricOnPolicyMixin(OnPolicyAlgorithm):
    """
    The oracle contract of the asymmetric on-policy algorithms: ``oracle_keys`` on the algorithm,
    passed to the policy, the Dict space validated with VLOGDQN's errors, and ``buffer_size`` accepted
    and ignored (see :class:`AsymmetricPPO`).

    :param policy: the policy (``"MultiInputPolicy"`` or a class)
    :param env: the environment
    :param oracle_keys: the observation keys only the critic reads
    :param buffer_size: ignored (an on-policy rollout holds ``n_steps * n_envs`` transitions)
    :param flush_denormal: run ``learn()`` with subnormal floats flushed to zero on the CPU (as the
        DQN family; see :mod:`sb3_vlog.common.subnormals`)
    :param kwargs: the algorithm's other arguments
    """

    def __init__(
        self,
        policy: str | type[BasePolicy],
        env: GymEnv | str,
        oracle_keys: str | tuple[str, ...] | list[str] = DEFAULT_ORACLE_KEYS,
        buffer_size: int | None = None,
        flush_denormal: bool = True,
        **kwargs: Any,
    ) -> None:
        self.oracle_keys = normalize_oracle_keys(oracle_keys)
        self.flush_denormal = check_flush_denormal(flush_denormal, type(self).__name__)
        policy_kwargs = dict(kwargs.pop("policy_kwargs", None) or {})
        if "oracle_keys" in policy_kwargs and normalize_oracle_keys(policy_kwargs["oracle_keys"]) != self.oracle_keys:
            raise ValueError(
                f"oracle_keys={self.oracle_keys} and policy_kwargs['oracle_keys']={policy_kwargs['oracle_keys']} disagree; "
                "set oracle_keys on the algorithm only."
            )
        policy_kwargs["oracle_keys"] = self.oracle_keys
        del buffer_size  # the rollout buffer's size is n_steps * n_envs
        super().__init__(policy, env, policy_kwargs=policy_kwargs, **kwargs)  # type: ignore[arg-type]

    def _setup_model(self) -> None:
        self.oracle_keys = normalize_oracle_keys(self.oracle_keys)  # saved as a JSON list
        self.split = ObservationSplit.from_space(self.observation_space, self.oracle_keys, owner=type(self).__name__)
        self._check_action_masks()
        super()._setup_model()

    def _check_action_masks(self) -> None:
        """Hook: what to do when the env has action masks."""

    def learn(self: SelfAsymmetric, *args: Any, **kwargs: Any) -> SelfAsymmetric:
        """SB3's ``learn`` (with the arguments of the algorithm it extends), under ``flush_denormal``."""
        with flush_subnormals(self.flush_denormal):
            return super().learn(*args, **kwargs)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "split"]

    def save(
        self,
        path: str | pathlib.Path | io.BufferedIOBase,
        exclude: Iterable[str] | None = None,
        include: Iterable[str] | None = None,
    ) -> None:
        """SB3's ``save``, atomic for a path (see :func:`~sb3_vlog.common.save_util.save_model_atomically`)."""
        save_model_atomically(lambda file: super(AsymmetricOnPolicyMixin, self).save(file, exclude, include), path)


class AsymmetricPPO(AsymmetricOnPolicyMixin, PPO):
    """
    Proximal Policy Optimization with an asymmetric actor-critic: the value network reads the
    executor + oracle keys, the policy network the executor keys only, each through its own
    features extractor. ``predict`` never reads the oracle keys, so a trained model acts from the
    executor observation alone.

    Any action space of SB3's PPO works (``Box`` included). For action masks (Mahjong) use
    :class:`MaskableAsymmetricPPO`.

    :param policy: ``"MultiInputPolicy"`` or an :class:`~sb3_vlog.ppo.policies.AsymmetricActorCriticPolicy`
        (sub)class; ``policy_kwargs`` sets the actor's ``features_extractor_class`` and the critic's
        ``critic_features_extractor_class``, ``net_arch`` or ``hidden_size``
    :param env: the environment (Dict observations: executor keys + ``oracle_keys``)
    :param oracle_keys: the observation keys only the critic reads; every other key is executor
    :param buffer_size: not used: the rollout buffer of an on-policy method holds
        ``n_steps * n_envs`` transitions. Accepted (and ignored) so that code building every
        sb3_vlog method with the DQN family's ``buffer_size`` builds this one too; set ``n_steps``.
    :param flush_denormal: run ``learn()`` with subnormal floats flushed to zero on the CPU (``True``,
        the default), restoring the previous mode after (see :mod:`sb3_vlog.common.subnormals`)
    :param kwargs: SB3's PPO hyperparameters with SB3's defaults (``learning_rate=3e-4``,
        ``n_steps=2048``, ``batch_size=64``, ``n_epochs=10``, ``gamma=0.99``, ``gae_lambda=0.95``,
        ``clip_range=0.2``, ``ent_coef=0.0``, ``vf_coef=0.5``, ``max_grad_norm=0.5``, ``use_sde``,
        ``target_kl``, ``tensorboard_log``, ``policy_kwargs``, ``verbose``, ``seed``, ``device``, ...)
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MultiInputPolicy": MultiInputPolicy}
    policy: AsymmetricActorCriticPolicy

    def _check_action_masks(self) -> None:
        if self.env is not None and is_masking_supported(self.env):
            warnings.warn(
                f"the env has action masks (action_masks()), which {type(self).__name__} does not use: it may "
                "choose invalid actions. Use sb3_vlog.ppo.MaskableAsymmetricPPO for masked envs.",
                UserWarning,
                stacklevel=2,
            )


class MaskableAsymmetricPPO(AsymmetricOnPolicyMixin, MaskablePPO):
    """
    sb3-contrib's MaskablePPO with an asymmetric actor-critic: invalid actions (the env's
    ``action_masks()``, sb3-contrib's convention) get zero probability, the value network reads the
    executor + oracle keys and the policy network the executor keys only. ``predict(obs,
    action_masks=...)`` never reads the oracle keys.

    :param policy: ``"MultiInputPolicy"`` or a
        :class:`~sb3_vlog.ppo.policies.MaskableAsymmetricActorCriticPolicy` (sub)class
    :param env: the environment (Dict observations: executor keys + ``oracle_keys``; ``action_masks()``)
    :param oracle_keys: the observation keys only the critic reads; every other key is executor
    :param buffer_size: not used (as in :class:`AsymmetricPPO`)
    :param flush_denormal: as in :class:`AsymmetricPPO`
    :param kwargs: sb3-contrib's MaskablePPO hyperparameters with its defaults (as PPO's, without gSDE)
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MultiInputPolicy": MaskableMultiInputPolicy}
    policy: MaskableAsymmetricActorCriticPolicy  # type: ignore[assignment]


__all__ = [
    "AsymmetricOnPolicyMixin",
    "AsymmetricPPO",
    "MaskableAsymmetricPPO",
]
