"""The one error style of the `sb3-vlog mahjong` and `sb3-vlog study` commands: one line, exit status 2."""

from __future__ import annotations

import argparse

import pytest

from sb3_vlog.cli import main
from sb3_vlog.cli_errors import TRACEBACK_ENV, run_command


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
    ],
)
def test_commands_use_it(argv: list[str], capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(TRACEBACK_ENV, raising=False)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"sb3-vlog {argv[0]} {argv[1]}: error: ")
