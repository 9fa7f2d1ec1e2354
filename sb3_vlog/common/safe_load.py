"""Loading a saved model's pickled entries without running code from the file (the CLI's loaders).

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

What it does not protect: the schedules rebuilt on load (``lr_schedule``, ``exploration_schedule``)
are replaced by ``None`` when they cannot be read safely (a lambda), and a ``learning_rate`` or
another entry that cannot be read safely is refused, naming it. SB3 reads the weights with
``torch.load(weights_only=True)``, which is safe. A run's checkpoint ``state.pkl`` and
``replay_buffer.pkl`` are plain pickles (the env is cloudpickled) and are not covered: resume only
runs you made. An allowed class is still called with arguments from the file when it is rebuilt,
so a crafted file may build sb3_vlog, SB3, gymnasium or torch objects (which can cost memory),
though no module outside the list is imported and no code from the file runs.
"""

from __future__ import annotations

import base64
import io
import os
import pickle
from collections.abc import Iterable
from typing import Any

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

REBUILT_ON_LOAD = ("lr_schedule", "exploration_schedule")
"""Entries ``load`` rebuilds from the hyperparameters: ``None`` stands in when they cannot be read safely."""


def allowed_global(module: str, name: str, trusted: Iterable[str] = ()) -> bool:
    """Whether a pickle may name ``module.name`` (a class is checked once imported, see :class:`SafeUnpickler`)."""
    if (module, name) in SAFE_FUNCTIONS:
        return True
    if module == "builtins":
        return name in SAFE_BUILTINS
    return any(module == m or module.startswith(m + ".") for m in SAFE_CLASS_MODULES) or module_allowed(module, trusted)


class SafeUnpickler(pickle.Unpickler):
    """
    An unpickler that resolves only :func:`allowed_global` names, and of the modules only classes.

    :param file: the pickle
    :param trusted: modules (and packages) outside sb3_vlog the user trusts
    """

    def __init__(self, file: io.BytesIO, trusted: Iterable[str] = ()) -> None:
        super().__init__(file)
        self.trusted = tuple(trusted)

    def find_class(self, module: str, name: str) -> Any:
        if not allowed_global(module, name, self.trusted):
            raise pickle.UnpicklingError(f"{module}.{name} is not allowed")
        obj = super().find_class(module, name)
        if (module, name) not in SAFE_FUNCTIONS and not isinstance(obj, type):
            raise pickle.UnpicklingError(f"{module}.{name} is not a class")
        return obj


def safe_unpickle(raw: bytes, trusted: Iterable[str] = ()) -> Any:
    """``pickle.loads(raw)`` with :class:`SafeUnpickler`."""
    return SafeUnpickler(io.BytesIO(raw), trusted).load()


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
