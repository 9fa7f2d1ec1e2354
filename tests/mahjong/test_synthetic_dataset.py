"""The synthetic dataset: the on-disk format, checksums, record links and legal actions of a real one."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sb3_vlog.mahjong.dataset import MahjongDataset
from sb3_vlog.mahjong.synthetic import RECORD_BYTES, generate_synthetic_dataset, synthetic_game


def test_synthetic_dataset_reads_and_verifies_like_any_other(tmp_path: Path) -> None:
    meta = generate_synthetic_dataset(tmp_path / "ds", n_records=2500, records_per_game=1000, seed=1, validation_fraction=0.4)
    assert meta["source"] == "synthetic" and meta["counts"]["records"] == 2500 and meta["counts"]["games"] == 3
    assert sum(f.stat().st_size - 128 for f in (tmp_path / "ds").glob("*.npy")) == 2500 * RECORD_BYTES  # 128: .npy headers
    ds = MahjongDataset(tmp_path / "ds", device="cpu", seed=0, verify=True)  # sizes, SHA-256 and links checked
    assert ds.n_records("train") + ds.n_records("validation") == 2500 and ds.n_records("validation") > 0
    batch = ds.numpy_batch(np.arange(2500))
    assert batch["action_mask"][np.arange(2500), batch["action"]].all()  # the taken action is legal
    nxt = np.asarray(ds.arrays["next_index"])
    linked = nxt >= 0
    player, hand, game = (np.asarray(ds.arrays[k]) for k in ("player", "hand", "game"))
    assert (player[nxt[linked]] == player[linked]).all() and (hand[nxt[linked]] == hand[linked]).all()
    assert (game[nxt[linked]] == game[linked]).all() and (np.asarray(ds.arrays["done"]) == ~linked).all()
    sample = ds.sample(64, split="train", augment=True)
    assert sample.observations["observation"].shape == (64, 93, 34)


def test_synthetic_game_errors() -> None:
    with pytest.raises(ValueError, match="at least 1"):
        synthetic_game(0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="at least 1"):
        generate_synthetic_dataset("unused", n_records=0)
