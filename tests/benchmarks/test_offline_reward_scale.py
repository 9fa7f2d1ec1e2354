"""benchmarks/offline_reward_scale.py: a tiny run prints one row per scale and seed, and the ratios last."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "offline_reward_scale.py"


def test_tiny_run_prints_rows_and_the_ratio_of_the_terms(tmp_path: Path) -> None:
    pytest.importorskip("pymahjong")
    from sb3_vlog.mahjong.selfplay import generate_selfplay_dataset

    dataset = tmp_path / "ds"
    generate_selfplay_dataset(dataset, n_games=2, hands_per_game=1, seed=0, validation_fraction=0.5)
    args = ["--dataset", str(dataset), "--steps", "3", "--window", "2", "--hidden-size", "16", "--batch-size", "8"]
    args += ["--scales", "0.001", "1", "--seeds", "0"]
    out = subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, check=True, timeout=600)
    lines = out.stdout.strip().splitlines()
    rows = [line.split() for line in lines[2:4]]
    assert [r[:2] for r in rows] == [["0.001", "0"], ["1", "0"]]
    q_loss, cql = [float(r[2]) for r in rows], [float(r[3]) for r in rows]
    ratios = [float(r[4]) for r in rows]
    assert ratios == pytest.approx([c / q for c, q in zip(cql, q_loss, strict=True)], rel=0.01)
    match = re.fullmatch(r"cql_term/q_loss: ([0-9.e+-]+) at scale 0\.001, ([0-9.e+-]+) at scale 1", lines[-1])
    assert match, lines[-1]
    assert [float(match.group(1)), float(match.group(2))] == pytest.approx(ratios, rel=0.01)
