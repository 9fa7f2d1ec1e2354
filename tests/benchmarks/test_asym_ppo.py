"""benchmarks/asym_ppo.py: a tiny run prints the table of both methods and the final comparison."""

import re

import pytest


def test_tiny_run_prints_mean_and_sem_per_evaluation(capsys: pytest.CaptureFixture[str], load_script) -> None:
    module = load_script("benchmarks/asym_ppo.py")
    args = ["--seeds", "0-1", "--steps", "64", "--eval-every", "32", "--episodes", "1", "--n-envs", "2"]
    module.main([*args, "--n-steps", "16", "--batch-size", "32", "--n-epochs", "1"])
    lines = [line for line in capsys.readouterr().out.splitlines() if not line.startswith("#")]
    assert lines[0].split() == ["steps", "asym-ppo", "ppo-executor"]
    rows = [re.findall(r"(-?[0-9.]+) ± +([0-9.]+)", line) for line in lines[1:3]]
    assert [line.split()[0] for line in lines[1:3]] == ["32", "64"]
    assert all(len(row) == 2 and all(float(mean) < 0 for mean, _ in row) for row in rows)  # rewards are -distance
    assert lines[3].startswith("final asym-ppo - ppo-executor:") and "paired SEM, 2 seeds" in lines[3]
