"""Hyperparameter settings: ``key=value`` assignments, nested merges, and the plain JSON values runs record."""

from __future__ import annotations

import ast
from collections.abc import Callable, Iterable
from enum import Enum
from typing import Any

import numpy as np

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


def to_json_value(value: Any, qualified_types: bool = False) -> Any:
    """
    ``value`` as plain JSON data, for the settings a run or a study records: dicts (keys as
    strings), lists (from lists and tuples), numbers, strings, booleans and ``None`` as they are;
    an ``Enum`` as its value, a ``NamedTuple`` (e.g. SB3's ``TrainFreq``) as a dict of its fields,
    a NumPy scalar as its Python number, a class by its name, a function by its ``__name__``, and
    anything else by its ``repr``.

    :param value: the value to record
    :param qualified_types: name a class ``module:qualname`` (what
        :func:`sb3_vlog.offline.models.model_class_of` imports) instead of its bare name
    """
    if isinstance(value, Enum):
        return to_json_value(value.value, qualified_types)
    if isinstance(value, tuple) and hasattr(value, "_asdict"):
        return to_json_value(value._asdict(), qualified_types)
    if isinstance(value, dict):
        return {str(k): to_json_value(v, qualified_types) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_json_value(v, qualified_types) for v in value]
    if isinstance(value, type):
        return f"{value.__module__}:{value.__qualname__}" if qualified_types else value.__name__
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, int | float | str | bool) or value is None:
        return value
    if callable(value) and hasattr(value, "__name__"):
        return value.__name__
    return repr(value)
