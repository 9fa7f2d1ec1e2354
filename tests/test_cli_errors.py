"""The one error style of every `sb3-vlog` command: one line naming the problem, exit status 2."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from sb3_vlog.commands import main
from sb3_vlog.commands.errors import TRACEBACK_ENV, run_command


def _raise(err: BaseException):  # type: ignore[no-untyped-def]
    def func(args: argparse.Namespace) -> int:
        raise err

    return func


def test_every_error_is_one_line_with_exit_2(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(TRACEBACK_ENV, raising=False)
    args = argparse.Namespace()
    assert run_command("sb3-vlog x", _raise(ValueError("bad --thing\n  more detail")), args) == 2
    assert capsys.readouterr().err == "sb3-vlog x: error: bad --thing\n"
    assert run_command("sb3-vlog x", _raise(FileExistsError("OUT exists")), args) == 2
    assert capsys.readouterr().err == "sb3-vlog x: error: OUT exists\n"
    assert run_command("sb3-vlog x", _raise(RuntimeError("CUDA out of memory.\nTried to allocate")), args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("sb3-vlog x: error: RuntimeError: CUDA out of memory.")
    assert TRACEBACK_ENV in err
    assert run_command("sb3-vlog x", _raise(KeyboardInterrupt()), args) == 130
    assert capsys.readouterr().err == "sb3-vlog x: interrupted\n"
    assert run_command("sb3-vlog x", lambda a: None, args) == 0


def test_traceback_on_request(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(TRACEBACK_ENV, "1")
    with pytest.raises(RuntimeError, match="boom"):
        run_command("sb3-vlog x", _raise(RuntimeError("boom")), argparse.Namespace())


@pytest.mark.parametrize(
    "argv",
    [
        ["mahjong", "verify-dataset", "no/such/dataset"],
        ["mahjong", "arena", "random", "random", "random", "--matches", "1"],
        ["mahjong", "build-dataset", "no/such/logs", "out", "--max-log-mb", "0"],
        ["study", "show", "--storage", "no/such.db", "--study-name", "x"],
        ["study", "plot", "--storage", "no/such.db", "--study-name", "x"],
        ["train", "--env", "sb3_vlog/Maze-v0"],
        ["train", "--env", "sb3_vlog/Maze-v0", "--algo", "vlog", "--steps", "0"],
        ["train", "--resume", "no/such/runs"],
        ["plot", "no/such/runs"],
        ["mahjong", "train", "--dataset", "no/such/dataset", "--algo", "vlog", "--objective", "cql", "--steps", "1"],
        ["mahjong", "accuracy", "no/such.zip", "--dataset", "no/such/dataset"],
        ["mahjong", "export-minari", "no/such/dataset", "out"],
    ],
)
def test_commands_use_it(argv: list[str], capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(TRACEBACK_ENV, raising=False)
    assert main(argv) == 2
    err = capsys.readouterr().err
    command = argv[:2] if argv[0] in ("mahjong", "study") else argv[:1]
    assert err.count("\n") == 1 and err.startswith(f"sb3-vlog {' '.join(command)}: error: ")


@pytest.mark.parametrize(
    "argv",
    [
        ["nope"],
        ["mahjong"],
        ["train", "--algo", "nope"],
        ["train", "--steps", "many"],
        ["mahjong", "train", "--dataset", "d", "--algo", "asym-ppo", "--objective", "cql", "--steps", "1", "--out", "o"],
        ["mahjong", "accuracy", "m.zip"],
        ["study", "beta", "--study-name", "x", "--algo", "baseline"],
        ["study", "search", "--study-name", "x", "--sampler", "grid"],
    ],
)
def test_bad_arguments_too(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and ": error: " in err and err.startswith("sb3-vlog")
    assert "usage:" not in err


def test_an_unknown_method_lists_the_valid_ones(capsys: pytest.CaptureFixture[str]) -> None:
    from sb3_vlog.registry import method_names

    assert main(["train", "--algo", "nope"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("sb3-vlog train: error: argument --algo: unknown method 'nope'; valid names: ")
    assert all(name in err for name in method_names())
    assert (
        main(["mahjong", "train", "--dataset", "d", "--algo", "asym-ppo", "--objective", "bc", "--steps", "1", "--out", "o"])
        == 2
    )
    err = capsys.readouterr().err
    assert "unknown offline method 'asym-ppo'" in err and "vlog, vlog-no-oracle" in err


def test_joining_a_missing_study_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for kind in ("beta", "search"):
        assert main(["study", kind, "--storage", f"sqlite:///{tmp_path / 's.db'}", "--study-name", "none"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith(f"sb3-vlog study {kind}: error: ") and "does not exist" in err
