"""Training reads the dataset through memory maps: its own memory stays far below the size of the data it trains on."""

from __future__ import annotations

from pathlib import Path

import pytest

from sb3_vlog.common.process_memory import process_memory
from sb3_vlog.mahjong.dataset import MahjongDataset
from sb3_vlog.mahjong.synthetic import RECORD_BYTES, generate_synthetic_dataset
from sb3_vlog.offline import OfflineTrainer, make_offline_model

DATA_BYTES = 192 << 20

pytestmark = pytest.mark.skipif(not Path("/proc/self/status").is_file(), reason="reads /proc/self/status (Linux)")


def test_anonymous_memory_stays_bounded_while_training_on_a_large_dataset(
    tmp_path: Path, selfplay: MahjongDataset, small: dict
) -> None:
    path = tmp_path / "big"
    generate_synthetic_dataset(path, DATA_BYTES // RECORD_BYTES, records_per_game=8192, seed=0)
    data_bytes = sum(f.stat().st_size for f in path.glob("*.npy"))
    assert data_bytes >= DATA_BYTES - RECORD_BYTES * 16
    model = make_offline_model("baseline", selfplay.observation_space, selfplay.action_space, small, seed=0, device="cpu")
    # warm torch up (first-call allocations) on the small dataset, then measure from there
    warm = OfflineTrainer(model, selfplay, "bc", eval_batch_size=256, progress_bar=False, log_interval=2)
    warm.train(2)
    warm.evaluate()
    base = process_memory()["RssAnon"]
    big = MahjongDataset(path, device="cpu", seed=0)  # opening reads game.npy in chunks for the splits
    trainer = OfflineTrainer(model, big, "bc", eval_batch_size=256, progress_bar=False, log_interval=5)
    peak = process_memory()["RssAnon"]
    for _ in range(15):
        trainer.gradient_step()
        peak = max(peak, process_memory()["RssAnon"])
    trainer.evaluate(max_records=1024)  # the validation loss and accuracy, batch by batch
    peak = max(peak, process_memory()["RssAnon"])
    growth = peak - base
    # the whole dataset in memory would add data_bytes; sampled minibatches and the ranges of the splits add little
    assert growth < data_bytes / 4, (
        f"anonymous memory grew by {growth / 2**20:.0f} MiB on {data_bytes / 2**20:.0f} MiB of data"
    )
