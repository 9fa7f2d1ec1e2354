"""One error style for the ``sb3-vlog`` commands: one line naming the problem, exit status 2.

``sb3-vlog`` runs every command through :func:`run_command`, and argument errors get the same
style from :class:`~sb3_vlog.commands.parsing.CommandParser`. Any error a command raises becomes a
single line on stderr, ``PROG: error: MESSAGE``, and the exit status 2 (130 for Ctrl-C). Errors the
user can fix (bad arguments, missing or existing files, a diverged run, a storage that cannot be
opened) are printed as their message; anything else also names its exception type. Set the
environment variable :data:`TRACEBACK_ENV` (``SB3_VLOG_TRACEBACK=1``) to get the full traceback
instead.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from collections.abc import Callable

TRACEBACK_ENV = "SB3_VLOG_TRACEBACK"
"""Environment variable: when set (to anything but ``0`` or empty), errors are raised with their traceback."""

EXIT_ERROR = 2
"""The exit status of a command that failed (argparse's status for bad arguments too)."""

EXIT_INTERRUPTED = 130
"""The exit status after Ctrl-C (128 + SIGINT)."""

USER_ERRORS: tuple[type[BaseException], ...] = (ValueError, OSError, ImportError, FloatingPointError, LookupError)
"""Errors shown by their message alone: what is wrong is in it (``FileNotFoundError`` is an ``OSError``)."""


def one_line(err: BaseException, with_type: bool = False) -> str:
    """
    The message of ``err`` on one line: its first non-empty line, whitespace collapsed.

    :param err: the exception
    :param with_type: prefix the exception's type name
    """
    text = str(err).strip()
    if isinstance(err, KeyError) and len(err.args) == 1:
        text = f"missing key {err.args[0]!r}"
    first = next((line for line in text.splitlines() if line.strip()), "")
    first = re.sub(r"\s+", " ", first).strip() or type(err).__name__
    return f"{type(err).__name__}: {first}" if with_type and first != type(err).__name__ else first


def _traceback_wanted() -> bool:
    return os.environ.get(TRACEBACK_ENV, "") not in ("", "0")


def report_error(prog: str, err: BaseException) -> int:
    """
    Print ``err`` as one line for command ``prog`` and return the exit status.

    :param prog: the command, e.g. ``"sb3-vlog mahjong train"``
    :param err: the exception
    :return: :data:`EXIT_INTERRUPTED` for Ctrl-C, else :data:`EXIT_ERROR`
    """
    if isinstance(err, KeyboardInterrupt):
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    message = one_line(err, with_type=not isinstance(err, USER_ERRORS))
    hint = "" if isinstance(err, USER_ERRORS) else f" (set {TRACEBACK_ENV}=1 for the traceback)"
    print(f"{prog}: error: {message}{hint}", file=sys.stderr)
    return EXIT_ERROR


def run_command(prog: str, func: Callable[[argparse.Namespace], int | None], args: argparse.Namespace) -> int:
    """
    Run a command's function with the one-line error style.

    :param prog: the command's name for messages
    :param func: the command, returning its exit status (``None`` means 0)
    :param args: the parsed arguments
    :return: the exit status
    """
    try:
        return int(func(args) or 0)
    except (Exception, KeyboardInterrupt) as err:
        if _traceback_wanted():
            raise
        return report_error(prog, err)
