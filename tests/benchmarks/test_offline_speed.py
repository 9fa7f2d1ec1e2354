"""benchmarks/offline_speed.py: a tiny run on a self-play dataset prints both precisions, the accuracies and the ratio last."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "offline_speed.py"


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    pytest.importorskip("pymahjong")
    from sb3_vlog.mahjong.selfplay import generate_selfplay_dataset

    out = tmp_path_factory.mktemp("offline_speed") / "ds"
    generate_selfplay_dataset(out, n_games=2, hands_per_game=1, seed=0, validation_fraction=0.5)
    return out


def test_tiny_run_prints_both_precisions_and_the_ratio_last(dataset: Path) -> None:
    args = ["--dataset", str(dataset), "--hidden-size", "16", "--batch-size", "16", "--steps", "4", "--rounds", "2"]
    args += ["--accuracy-steps", "2", "--seeds", "0", "1"]
    out = subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, check=True, timeout=600)
    lines = out.stdout.strip().splitlines()
    assert lines[0].startswith("offline vlog cql, hidden size 16, batch 16")
    assert lines[1].startswith("held-out accuracy after 2 gradient steps")
    assert re.fullmatch(r"  seed 0: fp32 [0-9.]+   bf16 [0-9.]+", lines[2])
    assert re.fullmatch(r"  seed 1: fp32 [0-9.]+   bf16 [0-9.]+", lines[3])
    assert lines[4].startswith("  mean fp32 ")
    speeds = {}
    for line in lines[5:7]:
        match = re.match(r"^(fp32|bf16)(?: \(ran fp32\))?\s+([0-9.]+) gradient steps/s\s+\(([0-9.]+) per CPU-second\)$", line)
        assert match, line
        speeds[match.group(1)] = float(match.group(2))
    assert list(speeds) == ["fp32", "bf16"] and all(v > 0 for v in speeds.values())
    ratio = re.fullmatch(r"bf16/fp32 gradient steps/s ratio: ([0-9.]+) \(per CPU-second: ([0-9.]+)\)", lines[-1])
    assert ratio and float(ratio.group(1)) == pytest.approx(speeds["bf16"] / speeds["fp32"], rel=0.02, abs=0.006)


def test_a_dataset_or_logs_is_required() -> None:
    out = subprocess.run([sys.executable, str(SCRIPT)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "--dataset" in out.stderr


def test_grid_prints_a_side_by_side_table_and_the_cost_of_a_match(dataset: Path) -> None:
    args = ["--dataset", str(dataset), "--algo", "vlog", "baseline", "--objective", "bc", "cql", "--hidden-size", "8"]
    args += ["--batch-size", "8", "--steps", "1", "--rounds", "1", "--precisions", "fp32", "--arena-matches", "1"]
    args += ["--arena-hands", "1"]
    out = subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, check=True, timeout=600)
    lines = out.stdout.strip().splitlines()
    head = lines.index("gradient steps/s, device=cpu, torch threads=1 (wall clock; per CPU-second in brackets):")
    assert lines[head + 1].split() == ["algo", "objective", "hidden", "batch", "fp32", "steps/s"]  # one precision: no ratio
    rows = [line.split() for line in lines[head + 2 : head + 6]]
    assert [row[:4] for row in rows] == [[a, o, "8", "8"] for a in ("vlog", "baseline") for o in ("bc", "cql")]
    assert all(float(row[4]) > 0 for row in rows)
    assert not any(line.startswith("bf16") for line in lines)
    assert re.fullmatch(
        r"arena: 1 match\(es\) of 1 hands, vlog x2 vs baseline x2, hidden 8, untrained, cpu, torch threads=1, 1 process: "
        r"[0-9.]+ s per match \([0-9.]+ s per hand\)",
        lines[-1],
    ), lines[-1]
