"""What every ``sb3-vlog`` command shares: its help layout, its one-line argument errors, the common options.

- :class:`HelpFormatter` shows each option's default and keeps the example lines of an epilog as written.
- :class:`CommandParser` reports a bad argument as one line, ``PROG: error: MESSAGE``, exit status 2.
- :func:`add_command` adds a sub-command with its description, examples and exit statuses.
- :func:`add_threads`, :func:`add_progress`, :func:`add_device`, :func:`add_seed`, :func:`add_seeds`,
  :func:`add_jobs`, :func:`add_verbose`, :func:`add_eval_episodes` and :func:`add_env` give the same
  option the same name, meaning and help line in every command and script: ``--seeds`` is always a
  list (``0 1 2`` or ``0-7``), ``--jobs`` always parallel processes, ``--threads`` always torch's CPU
  threads with default 1, and ``--out`` always a directory; :func:`removed_option` makes an old
  spelling a one-line error naming today's.
- :func:`method_name` checks ``--algo`` against the method registry.
"""

from __future__ import annotations

import argparse
import re
import textwrap
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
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


def positive_int(value: str) -> int:
    """An argparse ``type``: an integer >= 1 (``--jobs``, ``--threads``)."""
    try:
        number = int(value)
    except ValueError:
        number = 0
    if number < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {value!r}")
    return number


# ---- one name, one meaning: the options several commands share ------------------------------------


DEFAULT_THREADS = 1
"""``--threads``' default in every command and script: one torch thread per process (start processes, not threads)."""


def add_threads(parser: argparse.ArgumentParser, what: str = "each run") -> argparse.Action:
    """``--threads N``: torch CPU threads, default :data:`DEFAULT_THREADS` (old spelling ``--torch-threads`` fails)."""
    action = parser.add_argument(
        "--threads", type=positive_int, default=DEFAULT_THREADS, metavar="N", help=f"torch CPU threads of {what}"
    )
    removed_option(parser, "--torch-threads", "use --threads N")
    return action


def set_threads(threads: int) -> None:
    """Check ``--threads`` (>= 1) and give torch that many CPU threads."""
    if threads < 1:
        raise ValueError(f"--threads must be >= 1, got {threads}.")
    import torch

    torch.set_num_threads(threads)


def add_progress(parser: argparse.ArgumentParser, default: bool, what: str = "training") -> argparse.Action:
    """``--progress`` / ``--no-progress``: show the progress bar or not (old spelling ``--progress-bar`` fails)."""
    action = parser.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=default,
        help=f"show the progress bar of {what}",
    )
    removed_option(parser, "--progress-bar", "use --progress (or --no-progress)")
    return action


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
    """``--eval-episodes N``: episodes per evaluation (old spelling ``--n-eval-episodes`` fails)."""
    action = parser.add_argument("--eval-episodes", type=int, default=default, dest=dest, metavar="N", help=help)
    removed_option(parser, "--n-eval-episodes", "use --eval-episodes N")
    return action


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


class RemovedOption(argparse.Action):
    """An old spelling of an option: hidden from ``--help``; giving it is a one-line error naming today's spelling."""

    def __init__(self, option_strings: Sequence[str], dest: str, *, hint: str, **kwargs: Any) -> None:
        kwargs.update(nargs="*", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
        super().__init__(option_strings, dest, **kwargs)
        self.hint = hint

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        parser.error(f"{option_string or self.option_strings[0]} is no longer an option: {self.hint}")


def removed_option(parser: argparse.ArgumentParser, old: str, hint: str) -> argparse.Action:
    """
    Make ``old`` a hidden option that fails with ``PROG: error: OLD is no longer an option: HINT``.

    :param parser: the command's parser
    :param old: the old option string, e.g. ``"--torch-threads"``
    :param hint: how to write it now, e.g. ``"use --threads N"``
    """
    return parser.add_argument(old, action=RemovedOption, dest=f"removed_{old.lstrip('-').replace('-', '_')}", hint=hint)


def seed_list(value: str) -> list[int]:
    """
    An argparse ``type`` for one word of ``--seeds``: a seed (``3``) or an inclusive range (``0-7``).

    :raises argparse.ArgumentTypeError: for anything else, naming the two forms
    """
    match = re.fullmatch(r"(\d+)(?:-(\d+))?", value.strip())
    if match is None:
        raise argparse.ArgumentTypeError(f"{value!r} is not a seed or a range of seeds (e.g. 3, or 0-7)")
    first, last = int(match.group(1)), int(match.group(2) or match.group(1))
    if last < first:
        raise argparse.ArgumentTypeError(f"the seed range {value!r} is empty: write it low to high, e.g. {last}-{first}")
    return list(range(first, last + 1))


class SeedsAction(argparse.Action):
    """Joins the words of ``--seeds`` (seeds and ranges) into one list of distinct seeds, in the order given."""

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        seeds = [seed for word in values for seed in word]
        repeated = sorted({seed for seed in seeds if seeds.count(seed) > 1})
        if repeated:
            parser.error(f"{option_string} names seed(s) {', '.join(map(str, repeated))} more than once")
        setattr(namespace, self.dest, seeds)


def add_seeds(parser: argparse.ArgumentParser, default: list[int] | None, what: str = "seeds") -> argparse.Action:
    """``--seeds SEED [SEED ...]``: a list of seeds, each a seed or an inclusive range (``--seeds 0-7``, ``--seeds 0 1``)."""
    return parser.add_argument(
        "--seeds",
        nargs="+",
        type=seed_list,
        action=SeedsAction,
        default=default,
        metavar="SEED",
        help=f"{what}: seeds or inclusive ranges, e.g. 0 1 2 or 0-7",
    )


def add_jobs(parser: argparse.ArgumentParser, default: int | None, what: str = "parallel processes") -> argparse.Action:
    """``--jobs N``: parallel processes (old spelling ``--workers``, see :func:`removed_option`)."""
    text = what if default is not None else f"{what} (default: one per core)"
    action = parser.add_argument("--jobs", type=positive_int, default=default, metavar="N", help=text)
    removed_option(parser, "--workers", "use --jobs N (parallel processes)")
    return action


def runs_to_resume(given: Sequence[str]) -> list[Path]:
    """
    The unfinished runs (a ``config.json`` without ``result.json``) at or below the ``--resume`` paths.

    :raises FileNotFoundError: a path holds no run directory
    :raises ValueError: every run there has finished
    """
    dirs: list[Path] = []
    for path in map(Path, given):
        found = [path] if (path / "config.json").is_file() else sorted(p.parent for p in path.rglob("config.json"))
        if not found:
            raise FileNotFoundError(f"--resume {path}: no run directory (config.json) there or below.")
        dirs += [d for d in found if not (d / "result.json").is_file()]
    if not dirs:
        raise ValueError(f"--resume {' '.join(map(str, given))}: every run there has already finished (result.json).")
    return dirs
