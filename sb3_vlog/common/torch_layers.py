"""Encoders (SB3 features extractors) of the VLOG paper and the shared dueling Q decoder.

Every encoder accepts a :class:`~gymnasium.spaces.Dict` space as well as a single
:class:`~gymnasium.spaces.Box`: the keys of a Dict are joined in the space's order (stacked along
the channel axis for the CNNs, flattened and concatenated for the MLP). This is how the posterior
encoder sees "executor + oracle": for MinAtar the noisy and the clean frame become one image with
twice the channels; for Mahjong the 93 executor and 18 oracle planes become 111 planes.
"""

from __future__ import annotations

from typing import Any, cast

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space, is_image_space_channels_first
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, CombinedExtractor
from torch import nn

NATURE_CNN_MIN_SIZE = 36
"""The smallest height and width SB3's ``NatureCNN`` (which ``CombinedExtractor`` gives image keys) can read."""


def under_vmap(x: th.Tensor) -> bool:
    """
    Whether ``x`` is a tensor batched by ``torch.func.vmap`` (the seed batch runs the encoders so:
    :class:`~sb3_vlog.common.seed_batch.SeedBatch`). Under ``vmap`` ``x.shape`` is one seed's and
    a memory format other than the default cannot be asked for, so the encoders' CPU fast paths
    (channels-last) step aside and the plain layers run, which ``vmap`` batches (a convolution
    becomes one grouped convolution over the K seeds).
    """
    return bool(th._C._functorch.is_batchedtensor(x))


def _scalar_box_error(key: str | None, owner: str) -> ValueError:
    where = "the observation" if key is None else f"key {key!r}"
    return ValueError(
        f"{owner}: {where} is a Box of shape () (a scalar); the encoders flatten each key per sample and need at "
        "least one dimension. Give it shape (1,), e.g. spaces.Box(low, high, (1,)) and return np.array([x])."
    )


def check_encoder_inputs(
    observation_space: spaces.Dict,
    features_extractor_class: type[BaseFeaturesExtractor],
    features_extractor_kwargs: dict[str, Any] | None,
    normalize_images: bool,
    owner: str,
) -> None:
    """
    Refuse, naming the key and the fix, observations the encoder would crash on deep inside torch:
    a ``Box`` of shape ``()`` (for SB3's ``CombinedExtractor`` and :class:`MLPEncoder`), and an
    image smaller than :data:`NATURE_CNN_MIN_SIZE` in height or width (``CombinedExtractor`` gives
    every image key to SB3's ``NatureCNN``, whose 8x8 stride-4, 4x4 stride-2 and 3x3 convolutions
    need 36x36). Other encoders check their own inputs.

    :param observation_space: the Dict observation space (every key the encoders read)
    :param features_extractor_class: the encoder class
    :param features_extractor_kwargs: its keyword arguments (``normalized_image``)
    :param normalize_images: the policy's ``normalize_images``
    :param owner: the policy's name, for the message
    :raises ValueError: for such an input
    """
    if not issubclass(features_extractor_class, (CombinedExtractor, MLPEncoder)):
        return
    kwargs = features_extractor_kwargs or {}
    normalized_image = bool(kwargs.get("normalized_image", not normalize_images))
    for key, space in observation_space.spaces.items():
        if not isinstance(space, spaces.Box):
            continue
        if space.shape == ():
            raise _scalar_box_error(key, owner)
        if not issubclass(features_extractor_class, CombinedExtractor):
            continue
        if not is_image_space(space, normalized_image=normalized_image):
            continue
        shape = space.shape
        height, width = (shape[1], shape[2]) if is_image_space_channels_first(space) else (shape[0], shape[1])
        if min(height, width) < NATURE_CNN_MIN_SIZE:
            raise ValueError(
                f"{owner}: key {key!r} is an image of {height}x{width} (shape {shape}, dtype {np.dtype(space.dtype)}); "
                f"SB3's CombinedExtractor reads images with NatureCNN, which needs at least "
                f"{NATURE_CNN_MIN_SIZE}x{NATURE_CNN_MIN_SIZE}. Pass policy_kwargs=dict(features_extractor_class="
                "sb3_vlog.MinAtarCNN) (3x3 convolutions, for frames of 10x10 or so) or sb3_vlog.MLPEncoder (flattens it), "
                "or your own features extractor."
            )


def _boxes(observation_space: gym.Space) -> list[tuple[str | None, spaces.Box]]:
    if isinstance(observation_space, spaces.Dict):
        items: list[tuple[str | None, spaces.Box]] = []
        for key, sub in observation_space.spaces.items():
            if not isinstance(sub, spaces.Box):
                raise ValueError(f"key {key!r} has space {sub}; this encoder needs Box spaces.")
            items.append((key, sub))
        return items
    if isinstance(observation_space, spaces.Box):
        return [(None, observation_space)]
    raise ValueError(f"this encoder needs a Box or a Dict of Box spaces, got {observation_space}.")


