"""benchmarks/subnormals.py: it counts the subnormal Adam moments, times both float modes and prints the ratio last."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
import torch as th

from sb3_vlog.common.subnormals import subnormals_flushed
from sb3_vlog.experiments.runner import run_experiment

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "subnormals.py"
SMALL = {"learning_starts": 100, "policy_kwargs": {"hidden_size": 32}, "target_update_interval": 100}


def stuck_state(n_zero_grad: int, n_live: int) -> dict:
    """An Adam state whose first ``n_zero_grad`` weights have had zero gradients for 30k steps."""
    weight = th.zeros(n_zero_grad + n_live, requires_grad=True)
    optimizer = th.optim.Adam([weight], lr=1e-3)
    weight.grad = th.full_like(weight, 1e-15)  # v = 1e-33: subnormal after 11k zero-gradient steps, stuck after 21k
    optimizer.step()
    grad = th.full_like(weight, 1e-3)
    grad[:n_zero_grad] = 0.0
    weight.grad = grad
    for _ in range(30_000):
        optimizer.step()
    return optimizer.state_dict()


def test_the_subnormal_share_counts_the_stuck_moments_and_the_flush_is_undone(load_script) -> None:
    bench = load_script("benchmarks/subnormals.py")
    state = stuck_state(n_zero_grad=3, n_live=5)
    assert bench.subnormal_share(state) == (2 * 3, 2 * 8)  # exp_avg and exp_avg_sq of the 3 zero-gradient weights
    assert bench.optimizer_step_ms(state, flush=True, n_steps=3) > 0
    assert not subnormals_flushed()
    assert bench.subnormal_share(state) == (6, 16)  # the benchmark stepped a copy


def test_a_tiny_run_prints_the_share_both_modes_and_the_ratio_last(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    run_experiment(
        "sb3_vlog/OracleHintBandit-v0", "vlog", steps=400, out_dir=run_dir, hyperparams=SMALL, checkpoint_freq=200,
        eval_freq=10_000, n_eval_episodes=2,
    )  # fmt: skip
    monitor = (run_dir / "monitor.csv").read_bytes()
    args = [str(run_dir), "--steps", "50", "--optimizer-steps", "3", "--rounds", "1"]
    out = subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, check=True, timeout=600)
    lines = out.stdout.strip().splitlines()
    share = re.fullmatch(r".*: Adam state ([0-9,]+) values, ([0-9,]+) subnormal \(([0-9.]+)%\)", lines[0])
    assert share and int(share.group(1).replace(",", "")) > 0
    assert re.fullmatch(r"default  Adam step +[0-9.]+ ms", lines[1]) and lines[2].startswith("flushed  Adam step")
    speeds = {}
    for line in lines[3:5]:
        match = re.fullmatch(r"(default|flushed)\s+training\s+([0-9.]+) env steps/s\s+\(([0-9.]+) per CPU-second\)", line)
        assert match, line
        speeds[match.group(1)] = float(match.group(2))
    assert lines[5].startswith("flushed/default Adam step time ratio: ")
    ratio = re.fullmatch(r"flushed/default env steps/s ratio: ([0-9.]+) \(per CPU-second: ([0-9.]+)\)", lines[-1])
    assert ratio and float(ratio.group(1)) == pytest.approx(speeds["flushed"] / speeds["default"], rel=0.02, abs=0.006)
    assert (run_dir / "monitor.csv").read_bytes() == monitor  # the run itself is only read


def test_a_run_without_a_checkpoint_is_refused(tmp_path: Path) -> None:
    out = subprocess.run([sys.executable, str(SCRIPT), str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "has no checkpoint" in out.stderr
