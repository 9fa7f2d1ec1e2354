"""Fixtures of the offline-training tests: a small random self-play dataset always, real Tenhou logs when present."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from sb3_vlog.mahjong.dataset import MahjongDataset

TENHOU_DIR = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "tenhou"
TENHOU_LOGS = ("2020010100gm-00a9-0000-03aa14b0.xml", "2020010100gm-00a9-0000-0fc130ac.xml")

SMALL = {"batch_size": 32, "target_update_interval": 3, "policy_kwargs": {"hidden_size": 32}}


@pytest.fixture()
def small() -> dict:
    """Hyperparameters of the fast test models (a fresh copy)."""
    return {**SMALL, "policy_kwargs": dict(SMALL["policy_kwargs"])}


@pytest.fixture(scope="session")
def selfplay_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Random self-play: 3 games of 2 hands (a few hundred records), one game in validation."""
    from sb3_vlog.mahjong.selfplay import generate_selfplay_dataset

    out = tmp_path_factory.mktemp("offline_selfplay") / "ds"
    generate_selfplay_dataset(out, n_games=3, hands_per_game=2, seed=3, validation_fraction=0.34)
    return out


@pytest.fixture()
def selfplay(selfplay_path: Path) -> MahjongDataset:
    return MahjongDataset(selfplay_path, device="cpu", reward_scale=1e-3, seed=0)


@pytest.fixture(scope="session")
def tenhou_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A dataset of two real Tenhou logs; skipped when ../shared/data/tenhou is absent."""
    paths = [TENHOU_DIR / name for name in TENHOU_LOGS]
    missing = [p for p in paths if not p.is_file()]
    if missing:
        pytest.skip(f"real Tenhou logs not found ({missing[0]}): these tests need ../shared/data/tenhou next to the repo")
    from sb3_vlog.mahjong.builder import build_dataset

    logs = tmp_path_factory.mktemp("offline_tenhou_logs")
    for p in paths:
        shutil.copy(p, logs / p.name)
    out = tmp_path_factory.mktemp("offline_tenhou") / "ds"
    build_dataset(logs, out, workers=1, validation_fraction=0.5, progress=False)
    return out
