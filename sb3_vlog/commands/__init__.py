"""The ``sb3-vlog`` command: every command-line interface of sb3_vlog, in one package at the top.

- ``sb3-vlog train`` and ``sb3-vlog plot`` (:mod:`sb3_vlog.commands.train`): online runs and their plots;
- ``sb3-vlog mahjong ...`` (:mod:`sb3_vlog.commands.mahjong`): offline Mahjong datasets, training,
  accuracy and matches;
- ``sb3-vlog study ...`` (:mod:`sb3_vlog.commands.study`): Optuna beta studies and searches.

Nothing else in sb3_vlog imports this package (an import-linter contract holds it): the commands
drive the library, never the other way round. Each group registers its sub-commands through a
``register(subparsers)`` function; a group is imported only when it runs (or for ``--help``), and a
group whose optional dependencies are missing is listed as unavailable instead of breaking
``sb3-vlog --help``. Every command shares the help layout, the option names and the one-line error
style of :mod:`sb3_vlog.commands.parsing` and :mod:`sb3_vlog.commands.errors`.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from sb3_vlog.commands.errors import EXIT_ERROR, run_command
from sb3_vlog.commands.parsing import CommandParser, HelpFormatter, epilog

# command group -> module that defines ``register(subparsers)``
COMMAND_GROUPS: dict[str, str] = {
    "train": "sb3_vlog.commands.train",
    "plot": "sb3_vlog.commands.train",
    "mahjong": "sb3_vlog.commands.mahjong",
    "study": "sb3_vlog.commands.study",
}


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """
    The argument parser, with every command group whose module can be imported.

    :param only: register only this command group (the one being run)
    """
    from sb3_vlog.version import __version__

    parser = CommandParser(
        prog="sb3-vlog",
        description="VLOG and oracle-guiding baselines for SB3: train and plot the paper's online experiments, "
        "offline Mahjong (datasets, training, accuracy, matches) and Optuna studies. "
        "Run sb3-vlog COMMAND --help for each command.",
        epilog=epilog(
            [
                "sb3-vlog train --env sb3_vlog/Maze-v0 --algo vlog baseline --seeds 0 1 --steps 100000 --jobs 2",
                "sb3-vlog plot runs --metric success --pca",
                "sb3-vlog COMMAND --help",
            ],
            "Errors print one line naming the problem and exit with status 2; set SB3_VLOG_TRACEBACK=1 for the "
            "full traceback.",
        ),
        formatter_class=HelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", help="the command to run")
    subparsers.required = True
    done: set[str] = set()
    for group, module_name in COMMAND_GROUPS.items():
        if (only is not None and group != only) or module_name in done:
            continue
        try:
            module = importlib.import_module(module_name)
        except ImportError as err:
            _add_unavailable(subparsers, group, err)
            continue
        module.register(subparsers)
        done.add(module_name)
    return parser


def _add_unavailable(subparsers: argparse._SubParsersAction, group: str, err: ImportError) -> None:
    """A command group whose dependencies are missing: its ``--help`` and its run say what to install."""
    hint = "pip install 'sb3-vlog[dev]'"
    sub = subparsers.add_parser(
        group,
        help=f"(unavailable: {err})",
        description=f"sb3-vlog {group} needs a dependency that is missing ({err}).",
        epilog=epilog([hint]),
        formatter_class=HelpFormatter,
    )

    def run(_args: argparse.Namespace) -> int:
        raise ImportError(f"a dependency is missing ({err}). Install the extras: {hint}")

    sub.set_defaults(func=run, command_prog=sub.prog)


def main(argv: Sequence[str] | None = None) -> int:
    """
    Entry point of ``sb3-vlog``: parse the arguments and run the command.

    :param argv: the arguments (default ``sys.argv[1:]``)
    :return: the exit status: 0 success, 1 some run or trial failed, 2 an error (one line on stderr), 130 Ctrl-C
    """
    args_list = list(sys.argv[1:] if argv is None else argv)
    first = next((a for a in args_list if not a.startswith("-")), None)
    parser = build_parser(only=first if first in COMMAND_GROUPS else None)
    try:
        args = parser.parse_args(args_list)
    except SystemExit as done:  # --help, --version (0) or a bad argument (2, one line already printed)
        return done.code if isinstance(done.code, int) else EXIT_ERROR
    prog = getattr(args, "command_prog", None) or f"sb3-vlog {args.command}"
    return run_command(prog, args.func, args)


__all__ = ["COMMAND_GROUPS", "build_parser", "main"]
