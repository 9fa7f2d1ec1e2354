"""What a saved model says about itself, read before SB3's ``load`` rebuilds it, and how it is written.

Every sb3_vlog algorithm saves its own class under :data:`SAVED_CLASS_KEY` (``"module:QualName"``,
a plain JSON string of the zip's ``data`` entry). ``load`` reads it first, so a zip saved by another
class (another sb3_vlog method, or SB3's DQN) is refused with an error naming both classes, before
any of its pickled entries is unpickled. ``save`` writes a temporary file and renames it over the
old one (:func:`save_model_atomically`), so a failed save leaves the previous file loadable.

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
import tempfile
import warnings
import zipfile
from collections.abc import Callable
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


def default_mode(base: int = 0o666) -> int:
    """The permissions ``open`` / ``mkdir`` would give (``base`` less the umask): 0o666 for files, 0o777 for folders."""
    umask = os.umask(0)
    os.umask(umask)
    return base & ~umask


def _new_file_mode(path: pathlib.Path) -> int:
    """The permissions a file written at ``path`` gets: those of the file it replaces, else the umask's default."""
    try:
        return path.stat().st_mode & 0o777
    except FileNotFoundError:
        return default_mode()


def replace_atomically(path: str | os.PathLike[str], write: Callable[[io.BufferedIOBase], None]) -> pathlib.Path:
    """
    Write a file through ``write`` into a temporary file beside ``path``, then rename it over
    ``path``: a reader sees the old file or the new one, never a part, and a write that fails (a
    full disk, a file-size limit, an exception in ``write``) leaves the old file as it was and no
    temporary file behind.

    :param path: the file to write (its folder is created if needed)
    :param write: writes the content into the open binary file it is given
    :return: ``path``
    """
    target = pathlib.Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    tmp = pathlib.Path(tmp_name)
    try:
        with os.fdopen(fd, "w+b") as file:
            write(file)
            file.flush()
            os.fsync(file.fileno())
        os.chmod(tmp, _new_file_mode(target))
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return target


def write_json(path: str | os.PathLike[str], value: Any) -> pathlib.Path:
    """Write ``value`` as indented JSON to ``path``, atomically (see :func:`replace_atomically`)."""
    text = json.dumps(value, indent=2).encode()

    def write(file: io.BufferedIOBase) -> None:
        file.write(text)

    return replace_atomically(path, write)


def save_model_atomically(save: Callable[[io.BufferedIOBase], None], path: str | os.PathLike[str] | io.BufferedIOBase) -> None:
    """
    SB3's ``save`` of a model, made atomic for a path (see :func:`replace_atomically`): SB3 writes
    ``path`` in place, so a failed save (a full disk) destroyed the previous file.

    :param save: SB3's ``save`` of the model, bound to its ``exclude`` / ``include`` arguments
    :param path: where to save, as SB3's ``save`` takes it (``"model"`` is written as ``model.zip``);
        an open file is written directly
    """
    if isinstance(path, io.IOBase):
        save(path)  # type: ignore[arg-type]
        return
    target = pathlib.Path(path)
    if target.suffix == "":
        target = pathlib.Path(f"{target}.zip")  # as SB3's save
    if target.is_dir():
        warnings.warn(f"Path '{target}' is a folder. Will save instead to {target}_2", stacklevel=3)  # as SB3
        target = pathlib.Path(f"{target}_2")
    replace_atomically(target, save)
