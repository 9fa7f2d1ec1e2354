"""Import the packages of the optional ``envs`` extra with an error that says how to install them."""

from __future__ import annotations

import contextlib
import importlib
import logging
from collections.abc import Iterator
from types import ModuleType

ENVS_EXTRA_HINT = "pip install 'sb3-vlog[envs]'"


@contextlib.contextmanager
def _quiet_root_logger() -> Iterator[None]:
    """
    Keep a package's import-time ``logging.warning`` off the root logger.

    ``minatar`` warns through the root logger when seaborn is missing (we never use its renderer),
    and a first ``logging.warning`` call also installs a handler on the user's root logger. A
    temporary handler prevents that installation and a temporary level keeps the message out.
    """
    root = logging.getLogger()
    handler = logging.NullHandler()
    previous_level = root.level
    root.addHandler(handler)
    root.setLevel(logging.ERROR)
    try:
        yield
    finally:
        root.setLevel(previous_level)
        root.removeHandler(handler)


def import_optional(module: str, env_name: str) -> ModuleType:
    """
    Import a package of the ``envs`` extra.

    :param module: the module to import (``"minatar"``, ``"pymahjong"``)
    :param env_name: the environment that needs it, named in the error message
    :return: the imported module
    :raises ImportError: naming the missing package and the install command
    """
    try:
        with _quiet_root_logger():
            return importlib.import_module(module)
    except ImportError as err:
        raise ImportError(
            f"{env_name} needs the {module!r} package, which is not installed ({err}). "
            f"Install the environments extra: {ENVS_EXTRA_HINT}"
        ) from err
