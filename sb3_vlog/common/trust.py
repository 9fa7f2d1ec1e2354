"""Which modules sb3_vlog imports because a file told it to.

A study database (its stored ``env_modules`` and env id) and a model file (the class named in it)
can name Python modules to import. Whoever can write such a file could then run code on every
machine that reads it, so sb3_vlog imports a module named there only when it is one of its own
(``sb3_vlog`` or ``sb3_vlog.*``) or the user trusts it explicitly (``--trust-module NAME``, or a
``trusted_modules`` argument). Trusting ``pkg`` trusts ``pkg.*`` too.

This does not make untrusted model files safe: like every SB3 model, a saved zip holds
cloudpickled entries that run code when loaded. Load only files you trust.
"""

from __future__ import annotations

from collections.abc import Iterable

OWN_PACKAGE = "sb3_vlog"


def module_allowed(module: str, trusted: Iterable[str] = ()) -> bool:
    """
    Whether ``module`` may be imported on a file's word.

    :param module: a dotted module name
    :param trusted: modules (or packages) the user trusts
    :return: True for ``sb3_vlog`` and its submodules, and for trusted modules and their submodules
    """
    for allowed in (OWN_PACKAGE, *trusted):
        allowed = allowed.strip()
        if allowed and (module == allowed or module.startswith(allowed + ".")):
            return True
    return False


def check_trusted(module: str, trusted: Iterable[str], source: str) -> None:
    """
    Refuse to import a module that a file names, unless it may be (:func:`module_allowed`).

    :param module: the module the file names
    :param trusted: the modules the user trusts
    :param source: where the name comes from, for the message (e.g. "the study's env_modules")
    :raises ValueError: naming the module, where it comes from, and the flag that trusts it
    """
    if not module_allowed(module, trusted):
        raise ValueError(
            f"{source} names the module {module!r}, which is not part of sb3_vlog; it is imported only when you "
            f"trust it: pass --trust-module {module} (trusted_modules=[{module!r}]) if you trust whoever wrote that file."
        )


def env_id_module(env_id: str) -> str | None:
    """The module Gymnasium imports for an env id of the form ``module:EnvName-v0`` (``None`` otherwise)."""
    module, sep, _ = env_id.partition(":")
    return module if sep and module else None