def _join_channels(observations: th.Tensor | dict[str, th.Tensor], keys: list[str | None]) -> th.Tensor:
    if isinstance(observations, dict):
        parts = [observations[k].float() for k in keys if k is not None]
        return parts[0] if len(parts) == 1 else th.cat(parts, dim=1)
    return observations.float()


def _channels_shape(observation_space: gym.Space, spatial_dims: int, name: str) -> tuple[list[str | None], int, tuple]:
    """Check that all keys share the trailing (spatial) shape and return the total channel count."""
    boxes = _boxes(observation_space)
    spatial = None
    channels = 0
    for key, box in boxes:
        if len(box.shape) != spatial_dims + 1:
            raise ValueError(
                f"{name} needs channels-first observations of {spatial_dims + 1} dims, key {key!r} has shape {box.shape}."
            )
        if spatial is None:
            spatial = box.shape[1:]
        elif box.shape[1:] != spatial:
            raise ValueError(f"{name}: all keys must share the spatial shape {spatial}, key {key!r} has {box.shape[1:]}.")
        channels += box.shape[0]
    assert spatial is not None
    return [k for k, _ in boxes], channels, tuple(spatial)


class MLPEncoder(BaseFeaturesExtractor):
    """
    The paper's maze encoder: flatten (and concatenate) the inputs, then ``Linear(in, hidden) + ReLU``.

    :param observation_space: a Box or a Dict of Box spaces
    :param features_dim: the hidden size (256 in the paper)
    """

    def __init__(self, observation_space: gym.Space, features_dim: int = 256) -> None:
        super().__init__(observation_space, features_dim)
        boxes = _boxes(observation_space)
        for key, box in boxes:
            if box.shape == ():
                raise _scalar_box_error(key, "MLPEncoder")
        self._keys = [k for k, _ in boxes]
        n_in = sum(int(th.tensor(box.shape).prod().item()) for _, box in boxes)
        self.net = nn.Sequential(nn.Linear(n_in, features_dim), nn.ReLU())

    def forward(self, observations: th.Tensor | dict[str, th.Tensor]) -> th.Tensor:
        if isinstance(observations, dict):
            flat = [observations[k].float().flatten(1) for k in self._keys if k is not None]
            x = flat[0] if len(flat) == 1 else th.cat(flat, dim=1)
        else:
            x = observations.float().flatten(1)
        return self.net(x)


class MinAtarCNN(BaseFeaturesExtractor):
    """
    The paper's MinAtar encoder (channels first, 10x10):
    ``Conv2d(C,16,3) ReLU, Conv2d(16,32,3) ReLU, Conv2d(32,128,4,stride 2) ReLU, Conv2d(128,256,2) ReLU, Flatten``,
    which gives 256 features on a 10x10 frame.

    The forward pass computes exactly these layers, in a faster way than running the Sequential
    on these small frames (measured on CPU: about 20% less time for a batch of 128, forward and
    backward): the last convolution, whose kernel covers its whole 2x2 input, is the matrix
    product it equals (``Linear`` on the flattened input, same weights), and on CPU batches of
    more than one frame run the other convolutions in channels-last memory format.

    :param observation_space: a channels-first Box or a Dict of them (joined along the channels)
    """

    def __init__(self, observation_space: gym.Space) -> None:
        keys, channels, spatial = _channels_shape(observation_space, 2, "MinAtarCNN")
        cnn = nn.Sequential(
            nn.Conv2d(channels, 16, 3, 1, 0),
            nn.ReLU(),
            nn.Conv2d(16, 32, 3, 1, 0),
            nn.ReLU(),
            nn.Conv2d(32, 128, 4, 2, 0),
            nn.ReLU(),
            nn.Conv2d(128, 256, 2, 1, 0),
            nn.ReLU(),
            nn.Flatten(),
        )
        with th.no_grad():
            n_flat = int(cnn(th.zeros(1, channels, *spatial)).shape[1])
            last_input = tuple(cnn[:6](th.zeros(1, channels, *spatial)).shape[2:])
        super().__init__(observation_space, n_flat)
        self._keys = keys
        self.cnn = cnn
        last = cnn[6]
        assert isinstance(last, nn.Conv2d)
        # the last conv is a matrix product when its kernel covers its input (1x1 output, no padding)
        self._last_is_linear = last_input == tuple(last.kernel_size) and last.padding == (0, 0)

    def forward(self, observations: th.Tensor | dict[str, th.Tensor]) -> th.Tensor:
        x = _join_channels(observations, self._keys)
        if not self._last_is_linear:
            return self.cnn(x)
        if x.shape[0] > 1 and x.device.type == "cpu" and not under_vmap(x):
            x = x.contiguous(memory_format=th.channels_last)
        h = self.cnn[:6](x)
        last = cast(nn.Conv2d, self.cnn[6])
        return th.relu(nn.functional.linear(h.flatten(1), last.weight.flatten(1), last.bias))


