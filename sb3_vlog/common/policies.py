"""The policy base shared by every sb3_vlog algorithm.

A policy owns the executor/oracle split: :meth:`GuidedQPolicy.predict` takes a Dict observation
(single or vectorized) with or without the oracle keys, keeps only the keys the policy acts on
(``acting_keys``), applies the action mask and returns the greedy action. Subclasses build the
online and target Q networks (``q_net`` / ``q_net_target``, as SB3's ``DQNPolicy``).
"""

from __future__ import annotations

import warnings
from abc import abstractmethod
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BaseModel, BasePolicy
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, CombinedExtractor
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_vlog.common.guards import check_finite_observation
from sb3_vlog.common.latent import DeterministicLatentHead
from sb3_vlog.common.masking import apply_action_mask, check_action_masks
from sb3_vlog.common.oracle import DEFAULT_ORACLE_KEYS, ObservationSplit
from sb3_vlog.common.torch_layers import DuelingDecoder, check_encoder_inputs

GYM_API_HINT = (
    "You have passed a tuple to predict() instead of a Dict observation. You are probably mixing Gym API with "
    "SB3 VecEnv API: `obs, info = env.reset()` (Gym) vs `obs = vec_env.reset()` (SB3 VecEnv). See "
    "https://github.com/DLR-RM/stable-baselines3/issues/1694 and "
    "https://stable-baselines3.readthedocs.io/en/master/guide/vec_envs.html#vecenv-api-vs-gym-api"
)
"""SB3's message for ``predict((obs, info))``."""


def check_dict_observation(observation: Any, owner: str, keys: tuple[str, ...]) -> None:
    """
    :raises ValueError: with SB3's "mixing Gym API" hint for an ``(obs, info)`` tuple, or naming
        the needed keys for anything else that is not a Dict
    """
    if isinstance(observation, tuple) and len(observation) == 2 and isinstance(observation[1], dict):
        raise ValueError(GYM_API_HINT)
    if not isinstance(observation, dict):
        raise ValueError(f"{owner}.predict needs a Dict observation with keys {list(keys)}, got {type(observation).__name__}.")


INPUT_SCALE_LIMIT = 100.0
"""Box keys whose finite bounds exceed this in absolute value (after SB3's image scaling) get a warning."""


def warn_input_scale(observation_space: spaces.Dict, owner: str, normalize_images: bool = True) -> list[str]:
    """
    Warn about observation keys far from unit scale: a ``Box`` with finite bounds beyond
    :data:`INPUT_SCALE_LIMIT` that SB3's preprocessing does not rescale (images are divided by 255
    when ``normalize_images``). Unbounded keys cannot be judged and are not reported.

    :param observation_space: the Dict observation space
    :param owner: the policy's name (for the message)
    :param normalize_images: whether image keys are divided by 255
    :return: the keys warned about
    """
    keys = []
    for key, space in observation_space.spaces.items():
        if not isinstance(space, spaces.Box) or (normalize_images and is_image_space(space, check_channels=False)):
            continue
        bounds = np.concatenate([np.ravel(space.low), np.ravel(space.high)]).astype(np.float64)
        finite = bounds[np.isfinite(bounds)]
        if finite.size and float(np.abs(finite).max()) > INPUT_SCALE_LIMIT:
            keys.append(key)
    if keys:
        warnings.warn(
            f"{owner}: observation key(s) {keys} have bounds beyond +-{INPUT_SCALE_LIMIT:g} and are fed to the networks "
            "unscaled. VLOG's Gaussian latent expects inputs of about unit scale (log-sigma is bounded to [-20, 2], so "
            "training stays finite, but it learns slowly); scale them to about [-1, 1] or [0, 1] (e.g. divide by the "
            "space bounds in a wrapper, or use VecNormalize).",
            stacklevel=3,
        )
    return keys


_FUSED_ADAM: dict[str, bool] = {}


def fused_adam_supported(device: th.device | str) -> bool:
    """Whether ``torch.optim.Adam(..., fused=True)`` can run on ``device`` with the installed torch."""
    kind = th.device(device).type
    if kind not in _FUSED_ADAM:
        try:
            th.optim.Adam([th.zeros(1, device=kind, requires_grad=True)], fused=True)
            _FUSED_ADAM[kind] = True
        except (RuntimeError, ValueError, TypeError):
            _FUSED_ADAM[kind] = False
    return _FUSED_ADAM[kind]


