"""Loading pickles from a file without running code from the file (the CLI's loaders).

SB3's ``load`` unpickles every entry of a zip's ``data`` that is stored ``:serialized:`` (the policy
class, the spaces, the schedules, the last observation, ...): a crafted file can run any code
there. :func:`safe_custom_objects` unpickles those entries itself, with an unpickler that only
resolves what a model saved by sb3_vlog needs (:func:`allowed_global`): classes of sb3_vlog's
algorithms, policies, layers, buffers and envs, of SB3 and sb3-contrib's policies, buffers,
schedules and type aliases, of ``gymnasium.spaces``, ``torch.nn`` and ``torch.optim``, a few
builtins and ``collections`` types, and NumPy's array and random-state rebuilders; plus classes
of the modules the user trusts (``--trust-module``). Anything else (a function or code object
cloudpickled by value, ``os.system``, ...) is refused. The result goes to SB3's ``load`` as
``custom_objects``, so SB3 unpickles nothing of ``data``.

A run's checkpoint (``sb3-vlog train --resume``, ``resume_experiment``) is read the same way by
:func:`safe_load_pickle`: its ``state.pkl``, the training env cloudpickled inside it, and its
``replay_buffer.pkl``. Besides the model's list, a checkpoint may name the classes of
``gymnasium.wrappers``, Gymnasium's ``EnvSpec`` and ``WrapperSpec``, MinAtar's games
(``minatar.environment``, ``minatar.environments``), ``torch.device`` and torch's dtypes, and
torch's tensor rebuilder (the random states); torch's storage rebuilder, which would call
``torch.load(weights_only=False)``, is replaced by one that reads with ``weights_only=True``. An env
of another module (a user's own) is refused unless its module is trusted. A refused name raises
:class:`RefusedGlobalError`, naming the file, the name and ``--trust-module``.

What it does not protect: the schedules rebuilt on load (``lr_schedule``, ``exploration_schedule``)
are replaced by ``None`` when they cannot be read safely (a lambda), and a ``learning_rate`` or
another entry that cannot be read safely is refused, naming it. SB3 reads the weights with
``torch.load(weights_only=True)``, which is safe. An allowed class is still called with arguments
from the file when it is rebuilt (or its ``__setstate__`` with the file's state), so a crafted file
may build sb3_vlog, SB3, gymnasium, MinAtar or torch objects (which can cost memory), though no
module outside the list is imported and no code from the file runs. The Python API's
``model.load_replay_buffer`` and ``load`` keep SB3's behaviour (plain pickle).
"""

from __future__ import annotations

import base64
import io
import os
import pickle
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import IO, Any

import torch as th

from sb3_vlog.common.save_util import read_saved_data
from sb3_vlog.common.trust import module_allowed

SAFE_CLASS_MODULES = (
    "sb3_vlog.common",
    "sb3_vlog.envs",
    "sb3_vlog.vlog",
    "sb3_vlog.baseline",
    "sb3_vlog.oracle_dqn",
    "sb3_vlog.suphx",
    "sb3_vlog.opd",
    "sb3_vlog.qrdqn",
    "sb3_vlog.ppo",
    "stable_baselines3.common.buffers",
    "stable_baselines3.common.policies",
    "stable_baselines3.common.torch_layers",
    "stable_baselines3.common.type_aliases",
    "stable_baselines3.common.utils",
    "stable_baselines3.dqn.policies",
    "stable_baselines3.ppo.policies",
    "sb3_contrib.common.maskable",
    "sb3_contrib.ppo_mask.policies",
    "sb3_contrib.qrdqn.policies",
    "gymnasium.spaces",
    "torch.nn.modules",
    "torch.optim",
    "numpy.random",
)
"""Modules (and their submodules) whose classes a saved model's entries may name."""

SAFE_BUILTINS = frozenset(
    {"object", "set", "frozenset", "slice", "range", "complex", "bytearray", "bytes", "dict", "list", "tuple"}
    | {"int", "float", "bool", "str"}
)
"""Builtin classes a saved entry may name."""

