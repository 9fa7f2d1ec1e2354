"""Fixtures of the offline Mahjong tests: real Tenhou logs when present, self-play data always."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
TENHOU_DIR = REPO_ROOT.parent / "shared" / "data" / "tenhou"
# three logs; the second one has a double ron in its second hand (pymahjong's own checker stops there)
TENHOU_LOGS = (
    "2020010100gm-00a9-0000-03aa14b0.xml",
    "2020010100gm-00a9-0000-0b366d75.xml",
    "2020010100gm-00a9-0000-0fc130ac.xml",
)


@pytest.fixture(scope="session")
def tenhou_logs() -> list[Path]:
    """Paths of three real Tenhou logs; the test is skipped when ../shared/data/tenhou is absent."""
    paths = [TENHOU_DIR / name for name in TENHOU_LOGS]
    missing = [p for p in paths if not p.is_file()]
    if missing:
        pytest.skip(f"real Tenhou logs not found ({missing[0]}): these tests need ../shared/data/tenhou next to the repo")
    return paths


@pytest.fixture(scope="session")
def tenhou_dataset(tenhou_logs: list[Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A dataset built from two real logs (one process)."""
    from sb3_vlog.mahjong.builder import build_dataset

    logs = tmp_path_factory.mktemp("tenhou_logs")
    for p in tenhou_logs[:2]:
        shutil.copy(p, logs / p.name)
    out = tmp_path_factory.mktemp("tenhou_ds") / "ds"
    build_dataset(logs, out, workers=1, validation_fraction=0.5, progress=False)
    return out


@pytest.fixture(scope="session")
def selfplay_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A random self-play dataset: 3 games of 4 hands."""
    from sb3_vlog.mahjong.selfplay import generate_selfplay_dataset

    out = tmp_path_factory.mktemp("selfplay") / "ds"
    generate_selfplay_dataset(out, n_games=3, hands_per_game=4, seed=0, validation_fraction=0.34)
    return out