class GuidedQNetwork(BaseModel):
    """
    One set of weights (online or target) of an oracle-guided Q network.

    Subclasses implement :meth:`acting_q_values`, the Q-values used to act from the observation
    keys the policy acts on, and :attr:`acting_input_keys`, the keys these read.

    As SB3's DQN ``q_net``, a network is a standalone policy: :meth:`predict` gives greedy
    actions (plus action masks), and SB3's ``save`` / ``load`` (``q_net.save(path)``,
    ``type(q_net).load(path)``) write and rebuild it alone. Its constructor takes built modules
    (encoders, decoder), so the saved constructor arguments hold these modules pickled whole, and
    ``load`` unpickles them (as SB3's ``BaseModel.load``, with ``torch.load(weights_only=False)``):
    load only files you trust. The loaded network acts and can be trained, but has no target
    network or optimizer (those belong to the policy: save the policy or the model to keep them).
    """

    @abstractmethod
    def acting_q_values(self, obs: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        """Q-values (batch, n_actions) for acting."""

    @property
    def acting_input_keys(self) -> tuple[str, ...]:
        """The observation keys :meth:`acting_q_values` reads (a subclass names them to get :meth:`predict`)."""
        raise NotImplementedError(f"{type(self).__name__} does not say which keys it acts on (acting_input_keys).")

    def predict(
        self,
        observation: dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
        action_masks: np.ndarray | None = None,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """
        Greedy action(s) of this set of weights, as SB3's ``model.q_net.predict`` (no epsilon).

        :param observation: a single or vectorized Dict observation; keys beyond
            :attr:`acting_input_keys` (e.g. the oracle) are ignored
        :param state: unused, returned as is
        :param episode_start: unused
        :param deterministic: VLOG: act on the prior mean (see ``deterministic_latent``) rather than a sample
        :param action_masks: valid actions, (n_actions,) or (n_envs, n_actions)
        :return: the action(s) and ``state``
        """
        keys = self.acting_input_keys
        check_dict_observation(observation, type(self).__name__, keys)
        missing = [k for k in keys if k not in observation]
        if missing:
            raise ValueError(f"{type(self).__name__}.predict needs the keys {list(keys)}, the observation lacks {missing}.")
        acting = {k: observation[k] for k in keys}
        check_finite_observation(acting, type(self).__name__)
        self.set_training_mode(False)
        obs_tensor, vectorized = self.obs_to_tensor(acting)  # type: ignore[arg-type]
        assert isinstance(obs_tensor, dict)
        n_batch = next(iter(obs_tensor.values())).shape[0]
        masks = None
        if action_masks is not None:
            assert isinstance(self.action_space, spaces.Discrete)
            masks = th.as_tensor(check_action_masks(action_masks, n_batch, int(self.action_space.n)), device=self.device)
        with th.no_grad():
            actions = apply_action_mask(self.acting_q_values(obs_tensor, deterministic), masks).argmax(dim=1)
        out = actions.cpu().numpy()
        return (out if vectorized else out.squeeze(axis=0)), state

    def encode(self, obs: PyTorchObs, keys: tuple[str, ...], encoder: BaseFeaturesExtractor) -> th.Tensor:
        """Preprocess the ``keys`` of ``obs`` (SB3's ``preprocess_obs``) and run ``encoder`` on them."""
        assert isinstance(obs, dict)
        return self.extract_features({k: obs[k] for k in keys}, encoder)  # type: ignore[arg-type]


class GuidedQPolicy(BasePolicy):
    """
    Base policy of sb3_vlog's value-based algorithms.

    :param observation_space: the env's Dict observation space (executor + oracle keys)
    :param action_space: a Discrete action space
    :param lr_schedule: learning-rate schedule
    :param oracle_keys: the oracle keys; every other key is executor
    :param net_arch: hidden sizes of the decoder (default ``[hidden_size, hidden_size]``)
    :param hidden_size: the hidden size of the latent layer (256 in the paper; 1024 for Mahjong)
    :param activation_fn: activation of the decoder
    :param features_extractor_class: the encoder class, built once per input side (default: SB3's
        ``CombinedExtractor``, per-key flatten or CNN). The paper's encoders are
        :class:`~sb3_vlog.MLPEncoder`, :class:`~sb3_vlog.MinAtarCNN`, :class:`~sb3_vlog.MahjongCNN`.
    :param features_extractor_kwargs: keyword arguments of the encoder
    :param normalize_images: divide image observations by 255 (SB3's convention)
    :param optimizer_class: the optimizer (Adam, as the paper)
    :param optimizer_kwargs: its keyword arguments, excluding the learning rate; Adam runs its
        fused implementation (``fused=True``) unless they set ``fused`` or ``foreach``
    """

    q_net: GuidedQNetwork
    q_net_target: GuidedQNetwork

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        oracle_keys: tuple[str, ...] | list[str] | str = DEFAULT_ORACLE_KEYS,
        net_arch: list[int] | None = None,
        hidden_size: int = 256,
        activation_fn: type[nn.Module] = nn.ReLU,
        features_extractor_class: type[BaseFeaturesExtractor] = CombinedExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ) -> None:
        owner = type(self).__name__
        self.split = ObservationSplit.from_space(observation_space, oracle_keys, owner=owner)
        if not isinstance(action_space, spaces.Discrete):
            raise ValueError(f"{owner} needs a Discrete action space, got {action_space}.")
        if int(action_space.start) != 0:
            raise ValueError(
                f"{owner} needs a Discrete action space starting at 0, got {action_space}: its Q values index the "
                f"actions 0..{int(action_space.n) - 1}, which this env does not take. Shift them in a wrapper: "
                f"gymnasium.wrappers.TransformAction(env, lambda a: a + {int(action_space.start)}, "
                f"gymnasium.spaces.Discrete({int(action_space.n)}))."
            )
        check_encoder_inputs(observation_space, features_extractor_class, features_extractor_kwargs, normalize_images, owner)
        if hidden_size < 1:
            raise ValueError(f"hidden_size must be >= 1, got {hidden_size}.")
        super().__init__(
            observation_space,
            action_space,
            features_extractor_class,
            features_extractor_kwargs,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            normalize_images=normalize_images,
        )
        self.oracle_keys = self.split.oracle_keys
        self.hidden_size = hidden_size
        self.net_arch = [hidden_size, hidden_size] if net_arch is None else list(net_arch)
        self.activation_fn = activation_fn
        self._build(lr_schedule)

    @property
    def n_actions(self) -> int:
        assert isinstance(self.action_space, spaces.Discrete)
        return int(self.action_space.n)

    @property
    def acting_keys(self) -> tuple[str, ...]:
        """The observation keys read when acting (the executor keys, unless the method cheats)."""
        return self.split.executor_keys

    @abstractmethod
    def make_q_net(self) -> GuidedQNetwork:
        """A fresh set of weights."""

    def make_encoder(
        self,
        keys: tuple[str, ...],
        features_extractor_class: type[BaseFeaturesExtractor] | None = None,
        features_extractor_kwargs: dict[str, Any] | None = None,
    ) -> BaseFeaturesExtractor:
        """
        A new SB3 features extractor on the Dict sub-space of ``keys``.

        :param keys: the observation keys it reads
        :param features_extractor_class: its class (default: the policy's ``features_extractor_class``)
        :param features_extractor_kwargs: its keyword arguments (default: the policy's, when the class is the default)
        """
        assert isinstance(self.observation_space, spaces.Dict)
        if features_extractor_class is None:
            features_extractor_class = self.features_extractor_class
            features_extractor_kwargs = features_extractor_kwargs or self.features_extractor_kwargs
        return features_extractor_class(self.split.subspace(self.observation_space, keys), **(features_extractor_kwargs or {}))

    def make_decoder(self, input_dim: int) -> DuelingDecoder:
        """The shared dueling Q decoder on a latent of size ``input_dim``."""
        return DuelingDecoder(input_dim, self.n_actions, self.net_arch, self.activation_fn)

    def _build(self, lr_schedule: Schedule) -> None:
        self.q_net = self.make_q_net()
        self.q_net_target = self.make_q_net()
        self.q_net_target.load_state_dict(self.q_net.state_dict())
        self.q_net_target.set_training_mode(False)
        self.optimizer = self.optimizer_class(  # type: ignore[call-arg]
            self.q_net.parameters(), lr=lr_schedule(1), **self._optimizer_build_kwargs()
        )

    def _optimizer_build_kwargs(self) -> dict[str, Any]:
        """
        ``optimizer_kwargs``, with Adam's fused implementation unless they choose one (``fused``
        or ``foreach``) or the installed torch has none for this device (CPU: torch >= 2.4): the
        same update, in one kernel call instead of one per parameter tensor.
        """
        kwargs = dict(self.optimizer_kwargs)
        if (
            self.optimizer_class in (th.optim.Adam, th.optim.AdamW)
            and not {"fused", "foreach"} & kwargs.keys()
            and fused_adam_supported(self.device)
        ):
            kwargs["fused"] = True
        return kwargs

    def forward(self, obs: PyTorchObs, deterministic: bool = True, action_masks: th.Tensor | None = None) -> th.Tensor:
        return self._predict(obs, deterministic=deterministic, action_masks=action_masks)

    def _predict(self, obs: PyTorchObs, deterministic: bool = True, action_masks: th.Tensor | None = None) -> th.Tensor:
        q_values = apply_action_mask(self.q_net.acting_q_values(obs, deterministic), action_masks)
        return q_values.argmax(dim=1).reshape(-1)

    def acting_observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        """
        The part of ``observation`` this policy acts on; oracle keys are dropped unless needed.

        :raises ValueError: if the observation is not a Dict or lacks a needed key
        """
        check_dict_observation(observation, type(self).__name__, self.acting_keys)
        return self.split.select(observation, self.acting_keys)

    def predict(  # type: ignore[override]
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
        action_masks: np.ndarray | None = None,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """
        Greedy action(s) from an observation; the oracle keys, if present, are never read (except
        by methods that act on the oracle, which say so).

        :param observation: a single or vectorized Dict observation, with or without oracle keys
        :param state: unused (no recurrent policies), returned as is
        :param episode_start: unused
        :param deterministic: use the deterministic latent (see the policy's ``deterministic_latent``)
        :param action_masks: valid actions, shape (n_actions,) or (n_envs, n_actions); invalid
            actions are never returned
        :return: the action(s) and ``state``
        """
        acting = self.acting_observation(observation)  # type: ignore[arg-type]
        check_finite_observation(acting, type(self).__name__)
        self.set_training_mode(False)
        obs_tensor, vectorized = self.obs_to_tensor(acting)
        n_batch = next(iter(obs_tensor.values())).shape[0]  # type: ignore[union-attr]
        masks = None
        if action_masks is not None:
            masks = th.as_tensor(check_action_masks(action_masks, n_batch, self.n_actions), device=self.device)
        with th.inference_mode():
            actions = self._predict(obs_tensor, deterministic=deterministic, action_masks=masks)
        out = actions.cpu().numpy().reshape((-1, *self.action_space.shape))  # type: ignore[misc]
        if not vectorized:
            out = out.squeeze(axis=0)
        return out, state

    def obs_to_tensor(self, observation: np.ndarray | dict[str, np.ndarray]) -> tuple[PyTorchObs, bool]:
        """
        Turn a Dict observation (single or vectorized) into a batch of tensors, as SB3's
        ``obs_to_tensor`` does, without its deep copy when every key already has its space's shape
        (single) or a leading batch dimension (vectorized); other inputs (e.g. channels-last
        images to transpose, wrong shapes) go through SB3's version and its checks.

        :param observation: the observation
        :return: the tensors and whether the observation is vectorized
        """
        if not isinstance(observation, dict) or not isinstance(self.observation_space, spaces.Dict):
            return super().obs_to_tensor(observation)
        arrays: dict[str, np.ndarray] = {}
        vectorized: bool | None = None
        for key, value in observation.items():
            space = self.observation_space.spaces.get(key)
            arr = np.asarray(value)
            if space is None or space.shape is None:
                return super().obs_to_tensor(observation)
            if arr.shape == space.shape:
                key_vectorized = False
            elif arr.shape[1:] == space.shape:
                key_vectorized = True
            else:
                return super().obs_to_tensor(observation)  # SB3 transposes images or explains the shape error
            if vectorized is not None and key_vectorized != vectorized:
                return super().obs_to_tensor(observation)
            vectorized = key_vectorized
            arrays[key] = arr.reshape((-1, *space.shape))
        # th.as_tensor shares the numpy memory on CPU: the networks never write into their inputs
        return {key: th.as_tensor(arr, device=self.device) for key, arr in arrays.items()}, bool(vectorized)

    def set_training_mode(self, mode: bool) -> None:
        """
        Put the online network in training (``True``) or evaluation mode; the module walk is
        skipped when the policy and the network already are in that mode (``predict`` asks for
        evaluation mode at every env step).
        """
        if self.training == mode and self.q_net.training == mode:
            return
        self.q_net.set_training_mode(mode)
        self.training = mode

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                lr_schedule=self._dummy_schedule,
                oracle_keys=self.oracle_keys,
                net_arch=self.net_arch,
                hidden_size=self.hidden_size,
                activation_fn=self.activation_fn,
                features_extractor_class=self.features_extractor_class,
                features_extractor_kwargs=self.features_extractor_kwargs,
                optimizer_class=self.optimizer_class,
                optimizer_kwargs=self.optimizer_kwargs,
            )
        )
        return data