SAFE_FUNCTIONS = frozenset(
    {
        ("collections", "OrderedDict"),
        ("collections", "deque"),
        ("copyreg", "_reconstructor"),
        *((f"numpy.{core}.numeric", "_frombuffer") for core in ("core", "_core")),
        *((f"numpy.{core}.multiarray", name) for core in ("core", "_core") for name in ("_reconstruct", "scalar")),
        ("numpy", "dtype"),
        ("numpy", "ndarray"),
        ("numpy.random._pickle", "__generator_ctor"),
        ("numpy.random._pickle", "__bit_generator_ctor"),
        ("numpy.random._pickle", "__randomstate_ctor"),
        ("numpy.random.bit_generator", "__pyx_unpickle_SeedSequence"),
    }
)
"""Functions (and non-class objects) a saved entry may name: NumPy's and the standard library's rebuilders."""

CHECKPOINT_CLASS_MODULES = ("gymnasium.wrappers", "minatar.environment", "minatar.environments")
"""Modules (and their submodules) whose classes a run's checkpoint may name besides :data:`SAFE_CLASS_MODULES`:
the training env's wrappers, and MinAtar's games (the env of a ``sb3_vlog/NoisyMinAtar-*`` run)."""

CHECKPOINT_GLOBALS = frozenset(
    {
        ("gymnasium.envs.registration", "EnvSpec"),
        ("gymnasium.envs.registration", "WrapperSpec"),
        ("torch", "device"),
        ("torch._utils", "_rebuild_tensor_v2"),
    }
)
"""Single names a run's checkpoint may name besides those of a model (the env's spec, torch's device and
tensor rebuilder; torch's dtypes are allowed too, see ``SafeUnpickler.find_class``)."""


def _storage_from_bytes(raw: bytes) -> Any:
    """torch's ``torch.storage._load_from_bytes``, but reading with ``weights_only=True`` (no code from the file runs)."""
    return th.load(io.BytesIO(raw), weights_only=True)


CHECKPOINT_REPLACEMENTS = {("torch.storage", "_load_from_bytes"): _storage_from_bytes}
"""Names a checkpoint's pickles use (a tensor's storage) that are resolved to a safe stand-in."""

REBUILT_ON_LOAD = ("lr_schedule", "exploration_schedule")
"""Entries ``load`` rebuilds from the hyperparameters: ``None`` stands in when they cannot be read safely."""


def _in_modules(module: str, modules: Iterable[str]) -> bool:
    return any(module == m or module.startswith(m + ".") for m in modules)


def allowed_global(module: str, name: str, trusted: Iterable[str] = (), checkpoint: bool = False) -> bool:
    """
    Whether a pickle may name ``module.name`` (a class is checked once imported, see :class:`SafeUnpickler`).

    :param module: the module the pickle names
    :param name: the name in it
    :param trusted: modules (and packages) outside sb3_vlog the user trusts
    :param checkpoint: the pickle is part of a run's checkpoint (it may name the env's wrappers too)
    """
    if (module, name) in SAFE_FUNCTIONS:
        return True
    if module == "builtins":
        return name in SAFE_BUILTINS
    if checkpoint and ((module, name) in CHECKPOINT_GLOBALS or _in_modules(module, CHECKPOINT_CLASS_MODULES)):
        return True
    return _in_modules(module, SAFE_CLASS_MODULES) or module_allowed(module, trusted)


class RefusedGlobalError(pickle.UnpicklingError):
    """
    A pickle names something the restricted unpickler does not resolve.

    :param module: the module it names
    :param name: the name in it
    :param reason: why it is refused
    """

    def __init__(self, module: str, name: str, reason: str = "is not allowed") -> None:
        super().__init__(f"{module}.{name} {reason}")
        self.module = module
        self.name = name
        self.reason = reason


