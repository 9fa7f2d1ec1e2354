"""The Minari export of a Tenhou (or self-play) dataset: read back with Minari's own loader, compared record by record."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from sb3_vlog.commands import main
from sb3_vlog.mahjong.dataset import MahjongDataset
from sb3_vlog.mahjong.minari_export import DEFAULT_DATASET_ID, FINAL_DECISION_TYPE, episode_rows, export_minari

minari = pytest.importorskip(
    "minari", reason="the Minari export needs the optional 'minari' extra (pip install 'sb3-vlog[minari]')"
)

FORMATS = ["arrow", "hdf5"]


def _load(root: Path, monkeypatch: pytest.MonkeyPatch, dataset_id: str = DEFAULT_DATASET_ID):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return minari.load_dataset(dataset_id)


@pytest.mark.filterwarnings("ignore:`author_email` is set to None")
@pytest.mark.parametrize("data_format", FORMATS)
@pytest.mark.parametrize("source_fixture", ["tenhou_dataset", "selfplay_dataset"])  # the second needs no ../shared
def test_round_trip_record_by_record(
    data_format: str, source_fixture: str, request: pytest.FixtureRequest, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    if data_format == "hdf5" and importlib.util.find_spec("h5py") is None:
        pytest.skip("Minari's hdf5 storage needs h5py")
    source_dir: Path = request.getfixturevalue(source_fixture)
    source = MahjongDataset(source_dir, device="cpu")
    summary = export_minari(source_dir, tmp_path / "minari", data_format=data_format, author_email="test@example.org")
    assert summary["steps"] == len(source) and summary["bytes"] > 0
    dataset = _load(tmp_path / "minari", monkeypatch)
    assert dataset.total_steps == len(source) and dataset.total_episodes == summary["episodes"]
    assert dataset.observation_space == source.observation_space and dataset.action_space == source.action_space

    seen = np.zeros(len(source), dtype=int)
    episodes = episode_rows(source)
    assert len(episodes) == dataset.total_episodes
    for expected_rows, episode in zip(episodes, dataset.iterate_episodes(), strict=True):
        rows = np.asarray(episode.infos["record"][:-1])
        np.testing.assert_array_equal(rows, expected_rows)
        assert episode.infos["record"][-1] == -1
        seen[rows] += 1
        batch = source.numpy_batch(rows)
        n = len(rows)
        for key in ("observation", "oracle"):
            observations = np.asarray(episode.observations[key])
            assert observations.shape == (n + 1, *source.observation_space[key].shape) and observations.dtype == bool
            np.testing.assert_array_equal(observations[:-1], batch[key])
            assert not observations[-1].any()  # the final observation (after the last decision) is zeros
            np.testing.assert_array_equal(observations[1:-1], batch["next_" + key][:-1])  # the next decision's
        np.testing.assert_array_equal(episode.actions, batch["action"])
        np.testing.assert_array_equal(episode.rewards, batch["reward"])
        np.testing.assert_array_equal(episode.terminations, batch["done"])
        assert episode.terminations[-1] and not episode.terminations[:-1].any() and not episode.truncations.any()
        masks = np.asarray(episode.infos["action_mask"])
        np.testing.assert_array_equal(masks[:-1], batch["action_mask"])
        assert masks[-1].all() and masks[np.arange(n), batch["action"]].all()  # the taken action was legal
        np.testing.assert_array_equal(episode.infos["decision_type"][:-1], batch["decision_type"])
        assert episode.infos["decision_type"][-1] == FINAL_DECISION_TYPE
        games = np.asarray(source.arrays["game"][rows])
        np.testing.assert_array_equal(episode.infos["game"][:-1], games)
        split = [source.metadata["games"][g]["split"] == "validation" for g in games]
        np.testing.assert_array_equal(episode.infos["validation"][:-1], split)
        # one player in one hand
        assert len(set(source.arrays["player"][rows].tolist())) == 1 and len(set(source.arrays["hand"][rows].tolist())) == 1
    assert (seen == 1).all()  # every record exactly once

    meta = dataset.storage.metadata
    assert meta["sb3_vlog_source"]["counts"]["records"] == len(source)
    assert [g["sha1"] for g in meta["sb3_vlog_source"]["games"]] == [g["sha1"] for g in source.metadata["games"]]
    assert "action_mask" in meta["sb3_vlog_export"]["infos"] and meta["author_email"] == {"test@example.org"}
    assert meta["data_format"] == data_format and "eval_env_spec" in meta
    assert "points" in meta["sb3_vlog_source"]["reward"]["unit"]


@pytest.mark.filterwarnings("ignore:`author_email` is set to None")
def test_cli_exports_validates_and_refuses_to_overwrite(
    tenhou_dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "root"
    args = ["mahjong", "export-minari", str(tenhou_dataset), str(out), "--dataset-id", "test/tenhou-v1"]
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "validated: minari.load_dataset reads" in printed and "MiB per 100k decisions" in printed
    assert (out / "test" / "tenhou-v1" / "data").is_dir()
    assert main(args) == 2  # exists
    assert "exists" in capsys.readouterr().err
    assert main([*args, "--overwrite"]) == 0
    assert _load(out, monkeypatch, "test/tenhou-v1").total_steps == len(MahjongDataset(tenhou_dataset, device="cpu"))
    assert main(["mahjong", "export-minari", str(tenhou_dataset), str(out), "--dataset-id", "bad id!"]) == 2


def test_without_minari_the_error_names_the_extra(
    tenhou_dataset: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "minari", None)
    with pytest.raises(ImportError, match=r"pip install 'sb3-vlog\[minari\]'"):
        export_minari(tenhou_dataset, tmp_path / "out")
