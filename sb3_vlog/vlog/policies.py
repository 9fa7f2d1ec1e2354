"""Policies of VLOGDQN: prior and posterior encoders meeting in a Gaussian latent, one dueling decoder."""

from __future__ import annotations

from typing import Any, ClassVar, Literal

import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, CombinedExtractor
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_vlog.common.latent import DiagGaussian, GaussianLatentHead
from sb3_vlog.common.oracle import DEFAULT_ORACLE_KEYS
from sb3_vlog.common.policies import GuidedQNetwork, GuidedQPolicy, warn_input_scale
from sb3_vlog.common.torch_layers import DuelingDecoder

PosteriorInput = Literal["oracle", "executor"]
DeterministicLatent = Literal["mean", "sample"]


class VLOGQNetwork(GuidedQNetwork):
    """
    One set of VLOG weights (paper Fig. 1, App. C).

    - prior p(z|x): executor encoder -> Linear(hidden)+ReLU -> (mu, log_sigma)
    - posterior q(z|x_hat): the same structure with its own weights on ``posterior_keys``
    - decoder: z -> dueling Q, shared by both

    :param observation_space: the full Dict observation space
    :param action_space: Discrete action space
    :param prior_keys: keys read by the prior (the executor keys)
    :param posterior_keys: keys read by the posterior (executor + oracle, or executor only for the ablation)
    :param prior_encoder: features extractor of the prior
    :param posterior_encoder: features extractor of the posterior
    :param hidden_size: hidden size of the latent heads
    :param latent_dim: d_z
    :param decoder: the dueling decoder
    :param deterministic_latent: what ``deterministic=True`` acting uses: the prior mean or a sample
    :param normalize_images: SB3's image normalisation
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Discrete,
        prior_keys: tuple[str, ...],
        posterior_keys: tuple[str, ...],
        prior_encoder: BaseFeaturesExtractor,
        posterior_encoder: BaseFeaturesExtractor,
        hidden_size: int,
        latent_dim: int,
        decoder: DuelingDecoder,
        deterministic_latent: DeterministicLatent = "mean",
        normalize_images: bool = True,
    ) -> None:
        super().__init__(observation_space, action_space, normalize_images=normalize_images)
        self.prior_keys = prior_keys
        self.posterior_keys = posterior_keys
        self.prior_encoder = prior_encoder
        self.posterior_encoder = posterior_encoder
        self.prior_head = GaussianLatentHead(prior_encoder.features_dim, hidden_size, latent_dim)
        self.posterior_head = GaussianLatentHead(posterior_encoder.features_dim, hidden_size, latent_dim)
        self.hidden_size = hidden_size
        self.latent_dim = latent_dim
        self.decoder = decoder
        self.deterministic_latent = deterministic_latent

    def _get_constructor_parameters(self) -> dict[str, Any]:
        # what SB3's save() stores to rebuild the network alone (the modules pickled whole, see GuidedQNetwork)
        return dict(
            observation_space=self.observation_space,
            action_space=self.action_space,
            prior_keys=self.prior_keys,
            posterior_keys=self.posterior_keys,
            prior_encoder=self.prior_encoder,
            posterior_encoder=self.posterior_encoder,
            hidden_size=self.hidden_size,
            latent_dim=self.latent_dim,
            decoder=self.decoder,
            deterministic_latent=self.deterministic_latent,
            normalize_images=self.normalize_images,
        )

    @property
    def acting_input_keys(self) -> tuple[str, ...]:
        """The keys read when acting: the prior's (executor) keys."""
        return self.prior_keys

    def prior(self, obs: PyTorchObs) -> DiagGaussian:
        """p(z | x) from the executor keys of ``obs``."""
        return self.prior_head(self.encode(obs, self.prior_keys, self.prior_encoder))

    def posterior(self, obs: PyTorchObs) -> DiagGaussian:
        """q(z | x_hat) from the posterior keys of ``obs``."""
        return self.posterior_head(self.encode(obs, self.posterior_keys, self.posterior_encoder))

    def acting_q_values(self, obs: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        """Q from the prior alone: z = prior mean (deterministic, ``deterministic_latent="mean"``) or z ~ p(z|x)."""
        prior = self.prior(obs)
        z = prior.mean if deterministic and self.deterministic_latent == "mean" else prior.rsample()
        return self.decoder(z)


class VLOGPolicy(GuidedQPolicy):
    """
    Policy of :class:`~sb3_vlog.VLOGDQN`.

    :param observation_space: the env's Dict observation space (executor + oracle keys)
    :param action_space: a Discrete action space
    :param lr_schedule: learning-rate schedule
    :param oracle_keys: the oracle keys; every other key is executor
    :param net_arch: hidden sizes of the decoder (default ``[hidden_size, hidden_size]``)
    :param hidden_size: hidden size of the latent heads (256 for Maze/MinAtar, 1024 for Mahjong)
    :param latent_dim: d_z, default ``hidden_size // 2`` (the paper)
    :param activation_fn: activation of the decoder
    :param features_extractor_class: the prior's encoder (default SB3's ``CombinedExtractor``)
    :param features_extractor_kwargs: its keyword arguments
    :param posterior_features_extractor_class: the posterior's encoder (default: the prior's class)
    :param posterior_features_extractor_kwargs: its keyword arguments (default: the prior's)
    :param posterior_input: ``"oracle"``: the posterior reads executor + oracle keys (VLOG);
        ``"executor"``: it reads the executor keys only, with its own weights (the paper's
        VLOG-no-oracle ablation)
    :param deterministic_latent: what ``predict(..., deterministic=True)`` does with the latent:
        ``"mean"`` (default) acts on the prior mean, so deterministic predictions are reproducible;
        ``"sample"`` draws z ~ p(z|x) as the authors do in greedy evaluation.
        ``deterministic=False`` always samples.
    :param normalize_images: divide image observations by 255 (SB3's convention)
    :param optimizer_class: the optimizer (Adam)
    :param optimizer_kwargs: its keyword arguments, excluding the learning rate
    """

    q_net: VLOGQNetwork
    q_net_target: VLOGQNetwork
    q_net_class: ClassVar[type[VLOGQNetwork]] = VLOGQNetwork
    """The network class built by :meth:`make_q_net` (a subclass may change what acting reads, e.g. quantiles)."""

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        oracle_keys: tuple[str, ...] | list[str] | str = DEFAULT_ORACLE_KEYS,
        net_arch: list[int] | None = None,
        hidden_size: int = 256,
        latent_dim: int | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        features_extractor_class: type[BaseFeaturesExtractor] = CombinedExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        posterior_features_extractor_class: type[BaseFeaturesExtractor] | None = None,
        posterior_features_extractor_kwargs: dict[str, Any] | None = None,
        posterior_input: PosteriorInput = "oracle",
        deterministic_latent: DeterministicLatent = "mean",
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ) -> None:
        if posterior_input not in ("oracle", "executor"):
            raise ValueError(
                f"posterior_input must be 'oracle' (VLOG) or 'executor' (VLOG-no-oracle), got {posterior_input!r}."
            )
        if deterministic_latent not in ("mean", "sample"):
            raise ValueError(f"deterministic_latent must be 'mean' or 'sample', got {deterministic_latent!r}.")
        self.latent_dim = hidden_size // 2 if latent_dim is None else latent_dim
        if self.latent_dim < 1:
            raise ValueError(f"latent_dim must be >= 1, got {self.latent_dim} (hidden_size={hidden_size}).")
        self.posterior_input = posterior_input
        self.deterministic_latent = deterministic_latent
        self.posterior_features_extractor_class = posterior_features_extractor_class
        self.posterior_features_extractor_kwargs = posterior_features_extractor_kwargs
        if isinstance(observation_space, spaces.Dict):
            warn_input_scale(observation_space, type(self).__name__, normalize_images)
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            oracle_keys=oracle_keys,
            net_arch=net_arch,
            hidden_size=hidden_size,
            activation_fn=activation_fn,
            features_extractor_class=features_extractor_class,
            features_extractor_kwargs=features_extractor_kwargs,
            normalize_images=normalize_images,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
        )

    @property
    def posterior_keys(self) -> tuple[str, ...]:
        """The keys the posterior reads."""
        return self.split.all_keys if self.posterior_input == "oracle" else self.split.executor_keys

    def make_q_net(self) -> VLOGQNetwork:
        assert isinstance(self.observation_space, spaces.Dict) and isinstance(self.action_space, spaces.Discrete)
        post_cls = self.posterior_features_extractor_class or self.features_extractor_class
        post_kwargs = (
            self.posterior_features_extractor_kwargs
            if self.posterior_features_extractor_kwargs is not None
            else self.features_extractor_kwargs
        )
        net = self.q_net_class(
            self.observation_space,
            self.action_space,
            prior_keys=self.split.executor_keys,
            posterior_keys=self.posterior_keys,
            prior_encoder=self.make_encoder(self.split.executor_keys),
            posterior_encoder=self.make_encoder(self.posterior_keys, post_cls, post_kwargs),
            hidden_size=self.hidden_size,
            latent_dim=self.latent_dim,
            decoder=self.make_decoder(self.latent_dim),
            deterministic_latent=self.deterministic_latent,
            normalize_images=self.normalize_images,
        )
        return net.to(self.device)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                latent_dim=self.latent_dim,
                posterior_features_extractor_class=self.posterior_features_extractor_class,
                posterior_features_extractor_kwargs=self.posterior_features_extractor_kwargs,
                posterior_input=self.posterior_input,
                deterministic_latent=self.deterministic_latent,
            )
        )
        return data


MlpPolicy = VLOGPolicy
MultiInputPolicy = VLOGPolicy
