"""Held-out accuracy: per-type counts add up, it matches a record-by-record check, BC beats random legal play."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_vlog.mahjong.actions import DECISION_TYPE_NAMES
from sb3_vlog.mahjong.dataset import MahjongDataset
from sb3_vlog.offline import OfflineTrainer, evaluate_accuracy, format_accuracy, make_offline_model
from sb3_vlog.offline.accuracy import acting_observation


def test_per_type_sums_and_record_by_record(selfplay: MahjongDataset, small: dict) -> None:
    model = make_offline_model("vlog", selfplay.observation_space, selfplay.action_space, small, seed=0, device="cpu")
    full = evaluate_accuracy(model, selfplay, "validation", batch_size=4096)
    assert full.records == sum(r["records"] for r in full.per_type.values()) == selfplay.n_records("validation")
    report = evaluate_accuracy(model, selfplay, "validation", batch_size=25, max_records=60)  # over 3 batches
    rows = report.per_type.values()
    assert list(report.per_type) == list(DECISION_TYPE_NAMES)
    assert report.records == sum(r["records"] for r in rows) == 60
    assert report.correct == sum(r["correct"] for r in rows)
    assert report.random_legal == pytest.approx(sum(r["random_legal"] for r in rows))
    # the same figures one record at a time, through the public predict
    rows_idx = selfplay.split_indices["validation"][:60]
    batch = selfplay.numpy_batch(rows_idx)
    hits = 0
    inv_legal = 0.0
    for i in range(len(rows_idx)):
        obs = {"observation": batch["observation"][i]}
        action, _ = model.predict(obs, action_masks=batch["action_mask"][i], deterministic=True)
        hits += int(action) == batch["action"][i]
        inv_legal += 1.0 / batch["action_mask"][i].sum()
    assert report.correct == hits
    assert report.random_legal == pytest.approx(inv_legal)
    assert 0 < report.random_legal_accuracy < 1
    for name, r in report.per_type.items():
        assert r["records"] == int((batch["decision_type"] == DECISION_TYPE_NAMES.index(name)).sum())
    text = format_accuracy(report)
    assert "overall" in text and "discard" in text
    d = report.to_dict()
    assert d["accuracy"] == pytest.approx(report.accuracy) and "accuracy" in d["per_type"]["discard"]


def test_only_the_oracle_method_sees_the_oracle(selfplay: MahjongDataset, small: dict) -> None:
    obs = {"observation": np.zeros((2, 93, 34)), "oracle": np.zeros((2, 18, 34))}
    for algo, keys in (("vlog", ["observation"]), ("baseline", ["observation"]), ("suphx", ["observation"])):
        model = make_offline_model(algo, selfplay.observation_space, selfplay.action_space, small, device="cpu")
        assert list(acting_observation(model, obs)) == keys
    oracle = make_offline_model("oracle", selfplay.observation_space, selfplay.action_space, small, device="cpu")
    assert sorted(acting_observation(oracle, obs)) == ["observation", "oracle"]
    assert evaluate_accuracy(oracle, selfplay, "validation").records == selfplay.n_records("validation")


def test_bc_beats_random_legal_on_its_training_data(tmp_path_factory: pytest.TempPathFactory) -> None:
    from sb3_vlog.mahjong.selfplay import generate_selfplay_dataset

    path = tmp_path_factory.mktemp("tiny") / "ds"
    generate_selfplay_dataset(path, n_games=1, hands_per_game=1, seed=5, validation_fraction=0.0)
    ds = MahjongDataset(path, device="cpu", seed=0)
    hp = {"batch_size": 64, "learning_rate": 2e-3, "policy_kwargs": {"hidden_size": 64}}
    model = make_offline_model("baseline", ds.observation_space, ds.action_space, hp, seed=0, device="cpu")
    before = evaluate_accuracy(model, ds, "train")
    OfflineTrainer(model, ds, "bc", augment=False, progress_bar=False, log_interval=50).train(150)
    after = evaluate_accuracy(model, ds, "train")
    assert after.records == ds.n_records("train") >= 40
    # memorising a tiny set of random-play decisions: far above what a random legal action gets
    assert after.accuracy > after.random_legal_accuracy + 0.3
    assert after.accuracy > before.accuracy + 0.2
