"""The `sb3-vlog mahjong` commands."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest

from sb3_vlog.commands import main


def test_build_dataset_command(tenhou_logs: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    logs = tmp_path / "logs"
    logs.mkdir()
    shutil.copy(tenhou_logs[2], logs / "game.log")
    (logs / "notes.txt").write_text("hello")
    out = tmp_path / "ds"
    assert main(["mahjong", "build-dataset", str(logs), str(out), "--jobs", "1"]) == 0
    text = capsys.readouterr().out
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["counts"]["games"] == 1 and meta["counts"]["skipped_by_reason"] == {"not-a-log": 1}
    assert f"records (decisions with a choice): {meta['counts']['records']}" in text and "notes.txt: not-a-log" in text
    # an existing dataset is not replaced without --overwrite
    assert main(["mahjong", "build-dataset", str(logs), str(out)]) == 2
    assert "overwrite" in capsys.readouterr().err
    assert main(["mahjong", "build-dataset", str(tmp_path / "none"), str(tmp_path / "ds2")]) == 2


def test_arena_command(tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "res.csv"
    args = ["mahjong", "arena", "random", "random", "--matches", "2", "--hands", "1", "--jobs", "1", "--csv", str(out)]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "table1" in text and "±" in text and "tested" in text
    rows = list(csv.DictReader(out.read_text().splitlines()))
    assert [r["role"] for r in rows] == ["tested", "reference"] and rows[0]["matches"] == "2"
    assert (tmp_path / "res_matches.csv").exists()
    assert main(["mahjong", "arena", "random", "random", "random", "--matches", "1"]) == 2
    assert "2 or 4 players" in capsys.readouterr().err
    model = tmp_path / "m.zip"
    model.write_bytes(b"x")
    assert main(["mahjong", "arena", str(model), "random", "--matches", "1"]) == 2
    assert "--loader" in capsys.readouterr().err
    (tmp_path / "my_loader.py").write_text(
        "from sb3_vlog.mahjong.arena import RandomPlayer\nLOADED = []\n"
        "def load(path):\n    LOADED.append(path)\n    return RandomPlayer()\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    args = [
        "mahjong",
        "arena",
        str(model),
        "random",
        "--matches",
        "1",
        "--hands",
        "1",
        "--jobs",
        "1",
        "--loader",
        "my_loader:load",
    ]
    assert main(args) == 0
    import my_loader  # type: ignore[import-not-found]

    assert [str(model)] == my_loader.LOADED
