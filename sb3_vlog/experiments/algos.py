"""The methods of the paper's comparisons by name, and the paper's per-environment defaults."""

from __future__ import annotations

import ast
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_vlog.baseline import BaselineDQN
from sb3_vlog.common.torch_layers import MahjongCNN, MinAtarCNN, MLPEncoder
from sb3_vlog.opd import OPDDQN
from sb3_vlog.oracle_dqn import OracleDQN
from sb3_vlog.suphx import SuphxDQN
from sb3_vlog.vlog import VLOGDQN


@dataclass(frozen=True)
class MethodSpec:
    """
    A method of the comparison: its algorithm class and what it adds to the hyperparameters.

    :param algo_class: the SB3 algorithm
    :param policy_kwargs: policy arguments that define the method (e.g. the no-oracle posterior)
    :param needs_teacher: whether ``teacher`` must be given (OPD)
    :param vlog: whether it has a Gaussian latent and a beta (for plots and studies)
    """

    algo_class: type[BaseAlgorithm]
    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    needs_teacher: bool = False
    vlog: bool = False


METHODS: dict[str, MethodSpec] = {
    "vlog": MethodSpec(VLOGDQN, vlog=True),
    "vlog-no-oracle": MethodSpec(VLOGDQN, {"posterior_input": "executor"}, vlog=True),
    "baseline": MethodSpec(BaselineDQN),
    "oracle": MethodSpec(OracleDQN),
    "suphx": MethodSpec(SuphxDQN),
    "opd": MethodSpec(OPDDQN, needs_teacher=True),
}
"""Method name -> spec. Other modules add theirs with :func:`register_method`."""


def register_method(name: str, spec: MethodSpec) -> None:
    """Make a method available to ``sb3-vlog train``, the plots and the studies under ``name``."""
    METHODS[name] = spec


def get_method(name: str) -> MethodSpec:
    """The spec of ``name``, with an error listing the known methods."""
    _load_optional_methods()
    if name not in METHODS:
        raise ValueError(f"unknown method {name!r}; choose one of {sorted(METHODS)}.")
    return METHODS[name]


_METHOD_MODULES = ("sb3_vlog.qrdqn",)
"""Modules that register more methods when imported (imported on first use: they import this module)."""


def _load_optional_methods() -> None:
    import importlib

    for module in _METHOD_MODULES:
        importlib.import_module(module)


def method_names() -> list[str]:
    """Every known method name."""
    _load_optional_methods()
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


ENCODERS: dict[str, Callable[..., Any]] = {"MLPEncoder": MLPEncoder, "MinAtarCNN": MinAtarCNN, "MahjongCNN": MahjongCNN}


def parse_assignments(items: Iterable[str]) -> dict[str, Any]:
    """
    Parse ``key=value`` strings (values as Python literals, else strings) into a nested dict;
    ``policy_kwargs.hidden_size=64`` sets ``{"policy_kwargs": {"hidden_size": 64}}``.

    :raises ValueError: for an item without ``=``
    """
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise ValueError(f"expected key=value, got {item!r} (e.g. learning_starts=1000 or policy_kwargs.hidden_size=64).")
        key, raw = item.split("=", 1)
        try:
            value: Any = ast.literal_eval(raw)
        except (ValueError, SyntaxError):
            value = ENCODERS.get(raw, raw)
        target = out
        *parents, leaf = key.strip().split(".")
        for parent in parents:
            target = target.setdefault(parent, {})
        target[leaf] = value
    return out


def merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``base`` with ``override`` merged in (nested dicts merged, other values replaced)."""
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out
