"""Hyperparameter settings as the commands take them: ``key=value`` assignments and nested merges."""

from __future__ import annotations

import ast
from collections.abc import Callable, Iterable
from typing import Any

from sb3_vlog.common.torch_layers import MahjongCNN, MinAtarCNN, MLPEncoder

ENCODERS: dict[str, Callable[..., Any]] = {"MLPEncoder": MLPEncoder, "MinAtarCNN": MinAtarCNN, "MahjongCNN": MahjongCNN}
"""Encoder classes a ``key=value`` assignment may name (``policy_kwargs.features_extractor_class=MinAtarCNN``)."""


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
