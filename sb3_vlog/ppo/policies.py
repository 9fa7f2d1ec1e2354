"""Asymmetric actor-critic policies: the actor reads the executor keys, the critic executor + oracle keys.

Both policies are SB3 / sb3-contrib actor-critic policies with two features extractors that are
never shared:

- the actor's (``pi_features_extractor``) is built on the Dict sub-space of the executor keys and
  only ever receives those keys, so the action distribution cannot depend on the oracle;
- the critic's (``vf_features_extractor``) is built on the executor + oracle keys (optionally of its
  own class, e.g. a larger encoder for a simulator state).

Every path of SB3's ``ActorCriticPolicy`` (``forward``, ``evaluate_actions``, ``get_distribution``,
``predict_values``) extracts features through ``BaseModel.extract_features(obs, extractor)``;
:class:`AsymmetricFeaturesMixin` sits between SB3's policy class and ``BasePolicy`` in the method
resolution order and implements that hook: it picks the keys of the extractor's side and
preprocesses them with that side's sub-space. The rest of SB3's and sb3-contrib's policy code runs
unchanged.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.preprocessing import preprocess_obs
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, CombinedExtractor
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_vlog.common.oracle import DEFAULT_ORACLE_KEYS, ObservationSplit

NetArch = list[int] | dict[str, list[int]]


class AsymmetricMlpExtractor(nn.Module):
    """
    The actor's and the critic's hidden layers, each on its own features (of possibly different sizes).

    The counterpart of SB3's ``MlpExtractor`` for two features extractors of different output sizes.

    :param actor_features_dim: size of the actor's features (executor keys)
    :param critic_features_dim: size of the critic's features (executor + oracle keys)
    :param net_arch: hidden sizes, ``dict(pi=[...], vf=[...])`` or one list for both
    :param activation_fn: activation after each hidden layer
    :param device: torch device
    """

    def __init__(
        self,
        actor_features_dim: int,
        critic_features_dim: int,
        net_arch: NetArch,
        activation_fn: type[nn.Module],
        device: th.device | str = "auto",
    ) -> None:
        super().__init__()
        if isinstance(net_arch, dict):
            pi_arch, vf_arch = list(net_arch.get("pi", [])), list(net_arch.get("vf", []))
        else:
            pi_arch, vf_arch = list(net_arch), list(net_arch)
        self.policy_net, self.latent_dim_pi = self._mlp(actor_features_dim, pi_arch, activation_fn)
        self.value_net, self.latent_dim_vf = self._mlp(critic_features_dim, vf_arch, activation_fn)
        if device != "auto":
            self.to(device)

    @staticmethod
    def _mlp(input_dim: int, arch: list[int], activation_fn: type[nn.Module]) -> tuple[nn.Sequential, int]:
        layers: list[nn.Module] = []
        last = input_dim
        for size in arch:
            layers += [nn.Linear(last, size), activation_fn()]
            last = size
        return nn.Sequential(*layers), last

    def forward(self, features: tuple[th.Tensor, th.Tensor]) -> tuple[th.Tensor, th.Tensor]:
        """
        :param features: the actor's and the critic's features
        :return: the actor's and the critic's latents
        """
        pi_features, vf_features = features
        return self.forward_actor(pi_features), self.forward_critic(vf_features)

    def forward_actor(self, features: th.Tensor) -> th.Tensor:
        return self.policy_net(features)

    def forward_critic(self, features: th.Tensor) -> th.Tensor:
        return self.value_net(features)


class AsymmetricFeaturesMixin(BasePolicy):
    """
    The executor / oracle split of an asymmetric actor-critic policy.

    Listed *after* SB3's actor-critic policy class in the bases, so that SB3's calls of
    ``super().extract_features(obs, extractor)`` land in :meth:`extract_features`.
    """

    split: ObservationSplit
    actor_observation_space: spaces.Dict
    critic_observation_space: spaces.Dict
    critic_features_extractor_class: type[BaseFeaturesExtractor] | None
    critic_features_extractor_kwargs: dict[str, Any] | None
    pi_features_extractor: BaseFeaturesExtractor
    vf_features_extractor: BaseFeaturesExtractor
    mlp_extractor: AsymmetricMlpExtractor  # type: ignore[assignment]

    def _init_split(
        self,
        observation_space: spaces.Space,
        oracle_keys: str | tuple[str, ...] | list[str],
        net_arch: NetArch | None,
        hidden_size: int | None,
        critic_features_extractor_class: type[BaseFeaturesExtractor] | None,
        critic_features_extractor_kwargs: dict[str, Any] | None,
        share_features_extractor: bool,
    ) -> NetArch | None:
        """Validate the space and the arguments (before SB3's ``__init__``); return the net_arch to use."""
        owner = type(self).__name__
        self.split = ObservationSplit.from_space(observation_space, oracle_keys, owner=owner)
        assert isinstance(observation_space, spaces.Dict)
        if share_features_extractor:
            raise ValueError(
                f"{owner}: share_features_extractor=True is not possible, the actor reads the executor keys "
                f"{list(self.split.executor_keys)} and the critic also the oracle keys {list(self.split.oracle_keys)}."
            )
        if hidden_size is not None and hidden_size < 1:
            raise ValueError(f"hidden_size must be >= 1, got {hidden_size}.")
        self.hidden_size = hidden_size
        self.actor_observation_space = self.split.executor_space(observation_space)
        self.critic_observation_space = self.split.subspace(observation_space, self.split.all_keys)
        self.critic_features_extractor_class = critic_features_extractor_class
        self.critic_features_extractor_kwargs = critic_features_extractor_kwargs
        if net_arch is None and hidden_size is not None:
            return dict(pi=[hidden_size, hidden_size], vf=[hidden_size, hidden_size])
        return net_arch

    @property
    def oracle_keys(self) -> tuple[str, ...]:
        """The keys only the critic reads."""
        return self.split.oracle_keys

    def make_features_extractor(self) -> BaseFeaturesExtractor:
        """The actor's features extractor, on the executor keys (SB3 calls this for ``features_extractor``)."""
        return self.features_extractor_class(self.actor_observation_space, **self.features_extractor_kwargs)

    def make_critic_features_extractor(self) -> BaseFeaturesExtractor:
        """
        The critic's features extractor, on the executor + oracle keys: of
        ``critic_features_extractor_class`` when given (with ``critic_features_extractor_kwargs``),
        else of the actor's class and keyword arguments.
        """
        if self.critic_features_extractor_class is None:
            return self.features_extractor_class(self.critic_observation_space, **self.features_extractor_kwargs)
        return self.critic_features_extractor_class(
            self.critic_observation_space, **(self.critic_features_extractor_kwargs or {})
        )

    def _prepare_asymmetric_build(self) -> None:
        """Replace SB3's second extractor (built on the executor keys) by the critic's, before ``_build``."""
        self.pi_features_extractor = self.features_extractor
        self.vf_features_extractor = self.make_critic_features_extractor()

    def _make_asymmetric_mlp_extractor(self, net_arch: NetArch, activation_fn: type[nn.Module]) -> AsymmetricMlpExtractor:
        return AsymmetricMlpExtractor(
            self.pi_features_extractor.features_dim,
            self.vf_features_extractor.features_dim,
            net_arch,
            activation_fn,
            device=self.device,
        )

    def extract_features(self, obs: PyTorchObs, features_extractor: BaseFeaturesExtractor) -> th.Tensor:  # type: ignore[override]
        """
        Preprocess the keys of ``features_extractor``'s side and run it: the executor keys for the
        actor's extractor, executor + oracle keys for the critic's.

        :param obs: a Dict observation batch (the oracle keys may be absent for the actor)
        :param features_extractor: ``pi_features_extractor`` or ``vf_features_extractor``
        :return: the features
        """
        if features_extractor is self.vf_features_extractor:
            space = self.critic_observation_space
        elif features_extractor is self.pi_features_extractor:
            space = self.actor_observation_space
        else:
            raise ValueError(f"{type(self).__name__}: unknown features extractor {type(features_extractor).__name__}.")
        assert isinstance(obs, dict)
        inputs = self.split.select(obs, tuple(space.spaces))
        preprocessed = preprocess_obs(inputs, space, normalize_images=self.normalize_images)  # type: ignore[arg-type]
        return features_extractor(preprocessed)

    def actor_latent(self, obs: PyTorchObs) -> th.Tensor:
        """
        The actor's last hidden layer, from the executor keys only: what its action distribution
        reads (e.g. for a PCA of what the actor has learned; the oracle keys may be absent).

        :param obs: a Dict observation batch, as tensors
        :return: the actor's latent, one row per observation
        """
        features = AsymmetricFeaturesMixin.extract_features(self, obs, self.pi_features_extractor)
        return self.mlp_extractor.forward_actor(features)

    def acting_observation(self, observation: Any) -> dict[str, Any]:
        """
        The executor part of an observation for ``predict`` (the oracle keys, if present, are dropped).

        :raises ValueError: if the observation is not a Dict or lacks an executor key
        """
        if not isinstance(observation, dict):
            raise ValueError(
                f"{type(self).__name__}.predict needs a Dict observation with keys {list(self.split.executor_keys)}, "
                f"got {type(observation).__name__}."
            )
        return self.split.executor(observation)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                oracle_keys=self.oracle_keys,
                critic_features_extractor_class=self.critic_features_extractor_class,
                critic_features_extractor_kwargs=self.critic_features_extractor_kwargs,
            )
        )
        return data


