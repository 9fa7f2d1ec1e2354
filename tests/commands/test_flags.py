"""One meaning per flag in every command and script; the old spellings and modules are gone, each with a hint."""

from __future__ import annotations

import argparse
import importlib
import importlib.util
from pathlib import Path

import pytest

from sb3_vlog.commands import build_parser
from sb3_vlog.commands.parsing import DEFAULT_THREADS, SeedsAction, seed_list

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = sorted([*(ROOT / "benchmarks").glob("*.py"), *(ROOT / "examples").glob("*.py")])


def all_parsers() -> dict[str, argparse.ArgumentParser]:
    """Every ``sb3-vlog`` command and every script's parser, by prog."""
    found: dict[str, argparse.ArgumentParser] = {}
    stack = [build_parser()]
    while stack:
        parser = stack.pop()
        found[parser.prog] = parser
        stack += [s for a in parser._actions if isinstance(a, argparse._SubParsersAction) for s in a.choices.values()]
    for path in SCRIPTS:
        spec = importlib.util.spec_from_file_location(f"_flags_{path.stem}", path)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        found[f"{path.parent.name}/{path.name}"] = module.build_parser()
    return found


PARSERS = all_parsers()


def option(parser: argparse.ArgumentParser, name: str) -> argparse.Action | None:
    return next((a for a in parser._actions if name in a.option_strings and a.help != argparse.SUPPRESS), None)


def test_every_script_and_command_is_seen() -> None:
    assert {"sb3-vlog train", "sb3-vlog study beta", "sb3-vlog mahjong arena", "benchmarks/hint_bandit.py"} <= set(PARSERS)
    assert "examples/quickstart.py" in PARSERS


@pytest.mark.parametrize("prog", sorted(p for p in PARSERS if option(PARSERS[p], "--seeds")))
def test_seeds_is_a_list_with_ranges_everywhere(prog: str) -> None:
    seeds = option(PARSERS[prog], "--seeds")
    assert isinstance(seeds, SeedsAction) and seeds.type is seed_list and seeds.nargs == "+", prog
    assert seeds.default is None or (isinstance(seeds.default, list) and all(isinstance(s, int) for s in seeds.default))


@pytest.mark.parametrize(
    "argv",
    [["train"], ["study", "beta", "--study-name", "s"], ["study", "search", "--study-name", "s"]],
)
def test_seeds_parse_as_seeds_not_a_count(argv: list[str]) -> None:
    assert build_parser().parse_args([*argv, "--seeds", "0-2", "5"]).seeds == [0, 1, 2, 5]
    assert build_parser().parse_args([*argv, "--seeds", "8"]).seeds == [8]  # seed 8, not 8 seeds
    assert PARSERS["benchmarks/hint_bandit.py"].parse_args(["--seeds", "0-7"]).seeds == list(range(8))


@pytest.mark.parametrize("prog", sorted(p for p in PARSERS if option(PARSERS[p], "--threads")))
def test_threads_has_one_default(prog: str) -> None:
    assert option(PARSERS[prog], "--threads").default == DEFAULT_THREADS == 1  # type: ignore[union-attr]


def test_one_name_per_meaning() -> None:
    for prog, parser in PARSERS.items():
        shown = {s for a in parser._actions if a.help != argparse.SUPPRESS for s in a.option_strings}
        assert not {"--workers", "--torch-threads", "--progress-bar", "--n-eval-episodes", "--first-seed"} & shown, prog
        out = option(parser, "--out")
        if out is not None:  # --out is a directory everywhere; a figure's file is --figure
            assert out.metavar == "DIR", prog
    assert option(PARSERS["sb3-vlog study plot"], "--figure") is not None
    for prog in ("sb3-vlog train", "sb3-vlog mahjong build-dataset", "sb3-vlog mahjong arena", "benchmarks/maze.py"):
        assert option(PARSERS[prog], "--jobs") is not None, prog


STUDY = ["--study-name", "s"]
OLD_SPELLINGS = [
    (["study", "beta", *STUDY, "--torch-threads", "2"], "use --threads N"),
    (["study", "beta", *STUDY, "--progress-bar"], "use --progress"),
    (["study", "search", *STUDY, "--n-eval-episodes", "7"], "use --eval-episodes N"),
    (["study", "beta", *STUDY, "--n-trials", "5"], "--max-trials N"),
    (["study", "beta", *STUDY, "--seeds", "3", "--first-seed", "2"], "--seeds 3-5"),
    (["study", "beta", *STUDY, "--plot", "x.png"], "use --figure PNG"),
    (["study", "plot", *STUDY, "--out", "x.png"], "--figure PNG"),
    (["mahjong", "build-dataset", "logs", "ds", "--workers", "2"], "use --jobs N"),
    (["mahjong", "arena", "random", "random", "--matches", "1", "--workers", "2"], "use --jobs N"),
    (["train", "--env", "E", "--torch-threads=2"], "use --threads N"),
]


@pytest.mark.parametrize(("argv", "hint"), OLD_SPELLINGS, ids=lambda v: " ".join(v) if isinstance(v, list) else v)
def test_an_old_spelling_fails_with_a_one_line_hint(argv: list[str], hint: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        build_parser().parse_args(argv)
    assert done.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is no longer an option" in err and hint in err, err


@pytest.mark.parametrize("words", [["--seeds", "2-1"], ["--seeds", "a"], ["--seeds", "0-2", "1"], ["--jobs", "0"]])
def test_bad_seeds_and_jobs_are_one_line(words: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        build_parser().parse_args(["train", *words])
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "sb3-vlog train: error:" in err and words[0] in err, err


@pytest.mark.parametrize(
    "module",
    [
        "sb3_vlog.cli",
        "sb3_vlog.cli_errors",
        "sb3_vlog.experiments.cli",
        "sb3_vlog.mahjong.cli",
        "sb3_vlog.mahjong.env",
        "sb3_vlog.tune.cli",
        "sb3_vlog.common.deprecation",
    ],
)
def test_the_pre_release_shim_modules_are_gone(module: str) -> None:
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module(module)


@pytest.mark.parametrize(
    ("module", "old"),
    [
        ("sb3_vlog.common.base", "OracleDQNBase"),
        ("sb3_vlog.common.policies", "OracleQPolicy"),
        ("sb3_vlog.common.policies", "OracleQNetwork"),
        ("sb3_vlog.envs", "MahjongEnv"),
        ("sb3_vlog.offline", "load_player"),
        ("sb3_vlog.baseline.policies", "OraclePolicy"),
        ("sb3_vlog.baseline", "SuphxPolicy"),
    ],
)
def test_the_renamed_attributes_are_gone(module: str, old: str) -> None:
    assert not hasattr(importlib.import_module(module), old)
