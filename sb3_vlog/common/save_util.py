"""What a saved model says about itself, read before SB3's ``load`` rebuilds it.

Every sb3_vlog algorithm saves its own class under :data:`SAVED_CLASS_KEY` (``"module:QualName"``,
a plain JSON string of the zip's ``data`` entry). ``load`` reads it first, so a zip saved by another
class (another sb3_vlog method, or SB3's DQN) is refused with an error naming both classes, before
any of its pickled entries is unpickled.

.. warning::

    As in SB3, a saved model holds cloudpickled entries (the policy class, the learning-rate
    schedule, classes in ``policy_kwargs``) that run code when they are loaded. Load only files
    you trust.
"""

from __future__ import annotations

import io
import json
import os
import pathlib
import zipfile
from typing import Any

SAVED_CLASS_KEY = "sb3_vlog_class"
"""The entry of a saved model's ``data`` that names the algorithm class that saved it."""


def class_path(cls: type) -> str:
    """``"module:QualName"`` of a class."""
    return f"{cls.__module__}:{cls.__qualname__}"


def class_name_of(path: str) -> str:
    """The class name of a ``"module:QualName"`` string."""
    return path.rpartition(":")[2] or path


def _zip_path(path: str | os.PathLike[str]) -> pathlib.Path:
    p = pathlib.Path(path)
    if not p.exists() and p.suffix != ".zip" and pathlib.Path(f"{p}.zip").exists():
        return pathlib.Path(f"{p}.zip")  # as SB3's load: "model" means "model.zip"
    return p


def read_saved_data(path: str | os.PathLike[str] | io.BufferedIOBase) -> dict[str, Any] | None:
    """
    The raw JSON of a saved model's ``data`` entry, nothing unpickled.

    :param path: the zip (``model`` is read as ``model.zip`` as SB3 does), or an open binary file
        (its position is restored)
    :return: the entries, or ``None`` when the file does not exist (SB3's ``load`` then says so)
    :raises ValueError: when the file is not a zip with a ``data`` entry
    """
    name = getattr(path, "name", path) if isinstance(path, io.IOBase) else path
    try:
        if isinstance(path, io.IOBase):
            position = path.tell()
            try:
                with zipfile.ZipFile(path) as archive:
                    raw = archive.read("data")
            finally:
                path.seek(position)
        else:
            file = _zip_path(path)
            if not file.is_file():
                return None
            with zipfile.ZipFile(file) as archive:
                raw = archive.read("data")
        data = json.loads(raw)
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{name} is not a saved SB3 model (a .zip with a 'data' entry): {err}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{name} is not a saved SB3 model: its 'data' entry is not a JSON object.")
    return data


def policy_module_of(data: dict[str, Any]) -> str | None:
    """The module of the saved policy class (SB3 stores it beside the pickled class), if any."""
    policy = data.get("policy_class")
    module = policy.get("__module__") if isinstance(policy, dict) else None
    return str(module) if module is not None else None


def _library_of(module: str) -> str:
    """A reader's name for the algorithm behind a policy module: ``stable_baselines3.dqn.policies`` -> SB3's DQN."""
    parts = module.split(".")
    library = {"stable_baselines3": "SB3", "sb3_contrib": "sb3-contrib"}.get(parts[0], parts[0])
    if len(parts) >= 3 and parts[-1] == "policies":
        return f"{library}'s {parts[-2].upper()}"
    return f"{library} ({module})"


def check_saved_class(cls: type, data: dict[str, Any], name: str, expected_policy_module: str | None = None) -> None:
    """
    Refuse a saved model that another class saved.

    :param cls: the class whose ``load`` is running
    :param data: the raw ``data`` entry (:func:`read_saved_data`)
    :param name: the file (for the message)
    :param expected_policy_module: for files saved before the class was stored: the module the
        policy class of ``cls`` lives in (only this much can be checked without unpickling)
    :raises ValueError: naming the class that saved the file and ``cls``
    """
    saved = data.get(SAVED_CLASS_KEY)
    wanted = class_path(cls)
    if isinstance(saved, str):
        if saved != wanted:
            other = class_name_of(saved)
            raise ValueError(
                f"{name} holds a model saved by {other} ({saved}), not by {cls.__name__}: load it with {other}.load(...), "
                "or with sb3_vlog.offline.load_model(path), which picks the class from the file."
            )
        return
    module = policy_module_of(data)
    if module is None:
        raise ValueError(f"{name} names no policy class; it was not saved by {cls.__name__}.save.")
    if not module.startswith("sb3_vlog."):
        raise ValueError(
            f"{name} was saved by {_library_of(module)} (policy module {module!r}), not by sb3_vlog's {cls.__name__}: "
            "load it with the class that saved it."
        )
    if expected_policy_module is not None and module != expected_policy_module:
        raise ValueError(
            f"{name} was saved by another sb3_vlog method (policy module {module!r}, {cls.__name__}'s is "
            f"{expected_policy_module!r}): load it with the class that saved it, or with sb3_vlog.offline.load_model(path)."
        )


def canonical(value: Any) -> Any:
    """``value`` with tuples as lists, recursively: the form a JSON round trip gives."""
    if isinstance(value, dict):
        return {k: canonical(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [canonical(v) for v in value]
    return value


def policy_kwargs_differences(given: dict[str, Any], stored: dict[str, Any]) -> list[str]:
    """
    The keys whose values differ between two ``policy_kwargs`` (tuples and lists compare equal).

    :return: one ``"key: stored X, given Y"`` line per difference
    """
    a, b = canonical(given), canonical(stored)

    def shown(d: dict[str, Any], key: str) -> str:
        return repr(d[key]) if key in d else "(absent)"

    return [
        f"{key}: stored {shown(b, key)}, given {shown(a, key)}"
        for key in sorted(set(a) | set(b), key=str)
        if a.get(key, ...) != b.get(key, ...)
    ]
