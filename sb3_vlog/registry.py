"""The methods of the paper's comparisons by name, and the paper's per-environment architecture.

This module sits below the algorithms and above ``common/``: every algorithm package registers
its methods here when it is imported (``register_method``), and the runner, the studies, the
offline trainer and the commands look them up (``get_method``). It imports no algorithm itself,
so the arrows run one way: commands -> runners / studies / offline -> algorithms -> registry -> common.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_vlog.common.torch_layers import MahjongCNN, MinAtarCNN, MLPEncoder


@dataclass(frozen=True)
class MethodSpec:
    """
    A method of the comparison: its algorithm class and what it adds to the hyperparameters.

    :param algo_class: the SB3 algorithm
    :param policy_kwargs: policy arguments that define the method (e.g. the no-oracle posterior)
    :param needs_teacher: whether ``teacher`` must be given (OPD)
    :param vlog: whether it has a Gaussian latent and a beta (for plots and studies)
    :param replay_buffer: whether it learns from a replay buffer (the DQN family). ``False`` for an
        on-policy method (``asym-ppo``): a run sets no ``buffer_size`` and checkpoints no replay buffer
    """

    algo_class: type[BaseAlgorithm]
    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    needs_teacher: bool = False
    vlog: bool = False
    replay_buffer: bool = True


METHODS: dict[str, MethodSpec] = {}
"""Method name -> spec, filled by the algorithm packages as they are imported."""

OPTIONAL_METHOD_MODULES: tuple[str, ...] = ("sb3_vlog.qrdqn", "sb3_vlog.ppo")
"""Algorithm packages that ``import sb3_vlog`` may not load: imported on the first look-up."""


def register_method(name: str, spec: MethodSpec) -> None:
    """
    Make a method available to ``sb3-vlog train``, the plots, the studies and offline training.

    :raises ValueError: if ``name`` is taken by another algorithm
    """
    known = METHODS.get(name)
    if known is not None and known != spec:
        raise ValueError(f"method name {name!r} is already registered for {known.algo_class.__name__}.")
    METHODS[name] = spec


def _load_methods() -> None:
    importlib.import_module("sb3_vlog")  # the core algorithms register themselves on import
    for module in OPTIONAL_METHOD_MODULES:
        importlib.import_module(module)


def get_method(name: str) -> MethodSpec:
    """The spec of ``name``, with an error listing the known methods."""
    _load_methods()
    if name not in METHODS:
        raise ValueError(f"unknown method {name!r}; choose one of {sorted(METHODS)}.")
    return METHODS[name]


def method_names() -> list[str]:
    """Every known method name."""
    _load_methods()
    return sorted(METHODS)


def env_defaults(env_id: str) -> dict[str, Any]:
    """
    The paper's architecture for an env (App. C): the encoder class and the hidden size.

    - Maze: the 2-layer MLP, hidden 256;  MinAtar: the MinAtar CNN, hidden 256;
      Mahjong: the 1-D CNN, hidden 1024;  any other env: SB3's ``CombinedExtractor``, hidden 256.

    :return: ``policy_kwargs`` to use unless overridden
    """
    if "Maze" in env_id:
        return {"features_extractor_class": MLPEncoder, "features_extractor_kwargs": {"features_dim": 256}, "hidden_size": 256}
    if "MinAtar" in env_id:
        return {"features_extractor_class": MinAtarCNN, "hidden_size": 256}
    if "Mahjong" in env_id:
        return {"features_extractor_class": MahjongCNN, "hidden_size": 1024}
    return {"hidden_size": 256}


PAPER_ENVS: tuple[str, ...] = ("Maze", "MinAtar", "Mahjong")
"""The families of the paper's benchmark envs (an env id containing one of them is a paper env)."""


def paper_policy_kwargs(env: str | gym.Env) -> dict[str, Any]:
    """
    The ``policy_kwargs`` of the paper's network for one of its envs (App. C): the encoder and the
    hidden size, as ``sb3-vlog train`` and the benchmarks use them. Without them, a model built
    from Python gets SB3's ``CombinedExtractor`` (a flatten of every key) and hidden 256.

    - Maze (``sb3_vlog/Maze-v0``): :class:`~sb3_vlog.MLPEncoder`, features 256, hidden 256
    - MinAtar (``sb3_vlog/MinAtar-*``): :class:`~sb3_vlog.MinAtarCNN`, hidden 256
    - Mahjong (``sb3_vlog/Mahjong-v0``): :class:`~sb3_vlog.MahjongCNN`, hidden 1024

    .. code-block:: python

        env = gym.make("sb3_vlog/Maze-v0")
        model = VLOGDQN("MultiInputPolicy", env, policy_kwargs=paper_policy_kwargs(env))

    :param env: an env id, or an env made by ``gymnasium.make`` (its ``spec.id`` is read)
    :return: a new dict (add keys such as ``deterministic_latent`` to it as you like)
    :raises ValueError: for an env that is not one of the paper's, or an env without a ``spec``
    """
    if isinstance(env, str):
        env_id = env
    else:
        spec = getattr(env, "spec", None)
        if spec is None:
            raise ValueError(
                f"paper_policy_kwargs: {type(env).__name__} has no spec (it was not made by gymnasium.make); "
                "pass the env id instead, e.g. paper_policy_kwargs('sb3_vlog/Maze-v0')."
            )
        env_id = spec.id
    if not any(family in env_id for family in PAPER_ENVS):
        raise ValueError(
            f"paper_policy_kwargs: {env_id!r} is not one of the paper's envs ({', '.join(PAPER_ENVS)}); "
            "the default policy (SB3's CombinedExtractor, hidden 256) applies to it."
        )
    return env_defaults(env_id)
