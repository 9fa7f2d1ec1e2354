"""Env ids the studies use beyond ``sb3_vlog.envs``: the oracle-hint bandit, for quick studies and tests."""

from __future__ import annotations

import importlib
from collections.abc import Iterable

from gymnasium.envs.registration import register, registry

TOY_ENV_ID = "sb3_vlog/OracleHintBandit-v0"
"""The oracle-hint bandit (:class:`sb3_vlog.envs.toy.OracleHintBandit`): one decision per episode, return 1 if right."""


def register_toy_envs() -> None:
    """Register :data:`TOY_ENV_ID` (idempotent)."""
    if TOY_ENV_ID not in registry:
        register(id=TOY_ENV_ID, entry_point="sb3_vlog.envs.toy:OracleHintBandit")


def import_env_modules(modules: Iterable[str]) -> None:
    """
    Import modules that register env ids (as rl-zoo3's ``--gym-packages``).

    :raises ImportError: naming the module that failed
    """
    for module in modules:
        try:
            importlib.import_module(module)
        except ImportError as err:
            raise ImportError(f"--env-module {module!r} could not be imported: {err}") from err


register_toy_envs()
