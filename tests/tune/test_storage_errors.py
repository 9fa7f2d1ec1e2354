"""A storage that opens but cannot be written (read-only) is one line naming the database's own error."""

from __future__ import annotations

from pathlib import Path

import pytest

from sb3_vlog.commands import main
from sb3_vlog.commands.errors import TRACEBACK_ENV
from sb3_vlog.tune.storage import make_storage


def test_a_read_only_storage_is_one_line_naming_the_cause(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv(TRACEBACK_ENV, raising=False)
    db = tmp_path / "s.db"
    make_storage(f"sqlite:///{db}", None, None)  # the tables exist; the file is then opened read-only
    before = db.read_bytes()
    url = f"sqlite:///file:{db}?mode=ro&uri=true"
    argv = ["study", "beta", "--storage", url, "--study-name", "x", "--env", "sb3_vlog/OracleHintBandit-v0"]
    assert main([*argv, "--steps", "50", "--betas", "0.01", "--target-kls", "--max-trials", "1"]) == 2
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if "error:" in line]
    assert len(errors) == 1 and "Traceback" not in err
    assert errors[0].startswith("sb3-vlog study beta: error: the storage ") and "cannot be used" in errors[0]
    assert "readonly database" in errors[0]  # the cause, not only optuna's generic message
    assert db.read_bytes() == before
