"""Safe dataset builds: arguments checked first, built beside OUT, old dataset kept on failure or kill,
--overwrite touches only dataset files, duplicates by game identity, every skipped entry reported,
decompressed size capped, checksums verified, reader errors naming their file."""

from __future__ import annotations

import gzip
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sb3_vlog.commands import main
from sb3_vlog.mahjong import builder
from sb3_vlog.mahjong.builder import build_dataset, scan_log_dir
from sb3_vlog.mahjong.dataset import DATASET_FILES, MahjongDataset, assign_splits
from sb3_vlog.mahjong.selfplay import generate_selfplay_dataset
from sb3_vlog.mahjong.tenhou import LogSkipped, SkipReason, game_identity, parse_log, read_log_bytes


@pytest.fixture()
def old_dataset(selfplay_dataset: Path, tmp_path: Path) -> Path:
    """A copy of a built dataset, plus a file of the user's in its directory."""
    out = tmp_path / "ds"
    shutil.copytree(selfplay_dataset, out)
    (out / "notes.txt").write_text("my notes")
    return out


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _no_build_folders(parent: Path) -> bool:
    return not [p for p in parent.iterdir() if ".building-" in p.name]


def _fail_if_replayed(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("a log was read although the arguments were bad")

    monkeypatch.setattr(builder, "identify_log", refuse)
    monkeypatch.setattr(builder, "_process", refuse)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(validation_fraction=1.5), "validation_fraction must be in"),
        (dict(validation_fraction=float("nan")), "validation_fraction must be in"),
        (dict(workers=0), "workers must be an integer >= 1"),
        (dict(max_log_bytes=0), "max_log_bytes must be an integer >= 1"),
    ],
)
def test_bad_arguments_are_refused_before_any_work(
    old_dataset: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, kwargs: dict, message: str
) -> None:
    logs = tmp_path / "logs"
    logs.mkdir()
    (logs / "a.xml").write_text("<mjloggm/>")
    before = _snapshot(old_dataset)
    _fail_if_replayed(monkeypatch)
    with pytest.raises(ValueError, match=message):
        build_dataset(logs, old_dataset, overwrite=True, progress=False, **kwargs)  # type: ignore[arg-type]
    assert _snapshot(old_dataset) == before and _no_build_folders(tmp_path)


