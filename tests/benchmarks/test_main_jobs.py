"""The main job (benchmarks/hint_bandit.py) and the maze benchmark's report, on tiny budgets."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def benchmark_output(script: str, *args: str) -> str:
    """The stdout of ``benchmarks/<script>`` run with ``args`` (which must exit 0)."""
    command = [sys.executable, str(ROOT / "benchmarks" / script), *args]
    return subprocess.run(command, capture_output=True, text=True, check=True, timeout=600).stdout


def test_hint_bandit_main_job_prints_the_table_and_writes_the_figure(tmp_path: Path) -> None:
    args = ["--seeds", "0-1", "--steps", "300", "--algos", "vlog", "baseline", "--eval-episodes", "20", "--out", str(tmp_path)]
    out = benchmark_output("hint_bandit.py", *args)
    for algo in ("vlog", "baseline"):
        row = re.search(rf"^{algo}\s+([0-9.]+) ± ([0-9.]+)\s", out, re.MULTILINE)
        assert row, out
        assert 0.0 <= float(row.group(1)) <= 1.0
    assert "VLOG - best method that acts without the oracle (baseline):" in out
    assert (tmp_path / "sb3_vlog_OracleHintBandit-v0_success.png").stat().st_size > 1000


def test_maze_benchmark_runs_in_parallel_and_reports(tmp_path: Path) -> None:
    common = ["--out", str(tmp_path), "--max-episode-steps", "50"]
    args = ["--seeds", "0", "--steps", "600", "--algos", "vlog", "baseline", "--eval-episodes", "2", "--jobs", "2"]
    out = benchmark_output("maze.py", *args, *common, "--learning-starts", "200", "--hp", "policy_kwargs.hidden_size=16")
    assert re.search(r"^VLOG\s+1\s+600-600\s", out, re.MULTILINE), out
    pngs = (
        "sb3_vlog_Maze-v0_success.png",
        "sb3_vlog_Maze-v0_eps_success.png",
        "maze_success_main_methods.png",
        "maze_latent_map_main_methods.png",
        "maze_latent_pca.png",
        "sb3_vlog_Maze-v0_train_stats.png",
    )
    for name in pngs:
        assert (tmp_path / name).stat().st_size > 1000, name
    report = benchmark_output("maze.py", "--report", *common)
    assert re.search(r"^Baseline\s+1\s", report, re.MULTILINE)
    assert "== main methods: VLOG, Baseline ==" in report and (tmp_path / "maze_tables.md").is_file()
    per_seed = report.split("per seed, each run to its end")[1]
    # VLOG samples its latent when greedy (the authors' protocol): its prior-mean greedy policy is reported beside it
    first, lost = r"(-|[0-9.]+[kM])", r"(-|[0-9]+/[0-9]+)"
    assert re.search(rf"^  VLOG\s+seed 0: {first} \({first}\) \[{first}\]; {lost} \({lost}\) \[{lost}\]$", per_seed, re.M)
    assert re.search(rf"^  Baseline\s+seed 0: {first} \({first}\); {lost} \({lost}\)$", per_seed, re.M)
    check = benchmark_output("maze_policy_check.py", str(tmp_path / "vlog" / "seed_0"), str(tmp_path / "baseline" / "seed_0"))
    fractions = [float(v) for v in re.findall(r"^  (?:prior mean|executor)\s+([0-9.]+) of the readings$", check, re.MULTILINE)]
    assert len(fractions) == 2 and all(0.0 <= f <= 1.0 for f in fractions), check
    assert "KL(q || p), mean" in check


def test_relapses_count_the_evaluations_below_the_level_after_the_first_that_reached_it(load_script) -> None:
    relapses = load_script("benchmarks/maze.py").relapses
    assert relapses(np.array([0.0, 0.5, 1.0, 1.0, 0.0, 0.9, 0.3])) == "2/4"
    assert relapses(np.array([0.0, 1.0])) == "0/0"
    assert relapses(np.array([0.0, 0.8])) == "-"


def test_maze_benchmark_runs_asymmetric_ppo_and_resumes_it(tmp_path: Path) -> None:
    """The on-policy method takes no learning_starts, gets the maze discount, and resumes from its checkpoint."""
    import json

    common = ["--out", str(tmp_path), "--max-episode-steps", "50"]
    args = ["--seeds", "0", "--steps", "256", "--algos", "asym-ppo", "--eval-episodes", "2", "--jobs", "1"]
    ppo = ["--hp", "n_steps=64", "batch_size=32", "--checkpoint-freq", "100"]
    out = benchmark_output("maze.py", *args, *common, *ppo)
    assert re.search(r"^AsymmetricPPO\s+1\s+250-250\s", out, re.MULTILINE), out
    run = tmp_path / "asym-ppo" / "seed_0"
    config = json.loads((run / "config.json").read_text())
    assert config["hyperparams"]["gamma"] == 0.995 and "learning_starts" not in config["hyperparams"]
    assert (run / "checkpoint" / "model.zip").is_file() and not (run / "checkpoint" / "replay_buffer.pkl").exists()
    for name in ("result.json", "model.zip"):  # as if it had been cut short after its checkpoint
        (run / name).unlink()
    # the report of runs with no final model has the curves (the PCA reads the checkpoint's model)
    report = benchmark_output("maze.py", "--report", *common)
    assert re.search(r"^AsymmetricPPO\s+1\s+250-250\s", report, re.MULTILINE)
    resumed = benchmark_output("maze.py", "--resume", *common)
    assert (run / "result.json").is_file() and (run / "model.zip").is_file(), resumed
    assert json.loads((run / "result.json").read_text())["completed"]
    # a run started without checkpoints is left as it is, and said so
    shutil.rmtree(run / "checkpoint")
    for name in ("result.json", "model.zip"):
        (run / name).unlink()
    again = benchmark_output("maze.py", "--resume", *common)
    assert "no checkpoint (it was started without one), so it cannot resume" in again, again


def test_shortest_path_moves_lead_from_the_start_to_the_goal_in_62_steps(load_script) -> None:
    module = load_script("benchmarks/maze_policy_check.py")
    from sb3_vlog.envs.maze import GOAL, MAZE_CELLS, START, transition_table

    good, table = module.shortest_path_moves(), transition_table(MAZE_CELLS)
    cell, steps = START, 0
    while cell != GOAL:
        action = int(good[cell].argmax())
        assert good[cell][action]
        cell = tuple(int(v) for v in table[cell][action])
        steps += 1
    assert steps == 62
    assert good.any(axis=2).sum() == MAZE_CELLS.size - 1  # every cell but the goal has a move closer


def test_hint_bandit_runs_an_on_policy_method_with_its_own_settings(tmp_path: Path, load_script) -> None:
    module = load_script("benchmarks/hint_bandit.py")
    assert module.settings_of("asym-ppo") == module.ON_POLICY_SETTINGS
    assert module.settings_of("vlog") == module.SETTINGS
    args = ["--seeds", "0", "--steps", "256", "--algos", "asym-ppo", "--eval-episodes", "10", "--out", str(tmp_path)]
    out = benchmark_output("hint_bandit.py", *args)
    assert re.search(r"^asym-ppo\s+[0-9.]+ ± [0-9.]+\s", out, re.MULTILINE), out
