"""Dataset writer and memory-mapped loader: round trip, next-state links, splits, builder report."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch as th

from sb3_vlog.common.buffers import OracleReplayBufferSamples
from sb3_vlog.mahjong.builder import build_dataset
from sb3_vlog.mahjong.dataset import DatasetWriter, MahjongDataset, OfflineReplayBufferSamples, assign_splits
from sb3_vlog.mahjong.records import GameRecorder, unpack_bits


def _random_game(seed: int, n_hands: int = 2, per_hand: int = 6) -> tuple[GameRecorder, list[tuple]]:
    rng = np.random.default_rng(seed)
    rec = GameRecorder()
    raw = []
    for _ in range(n_hands):
        for _ in range(per_hand):
            player = int(rng.integers(4))
            executor, oracle = rng.random((93, 34)) < 0.2, rng.random((18, 34)) < 0.2
            mask = rng.random(54) < 0.3
            action = int(rng.integers(54))
            mask[action] = True
            rec.add(player, executor, oracle, mask, action)
            raw.append((player, executor, oracle, mask, action))
        rec.end_hand(rng.integers(-8, 8, size=4) * 1000)
    return rec, raw


def test_writer_loader_roundtrip(tmp_path: Path) -> None:
    writer = DatasetWriter(tmp_path / "ds", source="test")
    raws = []
    for g in range(3):
        rec, raw = _random_game(g)
        games = rec.finish()
        writer.add_game(games, source=f"game{g}", sha1=f"{g:040x}")
        raws.append((games, raw))
    writer.add_skipped("junk.txt", "not-a-log", "neither mjlog XML nor gzip")
    meta = writer.close(validation_fraction=0.3)
    assert meta["counts"]["games"] == 3 and meta["counts"]["records"] == 36 and meta["counts"]["skipped_files"] == 1
    ds = MahjongDataset(tmp_path / "ds", device="cpu")
    assert isinstance(ds.arrays["executor"], np.memmap)  # memory-mapped, not loaded
    start = 0
    for games, raw in raws:
        b = ds.numpy_batch(np.arange(start, start + len(raw)))
        for i, (player, executor, oracle, mask, action) in enumerate(raw):
            np.testing.assert_array_equal(b["observation"][i], executor)
            np.testing.assert_array_equal(b["oracle"][i], oracle)
            np.testing.assert_array_equal(b["action_mask"][i], mask)
            assert b["action"][i] == action and ds.arrays["player"][start + i] == player
        nxt = games.next_index
        np.testing.assert_array_equal(ds.arrays["next_index"][start : start + len(raw)], np.where(nxt >= 0, nxt + start, -1))
        np.testing.assert_array_equal(b["reward"], games.reward)
        start += len(raw)
    # the report names the skipped file and its reason
    report = (tmp_path / "ds" / "report.txt").read_text()
    assert "junk.txt: not-a-log" in report


def test_sample_shapes_and_next_states(selfplay_dataset: Path) -> None:
    ds = MahjongDataset(selfplay_dataset, device="cpu", seed=0, reward_scale=1e-3)
    s = ds.sample(256, split="train", augment=False)
    assert isinstance(s, OfflineReplayBufferSamples)
    # the first six fields line up with OracleReplayBufferSamples
    assert s._fields[:6] == OracleReplayBufferSamples._fields
    assert s.observations["observation"].shape == (256, 93, 34) and s.observations["oracle"].shape == (256, 18, 34)
    assert s.actions.shape == (256, 1) and s.actions.dtype == th.long
    assert s.rewards.shape == s.dones.shape == (256, 1)
    assert s.next_action_masks.shape == s.action_masks.shape == (256, 54) and s.next_action_masks.dtype == th.bool
    assert s.decision_types.shape == (256,)
    rows = s.indices.numpy()
    nxt = np.asarray(ds.arrays["next_index"])[rows]
    done = s.dones.numpy().ravel() == 1
    np.testing.assert_array_equal(done, nxt < 0)
    full = ds.numpy_batch(np.where(nxt >= 0, nxt, 0))
    has = ~done
    np.testing.assert_array_equal(s.next_observations["observation"].numpy()[has], full["observation"][has])
    np.testing.assert_array_equal(s.next_action_masks.numpy()[has], full["action_mask"][has])
    assert (s.next_observations["observation"].numpy()[done] == 0).all() and s.next_action_masks[th.from_numpy(done)].all()
    raw_reward = np.asarray(ds.arrays["reward"])[rows]
    np.testing.assert_allclose(s.rewards.numpy().ravel(), raw_reward * 1e-3, rtol=1e-6)
    assert (raw_reward[~done] == 0).all()
    assert s.action_masks[th.arange(256), s.actions.ravel()].all()


def test_splits_are_by_game_and_iterate_covers_each_record_once(selfplay_dataset: Path) -> None:
    ds = MahjongDataset(selfplay_dataset, device="cpu", seed=0)
    meta = ds.metadata
    game = np.asarray(ds.arrays["game"])
    val_games = {i for i, g in enumerate(meta["games"]) if g["split"] == "validation"}
    assert 0 < len(val_games) < len(meta["games"])
    # the splits are held as ranges of rows, at most one per game
    assert len(ds.split_indices["train"].starts) + len(ds.split_indices["validation"].starts) <= len(meta["games"])
    train, val = np.asarray(ds.split_indices["train"]), np.asarray(ds.split_indices["validation"])
    assert set(game[val]) == val_games and not set(game[train]) & val_games
    assert len(train) + len(val) == len(ds) == meta["counts"]["records"]
    seen = np.concatenate([b.indices.numpy() for b in ds.iterate("validation", batch_size=100)])
    np.testing.assert_array_equal(seen, val)
    assert set(ds.sample(50, split="validation").indices.numpy()) <= set(val.tolist())
    assert set(ds.sample(50, split="train").indices.numpy()) <= set(train.tolist())
    with pytest.raises(ValueError, match="split must be one of"):
        ds.sample(4, split="test")


def test_assign_splits_is_stable_and_nonempty() -> None:
    ids = [f"{i:040x}" for i in range(200)]
    splits = assign_splits(ids, 0.1)
    assert 5 <= splits.count("validation") <= 40
    # adding games does not move existing ones
    assert assign_splits([*ids, "ff" * 20], 0.1)[:200] == splits
    assert assign_splits(ids[:2], 0.1).count("validation") == 1
    assert assign_splits(ids[:1], 0.5) in (["train"], ["validation"])
    with pytest.raises(ValueError):
        assign_splits(ids, 1.0)


def test_loader_errors(tmp_path: Path, selfplay_dataset: Path) -> None:
    with pytest.raises(FileNotFoundError, match="build-dataset"):
        MahjongDataset(tmp_path)
    copy = tmp_path / "old"
    shutil.copytree(selfplay_dataset, copy)
    meta = json.loads((copy / "metadata.json").read_text())
    meta["format_version"] = 0
    (copy / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="rebuild"):
        MahjongDataset(copy)
    with pytest.raises(FileExistsError):
        DatasetWriter(selfplay_dataset, source="x")


def test_builder_reports_every_file(tenhou_logs: list[Path], tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    (logs / "sub").mkdir(parents=True)
    shutil.copy(tenhou_logs[0], logs / "a.xml")
    shutil.copy(tenhou_logs[0], logs / "sub" / "copy.mjlog")  # the same game again
    (logs / "README.md").write_text("not a log")
    (logs / "b.xml").write_text(tenhou_logs[2].read_text().replace('<GO type="169"', '<GO type="185"'))  # 3-player bit
    (logs / "c.xml").write_text(tenhou_logs[2].read_text()[:3000])  # truncated
    meta = build_dataset(logs, tmp_path / "ds", workers=2, progress=False)
    c = meta["counts"]
    assert c["files"] == 5 and c["games"] == 1 and c["skipped_files"] == 4
    assert c["skipped_by_reason"] == {"duplicate": 1, "not-a-log": 1, "three-player": 1, "corrupt": 1}
    assert c["hands"] == meta["games"][0]["hands"] > 0 and c["records"] == meta["games"][0]["stop"]
    assert meta["pymahjong_version"] and meta["sb3_vlog_version"]
    report = (tmp_path / "ds" / "report.txt").read_text()
    for name in ("README.md", "b.xml", "c.xml", "copy.mjlog"):
        assert name in report
    with pytest.raises(FileNotFoundError, match="LOG_DIR"):
        build_dataset(tmp_path / "nowhere", tmp_path / "ds2")


def test_tenhou_dataset_samples(tenhou_dataset: Path) -> None:
    ds = MahjongDataset(tenhou_dataset, device="cpu", seed=1)
    assert ds.metadata["counts"]["games"] == 2 and ds.metadata["source"] == "tenhou"
    for split in ("train", "validation"):
        s = ds.sample(128, split=split, augment=True)
        assert s.action_masks[th.arange(128), s.actions.ravel()].all()
    b = ds.numpy_batch(np.arange(len(ds)))
    assert unpack_bits(np.asarray(ds.arrays["action_mask"]), (54,))[np.arange(len(ds)), b["action"]].all()
