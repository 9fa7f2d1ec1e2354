"""Every ``sb3-vlog`` command's ``--help``: a description, an example, a help line and the default of every option.

The commands are found by walking the parser tree, so a new command is checked without being listed here.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator

import pytest

from sb3_vlog.commands import build_parser
from sb3_vlog.commands.parsing import has_default


def walk(parser: argparse.ArgumentParser) -> Iterator[argparse.ArgumentParser]:
    """``parser`` and every sub-command below it, each once."""
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            seen: set[int] = set()
            for sub in action.choices.values():
                if id(sub) not in seen:
                    seen.add(id(sub))
                    yield from walk(sub)


def commands() -> list[argparse.ArgumentParser]:
    return list(walk(build_parser()))


def test_the_walk_finds_every_command_group() -> None:
    progs = {p.prog for p in commands()}
    assert {"sb3-vlog", "sb3-vlog train", "sb3-vlog plot", "sb3-vlog mahjong", "sb3-vlog study"} <= progs
    assert {"sb3-vlog mahjong train", "sb3-vlog study beta", "sb3-vlog study plot", "sb3-vlog study show"} <= progs
    assert len(progs) >= 15


@pytest.mark.parametrize("parser", commands(), ids=lambda p: p.prog.replace(" ", "_"))
def test_help_has_description_example_and_defaults(parser: argparse.ArgumentParser, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COLUMNS", "10000")  # one line per option: no wrapping inside "(default: ...)"
    text = parser.format_help()
    assert parser.description and parser.description.strip(), f"{parser.prog}: no description"
    assert parser.epilog and "Example" in parser.epilog, f"{parser.prog}: no example in the epilog"
    assert "Example" in text  # and --help shows it
    formatter = parser._get_formatter()
    for action in parser._actions:
        if action.help == argparse.SUPPRESS:  # the removed spellings, hidden: they fail with a hint
            continue
        name = "/".join(action.option_strings) or action.dest
        assert action.help and action.help.strip(), f"{parser.prog} {name}: no help line"
        if isinstance(action, argparse._SubParsersAction):
            continue
        shown = formatter._expand_help(action)
        assert shown in text, f"{parser.prog} {name}: help not shown as expanded"
        if has_default(action):
            assert f"(default: {action.default})" in shown, f"{parser.prog} {name}: default {action.default!r} not shown"


def test_a_none_or_false_default_is_not_shown_as_such(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COLUMNS", "10000")
    for parser in commands():
        assert "(default: None)" not in parser.format_help(), parser.prog
        assert "(default: [])" not in parser.format_help(), parser.prog


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    from sb3_vlog.commands import main
    from sb3_vlog.version import __version__

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"sb3-vlog {__version__}"
