"""What every ``sb3-vlog`` command shares: its help layout, its one-line argument errors, the common options.

- :class:`HelpFormatter` shows each option's default and keeps the example lines of an epilog as written.
- :class:`CommandParser` reports a bad argument as one line, ``PROG: error: MESSAGE``, exit status 2.
- :func:`add_command` adds a sub-command with its description, examples and exit statuses.
- :func:`add_threads`, :func:`add_progress`, :func:`add_device`, :func:`add_seed`, :func:`add_verbose`,
  :func:`add_eval_episodes` and :func:`add_env` give the same option the same name, meaning and help
  line in every command; :func:`deprecated_alias` keeps an old spelling working, hidden from ``--help``,
  with a warning on stderr.
- :func:`method_name` checks ``--algo`` against the method registry.
"""

from __future__ import annotations

import argparse
import re
import sys
import textwrap
from collections.abc import Callable, Iterable, Sequence
from typing import Any, NoReturn

from sb3_vlog.commands.errors import EXIT_ERROR

NO_DEFAULT: tuple[Any, ...] = (None, False, argparse.SUPPRESS)
"""Defaults that mean "not given": ``--help`` shows none for them (nor for an empty list)."""


def has_default(action: argparse.Action) -> bool:
    """Whether ``--help`` should show the default of ``action`` (a value the command really uses)."""
    if isinstance(action, argparse.BooleanOptionalAction):
        return True  # --x / --no-x: which one is the default
    default = action.default
    if any(default is value for value in NO_DEFAULT) or (isinstance(default, (list, tuple)) and not default):
        return False
    return bool(action.option_strings) or action.nargs in (argparse.OPTIONAL, argparse.ZERO_OR_MORE)


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """
    The help of every ``sb3-vlog`` command: each option's default, and descriptions and epilogs whose
    indented lines (examples) are kept as written while their other lines are wrapped as paragraphs.
    """

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if "%(default)" in text or "(default" in text or not has_default(action):
            return text
        return f"{text} (default: %(default)s)"

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        out: list[str] = []
        paragraph: list[str] = []

        def flush() -> None:
            if paragraph:
                out.extend(textwrap.wrap(" ".join(paragraph), width, initial_indent=indent, subsequent_indent=indent))
                paragraph.clear()

        for line in text.splitlines():
            if line.strip() and not line[0].isspace():
                paragraph.append(line.strip())
                if line.rstrip().endswith(":"):  # a heading: its own line
                    flush()
                continue
            flush()
            out.append(indent + line if line.strip() else "")
        flush()
        return "\n".join(out)


class CommandParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line naming the problem, with exit status 2."""

    def error(self, message: str) -> NoReturn:
        message = re.sub(r"\s+", " ", message).strip()
        self.exit(EXIT_ERROR, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def epilog(examples: Sequence[str], notes: str = "") -> str:
    """
    The epilog of a command: its examples, one command line each, then ``notes`` (e.g. exit statuses).

    :param examples: command lines (comments start with ``#``)
    :param notes: paragraphs printed after the examples
    """
    text = "Examples:\n" + "\n".join(f"  {line}" for line in examples)
    return f"{text}\n\n{notes}" if notes else text


def add_command(
    subparsers: Any,
    name: str,
    *,
    help: str,
    description: str,
    examples: Sequence[str],
    notes: str = "",
    **kwargs: Any,
) -> argparse.ArgumentParser:
    """
    Add sub-command ``name``, with the shared help layout.

    :param subparsers: the collection from ``add_subparsers``
    :param help: one line in the parent's list of commands
    :param description: what the command does (shown first by its ``--help``)
    :param examples: command lines shown under "Examples:"
    :param notes: paragraphs after the examples (exit statuses, ...)
    """
    parser: argparse.ArgumentParser = subparsers.add_parser(
        name,
        help=help,
        description=description,
        epilog=epilog(examples, notes),
        formatter_class=HelpFormatter,
        **kwargs,
    )
    return parser


def set_command(parser: argparse.ArgumentParser, func: Callable[[argparse.Namespace], int | None]) -> None:
    """Make ``func`` the command that ``parser`` runs (``sb3-vlog`` runs it with the one-line error style)."""
    parser.set_defaults(func=func, command_prog=parser.prog)


# ---- one name, one meaning: the options several commands share ------------------------------------


def add_threads(parser: argparse.ArgumentParser, default: int | None, what: str = "each run") -> argparse.Action:
    """``--threads N``: torch CPU threads (old spelling ``--torch-threads``, see :func:`deprecated_alias`)."""
    text = f"torch CPU threads of {what}"
    if default is None:
        text += " (default: torch's choice, usually one per core)"
    return parser.add_argument("--threads", type=int, default=default, metavar="N", help=text)


def add_progress(parser: argparse.ArgumentParser, default: bool, what: str = "training") -> argparse.Action:
    """``--progress`` / ``--no-progress``: show the progress bar or not."""
    return parser.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=default,
        help=f"show the progress bar of {what}",
    )


def add_device(parser: argparse.ArgumentParser, what: str = "torch device") -> argparse.Action:
    """``--device``: the torch device."""
    return parser.add_argument("--device", default="auto", help=f"{what}: auto, cpu, cuda or cuda:N")


def add_seed(parser: argparse.ArgumentParser, default: int | None, help: str) -> argparse.Action:
    """``--seed``: one seed."""
    return parser.add_argument("--seed", type=int, default=default, help=help)


def add_verbose(parser: argparse.ArgumentParser) -> argparse.Action:
    """``--verbose``: SB3's verbosity."""
    return parser.add_argument(
        "--verbose", type=int, default=0, choices=(0, 1, 2), help="SB3 verbosity: 0 quiet, 1 info, 2 debug"
    )


def add_eval_episodes(
    parser: argparse.ArgumentParser, help: str, dest: str = "eval_episodes", default: int | None = 10
) -> argparse.Action:
    """``--eval-episodes N``: episodes per evaluation (old spelling ``--n-eval-episodes``)."""
    return parser.add_argument("--eval-episodes", type=int, default=default, dest=dest, metavar="N", help=help)


def add_env(parser: argparse.ArgumentParser, help: str, dest: str = "env") -> argparse.Action:
    """``--env ENV``: a Gymnasium env id."""
    return parser.add_argument("--env", dest=dest, metavar="ENV", help=help)


def method_name(names: Callable[[], Iterable[str]] | None = None, what: str = "method") -> Callable[[str], str]:
    """
    An argparse ``type`` that accepts the registered method names only.

    :param names: the valid names (default :func:`sb3_vlog.registry.method_names`), looked up when parsing
    :param what: what the names are, for the error message
    """

    def check(value: str) -> str:
        if names is None:
            from sb3_vlog.registry import method_names

            valid = list(method_names())
        else:
            valid = list(names())
        if value not in valid:
            raise argparse.ArgumentTypeError(f"unknown {what} {value!r}; valid names: {', '.join(valid)}")
        return value

    check.__name__ = what
    return check


class DeprecatedAlias(argparse.Action):
    """An old spelling of an option: hidden from ``--help``, it sets what the new one sets, after a warning."""

    def __init__(self, option_strings: Sequence[str], dest: str, *, replacement: str, **kwargs: Any) -> None:
        kwargs.setdefault("default", argparse.SUPPRESS)
        super().__init__(option_strings, dest, help=argparse.SUPPRESS, **kwargs)
        self.replacement = replacement

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        warn_deprecated(parser.prog, option_string or self.option_strings[0], self.replacement)
        setattr(namespace, self.dest, self.const if self.nargs == 0 else values)


def warn_deprecated(prog: str, old: str, replacement: str) -> None:
    """One line on stderr: ``old`` is deprecated, use ``replacement``."""
    from sb3_vlog.common.deprecation import REMOVED_IN

    print(
        f"{prog}: warning: {old} is deprecated and will be removed in sb3_vlog {REMOVED_IN}; use {replacement}",
        file=sys.stderr,
    )


def deprecated_alias(
    parser: argparse.ArgumentParser, old: str, new: argparse.Action, *, const: Any = None, replacement: str | None = None
) -> argparse.Action:
    """
    Keep ``old`` working as a hidden, warning spelling of the option ``new``.

    :param parser: the command's parser
    :param old: the old option string, e.g. ``"--torch-threads"``
    :param new: the action of the new option (what ``add_argument`` returned)
    :param const: for a flag (``new`` takes no value), the value that ``old`` sets
    :param replacement: how to write it now (default: ``new``'s first option string)
    """
    use = replacement or new.option_strings[0]
    if new.nargs == 0 or const is not None:
        return parser.add_argument(old, action=DeprecatedAlias, dest=new.dest, nargs=0, const=const, replacement=use)
    value: dict[str, Any] = {"nargs": new.nargs, "metavar": new.metavar}
    if new.type is not None:
        value["type"] = new.type
    return parser.add_argument(old, action=DeprecatedAlias, dest=new.dest, replacement=use, **value)