def test_out_is_checked_before_any_work(old_dataset: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    logs = tmp_path / "logs"
    logs.mkdir()
    (logs / "a.xml").write_text("<mjloggm/>")
    _fail_if_replayed(monkeypatch)
    with pytest.raises(FileExistsError, match="pass --overwrite"):
        build_dataset(logs, old_dataset, progress=False)
    other = tmp_path / "other"
    other.mkdir()
    (other / "thesis.tex").write_text("years of work")
    with pytest.raises(FileExistsError, match="holds no sb3_vlog dataset"):
        build_dataset(logs, other, overwrite=True, progress=False)  # --overwrite never deletes such a folder
    assert (other / "thesis.tex").read_text() == "years of work"
    with pytest.raises(ValueError, match="inside LOG_DIR"):
        build_dataset(logs, logs / "ds", progress=False)


def test_a_failed_build_leaves_the_old_dataset(old_dataset: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    logs = tmp_path / "logs"
    logs.mkdir()
    for name in ("a.xml", "b.xml"):
        (logs / name).write_text("<mjloggm><GO type='169'/><INIT/></mjloggm>")
    before = _snapshot(old_dataset)
    monkeypatch.setattr(builder, "identify_log", lambda path, max_log_bytes: builder.LogIdentity(str(path), [str(path)]))

    def crash(path: Path, max_log_bytes: int) -> None:
        raise RuntimeError("the replayer crashed")

    monkeypatch.setattr(builder, "_process", crash)
    with pytest.raises(RuntimeError, match="crashed"):
        build_dataset(logs, old_dataset, overwrite=True, workers=1, progress=False)
    assert _snapshot(old_dataset) == before and _no_build_folders(tmp_path)
    MahjongDataset(old_dataset, device="cpu", verify=True)


def test_a_build_of_only_junk_fails_and_leaves_the_old_dataset(
    old_dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    logs = tmp_path / "logs"
    logs.mkdir()
    (logs / "README.md").write_text("not a log")
    (logs / "broken.xml").write_text("<mjloggm><GO")
    before = _snapshot(old_dataset)
    assert main(["mahjong", "build-dataset", str(logs), str(old_dataset), "--overwrite", "--jobs", "1"]) == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if "error:" in line]  # the rest: progress bars
    assert len(errors) == 1 and "no usable game" in errors[0] and "'not-a-log': 1" in errors[0] and "unchanged" in errors[0]
    assert _snapshot(old_dataset) == before and _no_build_folders(tmp_path)


def test_overwrite_replaces_only_dataset_files(old_dataset: Path, tmp_path: Path) -> None:
    (old_dataset / "executor.npy.part").write_bytes(b"left by an old interrupted build")
    meta = generate_selfplay_dataset(old_dataset, n_games=2, hands_per_game=1, seed=7, validation_fraction=0.5, overwrite=True)
    assert (old_dataset / "notes.txt").read_text() == "my notes"  # the user's file stays
    assert not (old_dataset / "executor.npy.part").exists()
    assert sorted(p.name for p in old_dataset.iterdir()) == sorted(
        {*DATASET_FILES} - {f"{n}.npy.part" for n in meta["arrays"]} | {"notes.txt"}
    )
    loaded = MahjongDataset(old_dataset, device="cpu", verify=True)
    assert loaded.metadata["selfplay"]["seed"] == 7 and _no_build_folders(tmp_path)


def test_a_killed_build_leaves_the_old_dataset(old_dataset: Path, tmp_path: Path) -> None:
    before = _snapshot(old_dataset)
    code = (
        "import sys\nfrom sb3_vlog.mahjong.selfplay import generate_selfplay_dataset\n"
        "generate_selfplay_dataset(sys.argv[1], n_games=100000, hands_per_game=1, overwrite=True)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code, str(old_dataset)], stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 600
        while time.monotonic() < deadline:
            parts = list(tmp_path.glob(".ds.building-*/action.npy.part"))
            if parts and parts[0].stat().st_size > 0:  # games are being written
                break
            assert proc.poll() is None, "the build ended before it could be killed"
            time.sleep(0.2)
        else:
            pytest.fail("the build wrote no game in time")
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    assert _snapshot(old_dataset) == before
    MahjongDataset(old_dataset, device="cpu", verify=True)


def test_duplicates_and_split_by_game_identity_and_every_skipped_entry_reported(
    tenhou_logs: list[Path], tmp_path: Path
) -> None:
    logs = tmp_path / "logs"
    logs.mkdir()
    text = tenhou_logs[0].read_bytes()
    shutil.copy(tenhou_logs[0], logs / "a.xml")
    (logs / "b_bom_newline.xml").write_bytes(b"\xef\xbb\xbf" + text + b"\n")  # the same game, other bytes
    (logs / "c_spaces.xml").write_bytes(b"  \n" + text.replace(b"><", b">\n<"))
    (logs / "d.gz").write_bytes(gzip.compress(text))
    os.mkfifo(logs / "pipe")
    (logs / "dangling").symlink_to(tmp_path / "nowhere")
    sub = tmp_path / "elsewhere"
    sub.mkdir()
    (logs / "dirlink").symlink_to(sub)
    files, skipped = scan_log_dir(logs)
    assert [p.name for p in files] == ["a.xml", "b_bom_newline.xml", "c_spaces.xml", "d.gz"]
    assert {e.path.name: e.reason for e in skipped} == {n: SkipReason.NOT_A_FILE for n in ("dangling", "dirlink", "pipe")}
    meta = build_dataset(logs, tmp_path / "ds", workers=1, progress=False)
    assert meta["counts"]["games"] == 1
    assert meta["counts"]["skipped_by_reason"] == {"duplicate": 3, "not-a-file": 3}
    report = (tmp_path / "ds" / "report.txt").read_text()
    assert "pipe: not-a-file: a named pipe (FIFO)" in report and "broken symbolic link" in report and "dirlink" in report
    game = meta["games"][0]
    assert game["game_id"] == game_identity(parse_log(text))
    assert game["split"] == assign_splits([game["game_id"]], meta["validation_fraction"])[0]


def test_decompressed_size_is_capped(tmp_path: Path) -> None:
    bomb = tmp_path / "bomb"
    bomb.write_bytes(gzip.compress(b"<mjloggm>" + b" " * (4 << 20)))  # a few KB expanding to 4 MiB
    assert bomb.stat().st_size < 50_000
    with pytest.raises(LogSkipped) as info:
        read_log_bytes(bomb, max_bytes=1 << 20)
    assert info.value.reason is SkipReason.TOO_LARGE
    big = tmp_path / "big.xml"
    big.write_bytes(b"<mjloggm>" + b" " * (2 << 20))
    with pytest.raises(LogSkipped, match="too-large"):
        read_log_bytes(big, max_bytes=1 << 20)
    assert read_log_bytes(bomb, max_bytes=8 << 20).startswith(b"<mjloggm>")


def test_checksums_in_metadata_are_verified(old_dataset: Path, capsys: pytest.CaptureFixture[str]) -> None:
    meta = json.loads((old_dataset / "metadata.json").read_text())
    assert meta["format_version"] == 2
    for name, entry in meta["arrays"].items():
        assert entry["bytes"] == (old_dataset / f"{name}.npy").stat().st_size and len(entry["sha256"]) == 64
    assert main(["mahjong", "verify-dataset", str(old_dataset)]) == 0
    action = old_dataset / "action.npy"
    data = bytearray(action.read_bytes())
    data[-1] ^= 0xFF  # same size, other content: only the checksum sees it
    action.write_bytes(bytes(data))
    MahjongDataset(old_dataset, device="cpu")  # the cheap checks pass
    with pytest.raises(ValueError, match=r"action\.npy: SHA-256"):
        MahjongDataset(old_dataset, device="cpu", verify=True)
    capsys.readouterr()
    assert main(["mahjong", "verify-dataset", str(old_dataset)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "action.npy" in err


def test_reader_errors_name_their_file(old_dataset: Path) -> None:
    executor = old_dataset / "executor.npy"
    executor.write_bytes(executor.read_bytes()[:-100])  # truncated
    with pytest.raises(ValueError, match=r"executor\.npy has .* bytes, metadata\.json says"):
        MahjongDataset(old_dataset, device="cpu")
    meta = json.loads((old_dataset / "metadata.json").read_text())
    for entry in meta["arrays"].values():
        del entry["bytes"]  # as a format-1 dataset: no sizes stored, numpy's own check fires
    (old_dataset / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"executor\.npy cannot be read"):
        MahjongDataset(old_dataset, device="cpu")
    (old_dataset / "metadata.json").write_text("{not json")
    with pytest.raises(ValueError, match=r"metadata\.json cannot be read"):
        MahjongDataset(old_dataset, device="cpu")


def test_out_of_range_rows_and_bad_reward_scale(selfplay_dataset: Path) -> None:
    ds = MahjongDataset(selfplay_dataset, device="cpu")
    with pytest.raises(IndexError, match=rf"must be in \[0, {len(ds)}\)"):
        ds.get(np.array([0, len(ds)]))
    with pytest.raises(ValueError, match="reward_scale must be finite"):
        MahjongDataset(selfplay_dataset, reward_scale=float("nan"))


def _cut_between_hands(text: bytes, hands: int) -> bytes:
    """The log with only its first ``hands`` hands, as a copy cut between two hands."""
    import xml.etree.ElementTree as ET

    root = parse_log(text)
    kept, seen = [], 0
    for child in list(root):
        seen += child.tag == "INIT"
        if seen <= hands:
            kept.append(child)
    for child in list(root):
        root.remove(child)
    root.extend(kept)
    return ET.tostring(root)


def test_a_copy_cut_between_hands_is_a_duplicate_and_no_hand_is_in_both_splits(
    tenhou_logs: list[Path], tmp_path: Path
) -> None:
    from sb3_vlog.mahjong.tenhou import hand_identities

    logs = tmp_path / "logs"
    logs.mkdir()
    full = tenhou_logs[0].read_bytes()
    (logs / "a_cut.xml").write_bytes(_cut_between_hands(full, 2))  # first in name order, the shorter copy
    (logs / "b_full.xml").write_bytes(full)
    shutil.copy(tenhou_logs[2], logs / "c_other.xml")
    cut_hands = hand_identities(parse_log((logs / "a_cut.xml").read_bytes()))
    full_hands = hand_identities(parse_log(full))
    assert len(cut_hands) == 2 and cut_hands == full_hands[:2] and len(full_hands) > 2
    meta = build_dataset(logs, tmp_path / "ds", workers=1, validation_fraction=0.5, progress=False)
    assert sorted(Path(g["source"]).name for g in meta["games"]) == ["b_full.xml", "c_other.xml"]
    (dup,) = meta["skipped"]
    assert Path(dup["file"]).name == "a_cut.xml" and dup["reason"] == "duplicate"
    assert f"a part of the game in {logs / 'b_full.xml'}: 2 of its 2 hand(s) are there" in dup["detail"]
    # every stored hand is in one game only, so the split by game never puts a hand on both sides
    hands_by_split: dict[str, set[str]] = {"train": set(), "validation": set()}
    for game in meta["games"]:
        ids = hand_identities(parse_log(read_log_bytes(Path(game["source"]))))
        assert not hands_by_split[game["split"]] & set(ids)
        hands_by_split[game["split"]] |= set(ids)
    assert not hands_by_split["train"] & hands_by_split["validation"]


def test_a_build_whose_files_fail_to_close_still_removes_its_temporary_folder(tmp_path: Path) -> None:
    from sb3_vlog.mahjong.dataset import DatasetWriter

    class FullDisk:
        def close(self) -> None:
            raise OSError(28, "No space left on device")

    writer = DatasetWriter(tmp_path / "ds", source="selfplay")
    name = next(iter(writer._files))
    writer._files[name].close()
    writer._files[name] = FullDisk()  # type: ignore[assignment]
    with pytest.raises(RuntimeError, match="the build failed"), writer:
        raise RuntimeError("the build failed")
    assert not writer.build_dir.exists() and _no_build_folders(tmp_path)
    assert not (tmp_path / "ds").exists()


def test_a_built_dataset_folder_has_the_users_usual_permissions(tmp_path: Path) -> None:
    from sb3_vlog.common.save_util import default_mode

    out = tmp_path / "ds"
    generate_selfplay_dataset(out, n_games=2, hands_per_game=1, seed=0, validation_fraction=0.5)
    assert out.stat().st_mode & 0o777 == default_mode(0o777)
    assert all(p.stat().st_mode & 0o777 == default_mode() for p in out.iterdir())