class DeterministicQNetwork(GuidedQNetwork):
    """
    The comparison methods' network: encoder on ``input_keys`` -> Linear(hidden)+ReLU (a
    deterministic latent of size hidden) -> the dueling decoder.

    Keys listed in ``gated_keys`` are multiplied element-wise by a gate before the encoder (the
    Suphx-style oracle dropout); a missing gate means zeros (the oracle removed).

    :param observation_space: the full Dict observation space
    :param action_space: Discrete action space
    :param input_keys: the keys the network reads
    :param encoder: features extractor on ``input_keys``
    :param hidden_size: size of the deterministic latent
    :param decoder: the dueling decoder
    :param gated_keys: keys that are gated (a subset of ``input_keys``)
    :param normalize_images: SB3's image normalisation
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Discrete,
        input_keys: tuple[str, ...],
        encoder: BaseFeaturesExtractor,
        hidden_size: int,
        decoder: DuelingDecoder,
        gated_keys: tuple[str, ...] = (),
        normalize_images: bool = True,
    ) -> None:
        super().__init__(observation_space, action_space, normalize_images=normalize_images)
        self.input_keys = input_keys
        self.gated_keys = gated_keys
        self.encoder = encoder
        self.hidden_size = hidden_size
        self.latent = DeterministicLatentHead(encoder.features_dim, hidden_size)
        self.decoder = decoder

    def _get_constructor_parameters(self) -> dict[str, Any]:
        # what SB3's save() stores to rebuild the network alone (the modules pickled whole, see GuidedQNetwork)
        return dict(
            observation_space=self.observation_space,
            action_space=self.action_space,
            input_keys=self.input_keys,
            encoder=self.encoder,
            hidden_size=self.hidden_size,
            decoder=self.decoder,
            gated_keys=self.gated_keys,
            normalize_images=self.normalize_images,
        )

    def q_values(self, obs: PyTorchObs, gates: dict[str, th.Tensor] | None = None) -> th.Tensor:
        """
        Q-values (batch, n_actions).

        :param obs: Dict observation batch
        :param gates: for each gated key, a 0/1 tensor of the key's shape; ``None`` gates them to zeros
        """
        if self.gated_keys:
            assert isinstance(obs, dict)
            obs = dict(obs)
            for key in self.gated_keys:
                if gates is None or key not in obs:
                    obs[key] = th.zeros((self._batch_of(obs), *self.observation_space[key].shape), device=self.device)  # type: ignore[index]
                else:
                    obs[key] = obs[key].float() * gates[key]
        return self.decoder(self.latent(self.encode(obs, self.input_keys, self.encoder)))

    @staticmethod
    def _batch_of(obs: dict[str, th.Tensor]) -> int:
        return next(iter(obs.values())).shape[0]

    @property
    def acting_input_keys(self) -> tuple[str, ...]:
        """The keys read when acting: the input keys, except gated ones (zeros in their place)."""
        return tuple(k for k in self.input_keys if k not in self.gated_keys)

    def acting_q_values(self, obs: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        return self.q_values(obs)


class DeterministicQPolicy(GuidedQPolicy):
    """
    Policy of the comparison methods (Baseline, Oracle, Suphx-style, OPD-style): one deterministic
    network on :attr:`input_keys`. Arguments as :class:`GuidedQPolicy`.
    """

    q_net: DeterministicQNetwork
    q_net_target: DeterministicQNetwork

    @property
    def input_keys(self) -> tuple[str, ...]:
        """The keys the network reads (executor keys for the Baseline)."""
        return self.split.executor_keys

    @property
    def gated_keys(self) -> tuple[str, ...]:
        """Keys gated by the oracle dropout (none, except for Suphx-style)."""
        return ()

    def make_q_net(self) -> DeterministicQNetwork:
        assert isinstance(self.observation_space, spaces.Dict) and isinstance(self.action_space, spaces.Discrete)
        net = DeterministicQNetwork(
            self.observation_space,
            self.action_space,
            input_keys=self.input_keys,
            encoder=self.make_encoder(self.input_keys),
            hidden_size=self.hidden_size,
            decoder=self.make_decoder(self.hidden_size),
            gated_keys=self.gated_keys,
            normalize_images=self.normalize_images,
        )
        return net.to(self.device)