class MahjongCNN(BaseFeaturesExtractor):
    """
    The paper's Mahjong encoder on (channels x 34 tiles):
    ``Conv1d(C,64,3,p1), Conv1d(64,64,3,p1)`` (no ReLU between these two), ``ReLU,
    Conv1d(64,64,3,p1) ReLU, Conv1d(64,32,3,p1) ReLU, Flatten`` -> 32 * 34 = 1088 features.

    The forward pass computes exactly these layers; on CPU, batches of more than one record run
    them as 2-D convolutions of height 1 in channels-last memory format (oneDNN's fast layout: at
    batch 1024 about 30 % less time forward and backward, in fp32 and in bf16), the keys joined
    straight into that layout.

    :param observation_space: a (channels, 34) Box or a Dict of them (joined along the channels)
    """

    def __init__(self, observation_space: gym.Space) -> None:
        keys, channels, spatial = _channels_shape(observation_space, 1, "MahjongCNN")
        super().__init__(observation_space, 32 * spatial[0])
        self._keys = keys
        self.cnn = nn.Sequential(
            nn.Conv1d(channels, 64, 3, 1, 1),
            nn.Conv1d(64, 64, 3, 1, 1),
            nn.ReLU(),
            nn.Conv1d(64, 64, 3, 1, 1),
            nn.ReLU(),
            nn.Conv1d(64, 32, 3, 1, 1),
            nn.ReLU(),
            nn.Flatten(),
        )

    def forward(self, observations: th.Tensor | dict[str, th.Tensor]) -> th.Tensor:
        first = observations if isinstance(observations, th.Tensor) else observations[cast(str, self._keys[0])]
        if first.shape[0] <= 1 or first.device.type != "cpu":
            return self.cnn(_join_channels(observations, self._keys))
        if isinstance(observations, dict):
            parts = [observations[k].float().transpose(1, 2) for k in self._keys if k is not None]
        else:
            parts = [observations.float().transpose(1, 2)]
        joined = parts[0].contiguous() if len(parts) == 1 else th.cat(parts, dim=2)  # (batch, 34, channels)
        h = joined.transpose(1, 2).unsqueeze(2)  # (batch, channels, 1, 34) in channels-last memory format
        for layer in self.cnn:
            if isinstance(layer, nn.Conv1d):
                padding, stride = (0, cast(int, layer.padding[0])), (1, layer.stride[0])
                h = nn.functional.conv2d(h, layer.weight.unsqueeze(2), layer.bias, stride=stride, padding=padding)
            elif isinstance(layer, nn.ReLU):
                h = th.relu(h)
        return h.flatten(1)  # the channel-major order of the Sequential's Flatten


class DuelingDecoder(nn.Module):
    """
    The Q decoder shared by prior and posterior: ``z -> [Linear(hidden) + ReLU] x len(net_arch)``,
    then a dueling head ``Q = V + A - mean(A)`` (mean over all actions), computed and returned in
    fp32 also under bf16 autocast (see :mod:`sb3_vlog.common.precision`).

    :param input_dim: size of the latent z
    :param n_actions: number of discrete actions
    :param net_arch: hidden layer sizes (the paper: ``[hidden, hidden]``)
    :param activation_fn: activation between layers
    :param n_heads: number of dueling heads (1; QR-DQN: one per quantile, see
        :class:`~sb3_vlog.qrdqn.policies.QuantileDuelingDecoder`)
    """

    def __init__(
        self,
        input_dim: int,
        n_actions: int,
        net_arch: list[int],
        activation_fn: type[nn.Module] = nn.ReLU,
        n_heads: int = 1,
    ) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        last = input_dim
        for size in net_arch:
            layers += [nn.Linear(last, size), activation_fn()]
            last = size
        self.body = nn.Sequential(*layers)
        self.value = nn.Linear(last, n_heads)
        self.advantage = nn.Linear(last, n_heads * n_actions)

    def forward(self, z: th.Tensor) -> th.Tensor:
        h = self.body(z)
        advantage = self.advantage(h).float()  # Q in fp32, also under bf16 autocast (a no-op otherwise)
        return self.value(h).float() + advantage - advantage.mean(dim=1, keepdim=True)
