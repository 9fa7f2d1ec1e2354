"""Models for offline training, built without an env, and loading saved ones by their file alone.

A model trained offline is an ordinary sb3_vlog algorithm (``VLOGDQN``, ``BaselineDQN``, ...)
built the way SB3's ``load`` builds one: with ``env=None`` and the dataset's observation and
action spaces. It saves and loads as usual (``VLOGDQN.load(path)``), and ``predict`` takes the
same Dict observations and action masks as online.
"""

from __future__ import annotations

import base64
import importlib
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_vlog.common.base import GuidedDQNBase
from sb3_vlog.common.safe_load import safe_custom_objects, safe_unpickle
from sb3_vlog.common.save_util import SAVED_CLASS_KEY, policy_module_of, read_saved_data
from sb3_vlog.common.settings import merge
from sb3_vlog.common.trust import check_trusted
from sb3_vlog.registry import env_defaults, get_method

OFFLINE_HYPERPARAMS: dict[str, Any] = {
    "gamma": 1.0,
    "batch_size": 1024,
    "learning_rate": 1e-4,
    "target_update_interval": 1000,
    "buffer_size": 1,
    "learning_starts": 0,
}
"""The paper's offline Mahjong defaults (Table 3, App. B.1.2, C): gamma 1, batch 1024, lr 1e-4, the
target copied every 1,000 gradient steps (offline, ``target_update_interval`` counts gradient
steps); the dataset is the replay, so the model's own buffer holds a single transition."""

ALGO_HYPERPARAMS: dict[str, dict[str, Any]] = {"opd": {"mu": 0.01}}
"""Per-method offline defaults: OPD's distillation weight is 0.01 for Mahjong (Table 3)."""

OFFLINE_CONFIG_KEY = "offline_config"
"""The model attribute (saved with it) that records how an offline model was trained."""


def offline_hyperparams(algo: str, hyperparams: dict[str, Any] | None = None) -> dict[str, Any]:
    """
    The algorithm arguments of an offline Mahjong run: the paper's defaults, the Mahjong encoder
    (``MahjongCNN``, hidden 1024), what defines the method, then ``hyperparams``.

    :param algo: a method name (``sb3_vlog.registry.METHODS``)
    :param hyperparams: overrides (``policy_kwargs`` merged key by key)
    """
    spec = get_method(algo)
    base = merge(OFFLINE_HYPERPARAMS, ALGO_HYPERPARAMS.get(algo, {}))
    base["policy_kwargs"] = merge(env_defaults("sb3_vlog/Mahjong-v0"), spec.policy_kwargs)
    return merge(base, hyperparams or {})


def make_offline_model(
    algo: str,
    observation_space: spaces.Space,
    action_space: spaces.Space,
    hyperparams: dict[str, Any] | None = None,
    teacher: str | os.PathLike[str] | BaseAlgorithm | None = None,
    seed: int | None = None,
    device: str = "auto",
    verbose: int = 0,
) -> GuidedDQNBase:
    """
    A fresh model of method ``algo`` for the given spaces, without an env.

    :param algo: a method name: ``vlog``, ``vlog-no-oracle``, ``baseline``, ``oracle``, ``suphx``, ``opd``
    :param observation_space: the dataset's Dict observation space (``MahjongDataset.observation_space``)
    :param action_space: its Discrete action space
    :param hyperparams: overrides of :func:`~sb3_vlog.offline.models.offline_hyperparams`
    :param teacher: the OPD teacher: a trained ``OracleDQN`` or its path (``opd`` only)
    :param seed: seed of the model's initialisation
    :param device: torch device
    :param verbose: SB3 verbosity
    :raises ValueError: for an unknown method, a missing or unexpected teacher, or a bad hyperparameter
    """
    spec = get_method(algo)
    params = offline_hyperparams(algo, hyperparams)
    if spec.needs_teacher and teacher is None:
        raise ValueError(
            f"method {algo!r} distils from a trained Oracle model: pass teacher=... (--teacher PATH, an OracleDQN .zip "
            "trained on the same dataset, e.g. `sb3-vlog mahjong train --algo oracle --objective cql ...`)."
        )
    if not spec.needs_teacher and teacher is not None:
        raise ValueError(f"a teacher is only used by the opd method, not {algo!r}.")
    if not issubclass(spec.algo_class, GuidedDQNBase):
        raise ValueError(
            f"offline training needs an sb3_vlog value method (GuidedDQNBase), {algo!r} is {spec.algo_class.__name__}."
        )
    algo_class: type[GuidedDQNBase] = spec.algo_class
    try:
        env = None  # SB3's load also builds models without an env
        model = algo_class(
            "MultiInputPolicy",
            env,  # type: ignore[arg-type]
            seed=seed,
            device=device,
            verbose=verbose,
            _init_setup_model=False,
            **params,
        )
    except TypeError as err:
        raise ValueError(f"bad hyperparameter for {algo!r} ({algo_class.__name__}): {err}") from None
    # as BaseAlgorithm.load does: no env, the spaces set by hand, then the networks
    model.observation_space = observation_space
    model.action_space = action_space
    model.n_envs = 1
    model._setup_model()
    if teacher is not None:
        model.set_teacher(teacher)  # type: ignore[attr-defined]
    return model


