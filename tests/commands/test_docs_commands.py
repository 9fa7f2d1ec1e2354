"""Every ``sb3-vlog`` command line in the docs' shell blocks parses with today's options, without a deprecation warning."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from sb3_vlog.commands import build_parser

ROOT = Path(__file__).resolve().parents[2]
SHELL_BLOCK = re.compile(r"```(?:bash|console|sh|shell)\n(.*?)```", re.S)
# shell variables of the docs' loops: a value of the right kind for the option they stand for
VARIABLES = {"algo": "vlog", "seed": "0", "steps": "1000", "i": "1", "game": "Breakout"}


def documented_commands() -> list[tuple[str, str]]:
    found = []
    pages = [*sorted((ROOT / "docs").rglob("*.md")), ROOT / "README.md"]
    for page in pages:
        if "_build" in page.parts:
            continue
        for block in SHELL_BLOCK.findall(page.read_text()):
            for line in block.replace("\\\n", " ").splitlines():
                line = line.strip().removeprefix("$ ")
                if line.startswith("sb3-vlog ") and not {"--help", "-h", "--version"} & set(line.split()):
                    line = re.split(r"\s(?:[12]?>|&|\||;)", line)[0]  # redirections, background, pipes
                    line = re.sub(r"\$\{?(\w+)\}?", lambda m: VARIABLES.get(m.group(1), m.group(1)), line)
                    found.append((str(page.relative_to(ROOT)), line))
    return found


def test_the_docs_show_commands() -> None:
    assert len(documented_commands()) >= 20


@pytest.mark.parametrize(("page", "line"), documented_commands())
def test_documented_command_parses(page: str, line: str, capsys: pytest.CaptureFixture[str]) -> None:
    try:
        build_parser().parse_args(shlex.split(line, comments=True)[1:])
    except SystemExit as done:
        pytest.fail(f"{page}: `{line}` does not parse (exit {done.code}): {capsys.readouterr().err.strip()}")
    err = capsys.readouterr().err
    assert "deprecated" not in err, f"{page}: `{line}` uses an old spelling: {err.strip()}"