class SafeUnpickler(pickle.Unpickler):
    """
    An unpickler that resolves only :func:`allowed_global` names, and of the modules only classes.

    :param file: the pickle
    :param trusted: modules (and packages) outside sb3_vlog the user trusts
    :param checkpoint: the pickle is part of a run's checkpoint (:data:`CHECKPOINT_CLASS_MODULES`,
        :data:`CHECKPOINT_GLOBALS` and :data:`CHECKPOINT_REPLACEMENTS` apply too)
    """

    def __init__(self, file: IO[bytes], trusted: Iterable[str] = (), checkpoint: bool = False) -> None:
        super().__init__(file)
        self.trusted = tuple(trusted)
        self.checkpoint = checkpoint

    def find_class(self, module: str, name: str) -> Any:
        if self.checkpoint:
            if (module, name) in CHECKPOINT_REPLACEMENTS:
                return CHECKPOINT_REPLACEMENTS[module, name]
            if module == "torch" and isinstance(vars(th).get(name), th.dtype):
                return vars(th)[name]
        if not allowed_global(module, name, self.trusted, self.checkpoint):
            # a function of a module already imported (os.system) cannot be allowed by trusting its module
            imported = sys.modules.get(module)
            if imported is not None and not isinstance(vars(imported).get(name, type), type):
                raise RefusedGlobalError(module, name, "is not a class")
            raise RefusedGlobalError(module, name)
        obj = super().find_class(module, name)
        if not isinstance(obj, type) and (module, name) not in SAFE_FUNCTIONS | CHECKPOINT_GLOBALS:
            raise RefusedGlobalError(module, name, "is not a class")
        return obj


def safe_unpickle(raw: bytes, trusted: Iterable[str] = (), checkpoint: bool = False) -> Any:
    """``pickle.loads(raw)`` with :class:`SafeUnpickler`."""
    return SafeUnpickler(io.BytesIO(raw), trusted, checkpoint).load()


def refused_message(source: str, err: RefusedGlobalError) -> str:
    """The one-line error for a pickle (``source``: the file, or its entry) that names what :class:`SafeUnpickler` refuses."""
    what = f"{err.module}.{err.name}"
    if err.reason == "is not a class":
        return (
            f"{source} names {what}, which is not a class: it could only be loaded by running code from the file, "
            "which sb3_vlog does not do (--trust-module allows only classes of a module)."
        )
    package = err.module.split(".")[0]
    return (
        f"{source} names {what}, which sb3_vlog does not load from a file: if you trust whoever wrote it, pass "
        f"--trust-module {package} (trusted_modules=[{package!r}]) to allow the classes of {package}."
    )


def safe_load_pickle(path: str | os.PathLike[str], trusted: Iterable[str] = (), checkpoint: bool = True) -> Any:
    """
    ``pickle.load`` of a file with :class:`SafeUnpickler` (by default with a checkpoint's allowlist).

    :param path: the pickle file
    :param trusted: modules outside sb3_vlog the file may name classes of (``--trust-module``)
    :param checkpoint: also allow what a run's checkpoint needs (the env's wrappers, torch's tensors)
    :raises RefusedGlobalError: naming what the file names that is refused (see :func:`refused_message`)
    """
    with open(Path(path), "rb") as file:
        return SafeUnpickler(file, trusted, checkpoint).load()


def safe_custom_objects(path: str | os.PathLike[str] | io.BufferedIOBase, trusted: Iterable[str] = ()) -> dict[str, Any]:
    """
    Every pickled entry of a saved model's ``data``, read without running code from the file: pass
    the result as SB3's ``custom_objects`` to ``load``.

    :param path: the saved zip (or an open binary file)
    :param trusted: modules outside sb3_vlog the file may name (``--trust-module``)
    :raises ValueError: naming an entry that cannot be read without running code from the file
    """
    data = read_saved_data(path)
    if data is None:
        raise FileNotFoundError(f"no saved model at {path}.")
    name = getattr(path, "name", path)
    objects: dict[str, Any] = {}
    for key, value in data.items():
        if not (isinstance(value, dict) and ":serialized:" in value):
            continue
        try:
            objects[key] = safe_unpickle(base64.b64decode(value[":serialized:"]), trusted)
        except Exception as err:
            if key in REBUILT_ON_LOAD:
                objects[key] = None  # rebuilt by load from the saved hyperparameters
                continue
            raise ValueError(
                f"{name}: its entry {key!r} can only be loaded by running code from the file ({type(err).__name__}: {err}). "
                "If you trust whoever wrote it, pass --trust-module MODULE for the module it names, or load it with the "
                "Python API (AlgorithmClass.load(path)), which runs such code as SB3 does."
            ) from None
    return objects