def _saved_data(path: str | os.PathLike[str]) -> dict[str, Any]:
    try:
        data = read_saved_data(path)
    except ValueError as err:
        raise ValueError(f"{err}; give a model saved by sb3_vlog, or another loader (--loader MODULE:FUNCTION).") from None
    if data is None:
        raise FileNotFoundError(f"no saved model at {path}.")
    return data


def _import_class(path_spec: str, trusted_modules: Iterable[str], source: str) -> type | None:
    """The class of ``"module:QualName"``, imported only from sb3_vlog or a trusted module."""
    module_name, _, name = path_spec.partition(":")
    check_trusted(module_name, trusted_modules, source)
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as err:
        raise ValueError(f"{source} names the module {module_name!r}, which cannot be imported here: {err}") from None
    for part in name.split("."):
        obj = getattr(obj, part, None)
    return obj if isinstance(obj, type) else None


def model_class_of(path: str | os.PathLike[str], trusted_modules: Iterable[str] = ()) -> type[GuidedDQNBase]:
    """
    The algorithm class of a saved sb3_vlog model: the class it saved itself with, else (files of
    older versions) its offline config or its policy class. Modules named in the file are imported
    only when they are sb3_vlog's own or listed in ``trusted_modules`` (see :mod:`sb3_vlog.common.trust`).

    :param path: the saved zip
    :param trusted_modules: modules outside sb3_vlog that the file may name (``--trust-module``)
    :raises ValueError: when the file is not a saved model, names an untrusted module, or its class cannot be told
    """
    data = _saved_data(path)
    config = data.get(OFFLINE_CONFIG_KEY)
    named = data.get(SAVED_CLASS_KEY)
    if not isinstance(named, str) and isinstance(config, dict) and "algo_class" in config:
        named = str(config["algo_class"])
    if isinstance(named, str):
        cls = _import_class(named, trusted_modules, f"the model file {path}")
        if not (isinstance(cls, type) and issubclass(cls, GuidedDQNBase)):
            raise ValueError(f"{path} was saved by {named!r}, which is not an sb3_vlog algorithm here.")
        return cls
    from sb3_vlog.registry import METHODS, method_names

    method_names()  # every algorithm package registered
    policy = data.get("policy_class", {})
    module = policy_module_of(data)
    serialized = policy.get(":serialized:") if isinstance(policy, dict) else None
    if serialized is not None and module is not None:
        check_trusted(module, trusted_modules, f"the model file {path} (its policy class)")  # unpickling imports it
        try:  # no code from the file runs (sb3_vlog.common.safe_load)
            policy_cls = safe_unpickle(base64.b64decode(serialized), trusted_modules)
        except Exception as err:
            raise ValueError(f"{path}: its policy class cannot be read without running code from the file: {err}") from None
        candidates = {
            spec.algo_class
            for spec in METHODS.values()
            if getattr(spec.algo_class, "policy_aliases", {}).get("MultiInputPolicy") is policy_cls
        }
        if len(candidates) > 1:  # an OPD student has the Baseline's policy; only it saves a teacher_path
            candidates = {c for c in candidates if hasattr(c, "set_teacher") == ("teacher_path" in data)}
        if len(candidates) == 1:
            return candidates.pop()  # type: ignore[return-value]
    raise ValueError(
        f"cannot tell which sb3_vlog algorithm saved {path} (policy module {module!r}); load it yourself "
        "(e.g. VLOGDQN.load(path)) and pass the model object, or give --loader MODULE:FUNCTION."
    )


def load_model(
    path: str | os.PathLike[str],
    device: str = "auto",
    trusted_modules: Iterable[str] = (),
    safe: bool = False,
    **kwargs: Any,
) -> GuidedDQNBase:
    """
    Load a saved sb3_vlog model without knowing its class.

    .. warning::

        A saved model holds cloudpickled entries that run code when loaded (as in SB3): load only
        files you trust, or pass ``safe=True``.

    :param path: the ``.zip`` written by ``model.save`` (e.g. an offline run's ``model.zip``)
    :param device: torch device
    :param trusted_modules: modules outside sb3_vlog the file may name (see :func:`model_class_of`)
    :param safe: read the pickled entries without running code from the file
        (:func:`~sb3_vlog.common.safe_load.safe_custom_objects`, as the CLI's loaders do); the
        ``custom_objects`` given win over them
    :param kwargs: more arguments of ``load`` (``env``, ``custom_objects``, ...)
    :raises FileNotFoundError: when the file does not exist
    :raises ValueError: with ``safe=True``, naming an entry that cannot be read without running code
    """
    if not Path(path).is_file():
        raise FileNotFoundError(f"no saved model at {path}.")
    cls = model_class_of(path, trusted_modules)
    if safe:
        kwargs["custom_objects"] = {**safe_custom_objects(path, trusted_modules), **(kwargs.get("custom_objects") or {})}
    return cls.load(Path(path), device=device, **kwargs)


def load_arena_player(path: str | os.PathLike[str], trusted_modules: Iterable[str] = ()) -> GuidedDQNBase:
    """
    A model loader for the arena (``run_arena(..., loader=load_arena_player)``; ``sb3-vlog mahjong
    arena`` passes it when no ``--loader`` is given): a saved model on the CPU, played with
    ``model.predict(obs, action_masks=mask, deterministic=True)``.

    :param path: the saved zip
    :param trusted_modules: modules outside sb3_vlog the file may name
    """
    return load_model(path, device="cpu", trusted_modules=trusted_modules, safe=True)