class AsymmetricActorCriticPolicy(ActorCriticPolicy, AsymmetricFeaturesMixin):  # type: ignore[misc]
    """
    SB3's actor-critic policy with an actor on the executor keys and a critic on executor + oracle keys.

    :param observation_space: the env's Dict observation space (executor keys + oracle keys)
    :param action_space: any action space of SB3's PPO (``Box``, ``Discrete``, ``MultiDiscrete``, ``MultiBinary``)
    :param lr_schedule: learning-rate schedule
    :param oracle_keys: the keys only the critic reads; every other key is executor
    :param net_arch: hidden sizes of the actor and critic, ``dict(pi=[...], vf=[...])`` or one list
        for both (default ``dict(pi=[64, 64], vf=[64, 64])``, SB3's)
    :param hidden_size: when ``net_arch`` is None, two hidden layers of this size on each side
        (the ``hidden_size`` of sb3_vlog's per-environment defaults); ``None`` keeps SB3's default
    :param activation_fn: activation function (Tanh, SB3's default)
    :param ortho_init: orthogonal initialisation (SB3's)
    :param use_sde: generalised State-Dependent Exploration (continuous actions)
    :param log_std_init: initial log standard deviation of the Gaussian actions
    :param full_std: gSDE: (n_features x n_actions) std parameters instead of (n_features,)
    :param use_expln: gSDE: ``expln()`` instead of ``exp()`` for a positive std
    :param squash_output: gSDE: squash the actions with tanh
    :param features_extractor_class: the actor's features extractor, built on the executor keys
        (default SB3's ``CombinedExtractor``); also the critic's unless ``critic_features_extractor_class`` is set
    :param features_extractor_kwargs: its keyword arguments
    :param critic_features_extractor_class: the critic's features extractor class, built on the
        executor + oracle keys; ``None`` uses ``features_extractor_class`` (with its keyword arguments)
    :param critic_features_extractor_kwargs: the critic's extractor's keyword arguments
    :param share_features_extractor: must be False (the two sides read different keys)
    :param normalize_images: divide image observations by 255 (SB3's convention)
    :param optimizer_class: the optimizer (Adam)
    :param optimizer_kwargs: its keyword arguments, excluding the learning rate
    """

    mlp_extractor: AsymmetricMlpExtractor  # type: ignore[assignment]

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        oracle_keys: str | tuple[str, ...] | list[str] = DEFAULT_ORACLE_KEYS,
        net_arch: NetArch | None = None,
        hidden_size: int | None = None,
        activation_fn: type[nn.Module] = nn.Tanh,
        ortho_init: bool = True,
        use_sde: bool = False,
        log_std_init: float = 0.0,
        full_std: bool = True,
        use_expln: bool = False,
        squash_output: bool = False,
        features_extractor_class: type[BaseFeaturesExtractor] = CombinedExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        critic_features_extractor_class: type[BaseFeaturesExtractor] | None = None,
        critic_features_extractor_kwargs: dict[str, Any] | None = None,
        share_features_extractor: bool = False,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ) -> None:
        net_arch = self._init_split(
            observation_space,
            oracle_keys,
            net_arch,
            hidden_size,
            critic_features_extractor_class,
            critic_features_extractor_kwargs,
            share_features_extractor,
        )
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch=net_arch,
            activation_fn=activation_fn,
            ortho_init=ortho_init,
            use_sde=use_sde,
            log_std_init=log_std_init,
            full_std=full_std,
            use_expln=use_expln,
            squash_output=squash_output,
            features_extractor_class=features_extractor_class,
            features_extractor_kwargs=features_extractor_kwargs,
            share_features_extractor=False,
            normalize_images=normalize_images,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
        )

    def _build(self, lr_schedule: Schedule) -> None:
        self._prepare_asymmetric_build()
        super()._build(lr_schedule)

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = self._make_asymmetric_mlp_extractor(self.net_arch, self.activation_fn)

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """
        The action(s) of the actor; the oracle keys, if present, are never read.

        :param observation: a single or vectorized Dict observation, with or without the oracle keys
        :param state: unused (no recurrent policy), returned as is
        :param episode_start: unused
        :param deterministic: the distribution's mode instead of a sample
        :return: the action(s) and ``state``
        """
        return super().predict(self.acting_observation(observation), state, episode_start, deterministic)


