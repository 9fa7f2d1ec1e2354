"""The ``sb3-vlog`` command.

Each group of sub-commands lives with the code it drives and registers itself here through a
``register(subparsers)`` function; groups with optional dependencies are imported only when
their command runs, so ``sb3-vlog --help`` works without the extras.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

# command group -> module that defines ``register(subparsers)``
COMMAND_GROUPS: dict[str, str] = {
    "train": "sb3_vlog.experiments.cli",
    "plot": "sb3_vlog.experiments.cli",
    "mahjong": "sb3_vlog.mahjong.cli",
    "study": "sb3_vlog.tune.cli",
}


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """
    The argument parser, with every command group whose module can be imported.

    :param only: register only this command group (the one being run)
    """
    from sb3_vlog.version import __version__

    parser = argparse.ArgumentParser(
        prog="sb3-vlog",
        description="VLOG and oracle-guiding baselines for SB3.",
        epilog="examples:\n"
        "  sb3-vlog train --env sb3_vlog/Maze-v0 --algo vlog baseline --seeds 0 1 --steps 100000 --jobs 2\n"
        "  sb3-vlog plot runs --metric success --pca\n"
        "  sb3-vlog COMMAND --help",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    subparsers.required = True
    done: set[str] = set()
    for group, module_name in COMMAND_GROUPS.items():
        if (only is not None and group != only) or module_name in done:
            continue
        try:
            module = importlib.import_module(module_name)
        except ImportError as err:
            sub = subparsers.add_parser(group, help=f"(unavailable: {err})")
            sub.set_defaults(func=_unavailable(group, err))
            continue
        module.register(subparsers)
        done.add(module_name)
    return parser


def _unavailable(group: str, err: ImportError):  # type: ignore[no-untyped-def]
    def run(_args: argparse.Namespace) -> int:
        print(
            f"sb3-vlog {group}: a dependency is missing ({err}). Install the extras: pip install 'sb3-vlog[dev]'",
            file=sys.stderr,
        )
        return 2

    return run


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``sb3-vlog``."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    first = next((a for a in args_list if not a.startswith("-")), None)
    parser = build_parser(only=first if first in COMMAND_GROUPS else None)
    args = parser.parse_args(args_list)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
