"""Policies of VLOGQRDQN: VLOG's prior/posterior latent with a quantile (QR-DQN) decoder."""

from __future__ import annotations

from typing import Any, ClassVar

import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_vlog.common.torch_layers import DuelingDecoder
from sb3_vlog.vlog.policies import VLOGPolicy, VLOGQNetwork

DEFAULT_N_QUANTILES = 200
"""sb3-contrib's default number of quantiles (``QRDQNPolicy(n_quantiles=200)``)."""


class QuantileDuelingDecoder(DuelingDecoder):
    """
    The dueling decoder with one output per quantile: the same body ``z -> [Linear(hidden) + ReLU] x len(net_arch)``,
    then a dueling head per quantile ``theta_i(a) = V_i + A_i(a) - mean_a A_i(a)``.

    Dueling per quantile keeps the paper's decoder (Q = V + A - mean(A)) for the mean over
    quantiles, which is what acting reads, since the mean commutes with the dueling sum.

    :param input_dim: size of the latent z
    :param n_actions: number of discrete actions
    :param n_quantiles: number of quantiles per action
    :param net_arch: hidden layer sizes (the paper: ``[hidden, hidden]``)
    :param activation_fn: activation between layers
    """

    def __init__(
        self,
        input_dim: int,
        n_actions: int,
        n_quantiles: int,
        net_arch: list[int],
        activation_fn: type[nn.Module] = nn.ReLU,
    ) -> None:
        super().__init__(input_dim, n_actions, net_arch, activation_fn, n_heads=n_quantiles)
        self.n_actions = n_actions
        self.n_quantiles = n_quantiles

    def forward(self, z: th.Tensor) -> th.Tensor:
        """The quantiles, (batch, n_quantiles, n_actions)."""
        h = self.body(z)
        value = self.value(h).float().unsqueeze(-1)  # the quantiles in fp32, also under bf16 autocast
        advantage = self.advantage(h).float().view(-1, self.n_quantiles, self.n_actions)
        return value + advantage - advantage.mean(dim=2, keepdim=True)


class VLOGQuantileNetwork(VLOGQNetwork):
    """
    One set of VLOGQRDQN weights: :class:`~sb3_vlog.vlog.policies.VLOGQNetwork` whose decoder
    returns quantiles, (batch, n_quantiles, n_actions). Acting reads Q = the mean over quantiles.
    """

    decoder: QuantileDuelingDecoder

    def acting_q_values(self, obs: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        """Q (batch, n_actions): the mean over quantiles of the prior's decoded quantiles."""
        return super().acting_q_values(obs, deterministic).mean(dim=1)


class VLOGQRPolicy(VLOGPolicy):
    """
    Policy of :class:`~sb3_vlog.qrdqn.VLOGQRDQN`: the prior, the posterior and the latent of
    :class:`~sb3_vlog.vlog.policies.VLOGPolicy`, with a :class:`QuantileDuelingDecoder`.
    ``predict`` takes the argmax of the mean over quantiles, after the action mask.

    :param observation_space: the env's Dict observation space (executor + oracle keys)
    :param action_space: a Discrete action space
    :param lr_schedule: learning-rate schedule
    :param n_quantiles: number of quantiles per action (sb3-contrib's default, 200)
    :param kwargs: every other argument of :class:`~sb3_vlog.vlog.policies.VLOGPolicy`
        (``hidden_size``, ``net_arch``, ``features_extractor_class``, ``posterior_input``, ...)
    """

    q_net: VLOGQuantileNetwork
    q_net_target: VLOGQuantileNetwork
    q_net_class: ClassVar[type[VLOGQNetwork]] = VLOGQuantileNetwork

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        n_quantiles: int = DEFAULT_N_QUANTILES,
        **kwargs: Any,
    ) -> None:
        if int(n_quantiles) != n_quantiles or n_quantiles < 1:
            raise ValueError(f"n_quantiles must be a positive integer, got {n_quantiles!r}.")
        self.n_quantiles = int(n_quantiles)
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def make_decoder(self, input_dim: int) -> QuantileDuelingDecoder:
        """The shared quantile decoder on a latent of size ``input_dim``."""
        return QuantileDuelingDecoder(input_dim, self.n_actions, self.n_quantiles, self.net_arch, self.activation_fn)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["n_quantiles"] = self.n_quantiles
        return data


MlpPolicy = VLOGQRPolicy
MultiInputPolicy = VLOGQRPolicy
