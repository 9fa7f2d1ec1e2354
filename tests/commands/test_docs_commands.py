"""Every command line that README.md, docs/**/*.md and the Makefile show parses with today's parsers.

``sb3-vlog ...`` lines go through :func:`sb3_vlog.commands.build_parser`; ``python SCRIPT.py ...``
(and the Makefile's ``$(PY) SCRIPT.py ...``) through the ``build_parser()`` of that script, so a
renamed or removed option fails here, naming the page and the line. Lines are taken from the shell
blocks, the Makefile's recipes and complete inline commands (with an option, and no ``...``, ``[...]``
or placeholder); the changelog is left out, as it records the old spellings.
"""

from __future__ import annotations

import argparse
import importlib.util
import re
import shlex
from functools import cache
from pathlib import Path

import pytest

from sb3_vlog.commands import build_parser

ROOT = Path(__file__).resolve().parents[2]
SHELL_BLOCK = re.compile(r"```(?:bash|console|sh|shell)\n(.*?)```", re.S)
INLINE = re.compile(r"`((?:sb3-vlog|python) [^`]+)`")
PLACEHOLDER = re.compile(r"\.\.\.|\[|\b[A-Z]{2,}(?:_[A-Z]+)*\b")
# shell variables of the docs' loops: a value of the right kind for the option they stand for
VARIABLES = {"algo": "vlog", "objective": "bc", "seed": "0", "steps": "1000", "i": "1", "game": "Breakout", "(PY)": "python"}
COMMAND = re.compile(r"^(?:sb3-vlog|python3? \S+\.py)(?:\s|$)")


def _clean(line: str) -> str | None:
    """The command of one shell line, without prompt, redirections, pipes and shell variables."""
    line = line.strip().removeprefix("$ ")
    line = re.sub(r"\$\(PY\)", "python", line)
    if not COMMAND.match(line) or {"--help", "-h", "--version"} & set(line.split()):
        return None
    line = re.split(r"\s(?:[12]?>|&|\||;)", line)[0]
    return re.sub(r"\$\{?(\w+)\}?", lambda m: VARIABLES.get(m.group(1), m.group(1)), line)


def documented_commands() -> list[tuple[str, str]]:
    """(where, command line) of every command line shown to readers."""
    found = []
    pages = [*sorted((ROOT / "docs").rglob("*.md")), ROOT / "README.md"]
    for page in pages:
        if "_build" in page.parts or page.name == "changelog.md":
            continue
        text = page.read_text()
        where = str(page.relative_to(ROOT))
        for block in SHELL_BLOCK.findall(text):
            for line in block.replace("\\\n", " ").splitlines():
                if (command := _clean(line)) is not None:
                    found.append((where, command))
        for span in INLINE.findall(SHELL_BLOCK.sub("", text)):
            words = span.split()
            complete = "--" in span and not PLACEHOLDER.search(span) and not words[-1].startswith("-")
            if complete and (command := _clean(span)) is not None:
                found.append((where, command))
    for line in (ROOT / "Makefile").read_text().replace("\\\n", " ").splitlines():
        if line.startswith("\t") and (command := _clean(line)) is not None:
            found.append(("Makefile", command))
    return found


@cache
def script_parser(path: str) -> argparse.ArgumentParser:
    """The ``build_parser()`` of a script in the repository (benchmarks/, examples/, docs/scripts/)."""
    file = ROOT / path
    assert file.is_file(), f"no script {path}"
    spec = importlib.util.spec_from_file_location(f"_documented_{file.stem}", file)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert hasattr(module, "build_parser"), f"{path} has no build_parser(): its command lines cannot be checked"
    return module.build_parser()


def parse(line: str) -> argparse.Namespace:
    words = shlex.split(line, comments=True)
    if words[0] == "sb3-vlog":
        return build_parser().parse_args(words[1:])
    return script_parser(words[1]).parse_args(words[2:])


def test_the_docs_and_the_makefile_show_commands() -> None:
    found = documented_commands()
    assert len([line for _, line in found if line.startswith("sb3-vlog")]) >= 20
    assert any(where == "Makefile" and "hint_bandit.py" in line for where, line in found)
    assert any(line.startswith("python benchmarks/") for _, line in found)


@pytest.mark.parametrize(("page", "line"), documented_commands())
def test_documented_command_parses(page: str, line: str, capsys: pytest.CaptureFixture[str]) -> None:
    try:
        args = parse(line)
    except SystemExit as done:
        pytest.fail(f"{page}: `{line}` does not parse (exit {done.code}): {capsys.readouterr().err.strip()}")
    seeds = getattr(args, "seeds", None)
    given = re.search(r"--seeds\s+(\d+)(?=\s+-|\s*$)", line)
    # a lone --seeds K (K >= 2) is the old count form: today it trains seed K alone
    assert not (given and seeds == [int(given.group(1))] and seeds[0] >= 2), (
        f"{page}: `{line}` runs seed {seeds[0]} alone; list the seeds, e.g. --seeds 0-{seeds[0] - 1}"
    )


def test_a_removed_option_in_a_page_would_fail() -> None:
    with pytest.raises(SystemExit):
        parse("sb3-vlog study beta --study-name s --first-seed 3")
    with pytest.raises(SystemExit):
        parse("python benchmarks/hint_bandit.py --workers 2")