class MaskableAsymmetricActorCriticPolicy(MaskableActorCriticPolicy, AsymmetricFeaturesMixin):  # type: ignore[misc]
    """
    sb3-contrib's maskable actor-critic policy with an actor on the executor keys and a critic on
    executor + oracle keys. Arguments as :class:`AsymmetricActorCriticPolicy`, without the
    continuous-action ones (sb3-contrib's masks need a ``Discrete``, ``MultiDiscrete`` or
    ``MultiBinary`` action space).
    """

    mlp_extractor: AsymmetricMlpExtractor  # type: ignore[assignment]

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        oracle_keys: str | tuple[str, ...] | list[str] = DEFAULT_ORACLE_KEYS,
        net_arch: NetArch | None = None,
        hidden_size: int | None = None,
        activation_fn: type[nn.Module] = nn.Tanh,
        ortho_init: bool = True,
        features_extractor_class: type[BaseFeaturesExtractor] = CombinedExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        critic_features_extractor_class: type[BaseFeaturesExtractor] | None = None,
        critic_features_extractor_kwargs: dict[str, Any] | None = None,
        share_features_extractor: bool = False,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ) -> None:
        net_arch = self._init_split(
            observation_space,
            oracle_keys,
            net_arch,
            hidden_size,
            critic_features_extractor_class,
            critic_features_extractor_kwargs,
            share_features_extractor,
        )
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch=net_arch,
            activation_fn=activation_fn,
            ortho_init=ortho_init,
            features_extractor_class=features_extractor_class,
            features_extractor_kwargs=features_extractor_kwargs,
            share_features_extractor=False,
            normalize_images=normalize_images,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
        )

    def _build(self, lr_schedule: Schedule) -> None:
        self._prepare_asymmetric_build()
        super()._build(lr_schedule)

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = self._make_asymmetric_mlp_extractor(self.net_arch, self.activation_fn)

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
        action_masks: np.ndarray | None = None,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """
        The action(s) of the actor among the valid ones; the oracle keys, if present, are never read.

        :param observation: a single or vectorized Dict observation, with or without the oracle keys
        :param state: unused, returned as is
        :param episode_start: unused
        :param deterministic: the most probable valid action instead of a sample
        :param action_masks: valid actions (sb3-contrib's convention); ``None`` allows every action
        :return: the action(s) and ``state``
        """
        return super().predict(self.acting_observation(observation), state, episode_start, deterministic, action_masks)


MultiInputPolicy = AsymmetricActorCriticPolicy
MaskableMultiInputPolicy = MaskableAsymmetricActorCriticPolicy
