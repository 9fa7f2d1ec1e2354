"""benchmarks/throughput.py: a tiny real run of every algorithm, and the printed figures."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "throughput.py"


def test_tiny_run_prints_each_algorithm_and_the_ratio_last() -> None:
    pytest.importorskip("minatar")
    args = ["--steps", "24", "--warmup", "128", "--buffer-size", "500", "--rounds", "2"]
    args += ["--algos", "dqn", "vlog", "baseline", "dqn-plain"]
    out = subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, check=True, timeout=300)
    lines = out.stdout.strip().splitlines()
    figures = {}
    for line in lines[1:5]:
        match = re.match(r"^(.+?)\s+([0-9.]+) env steps/s\s+\(([0-9.]+) per CPU-second\)$", line)
        assert match, line
        figures[match.group(1)] = float(match.group(2))
    assert list(figures) == ["SB3 DQN", "VLOGDQN", "BaselineDQN", "SB3 DQN (plain CNN)"]
    assert all(value > 0 for value in figures.values())
    assert lines[-2].startswith("vlog/dqn(plain CNN) speed ratio: ")
    ratio = re.fullmatch(r"vlog/dqn speed ratio: ([0-9.]+)", lines[-1])
    assert ratio and float(ratio.group(1)) == pytest.approx(figures["VLOGDQN"] / figures["SB3 DQN"], abs=0.006)


def test_dqn_gets_the_executor_frame_and_the_same_cnn(load_script) -> None:
    pytest.importorskip("minatar")
    bench = load_script("benchmarks/throughput.py")
    args = bench.parse_args(["--warmup", "128", "--buffer-size", "500"])
    dqn, vlog = bench.make_model("dqn", args), bench.make_model("vlog", args)
    assert dqn.observation_space == vlog.observation_space["observation"]
    assert type(dqn.q_net.features_extractor) is bench.MinAtarCNN
    assert type(vlog.q_net.prior_encoder) is bench.MinAtarCNN and type(vlog.q_net.posterior_encoder) is bench.MinAtarCNN
    for name in (
        "batch_size",
        "buffer_size",
        "learning_starts",
        "target_update_interval",
        "gamma",
        "exploration_initial_eps",
        "exploration_final_eps",
    ):
        assert getattr(dqn, name) == getattr(vlog, name), name
    assert dqn.train_freq == vlog.train_freq and dqn.gradient_steps == vlog.gradient_steps == 1


def test_bad_arguments_are_refused(load_script) -> None:
    bench = load_script("benchmarks/throughput.py")
    with pytest.raises(SystemExit):
        bench.parse_args(["--warmup", "64"])
    with pytest.raises(SystemExit):
        bench.parse_args(["--steps", "0"])
    with pytest.raises(SystemExit):
        bench.parse_args(["--steps", "10", "--rounds", "11"])


def test_rounds_time_every_step_after_the_warm_up(load_script) -> None:
    pytest.importorskip("minatar")
    bench = load_script("benchmarks/throughput.py")
    args = bench.parse_args(["--steps", "30", "--warmup", "128", "--buffer-size", "500", "--rounds", "3"])
    run = bench.TimedRun("baseline", args)
    for _ in range(3):
        run.advance(10)
    # SB3 collects train_freq=4 steps at a time, so each chunk may run a few steps more: all are timed
    assert 128 + 30 <= run.model.num_timesteps <= 128 + 30 + 3 * 3
    assert run.timer.timed_steps == run.model.num_timesteps - 128
    assert run.throughput().wall > 0


def test_maze_run_prints_the_maze_figure_last() -> None:
    args = ["--env", "maze", "--steps", "24", "--warmup", "128", "--buffer-size", "500", "--algos", "vlog", "baseline", "dqn"]
    out = subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, check=True, timeout=300)
    lines = out.stdout.strip().splitlines()
    assert lines[0].startswith("sb3_vlog/Maze-v0")
    vlog = next(float(m.group(1)) for line in lines if (m := re.match(r"^VLOGDQN\s+([0-9.]+) env steps/s", line)))
    last = re.fullmatch(r"vlog maze env steps/s: ([0-9.]+)", lines[-1])
    assert last and float(last.group(1)) == pytest.approx(vlog, abs=0.06)


def test_bf16_run_labels_the_precision_and_prints_its_ratio(load_script) -> None:
    pytest.importorskip("minatar")
    args = ["--steps", "8", "--warmup", "128", "--buffer-size", "500", "--precision", "bf16"]
    args += ["--algos", "dqn", "vlog", "vlog-fp32"]
    out = subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, check=True, timeout=300)
    lines = out.stdout.strip().splitlines()
    assert lines[0].endswith("precision bf16")
    names = [re.split(r"\s{2,}", line.strip())[0] for line in lines[1:4]]
    assert names == ["SB3 DQN", "VLOGDQN (bf16)", "VLOGDQN (fp32)"]
    assert re.fullmatch(r"vlog bf16/fp32 speed ratio: [0-9.]+", lines[-2])
    assert re.fullmatch(r"vlog/dqn speed ratio: [0-9.]+", lines[-1])
    bench = load_script("benchmarks/throughput.py")
    parsed = bench.parse_args(["--precision", "bf16"])
    assert bench.make_model("vlog", parsed).precision == "bf16"
    assert bench.make_model("vlog-fp32", parsed).precision == "fp32"
    assert bench.make_model("baseline", parsed).precision == "bf16"


@pytest.mark.parametrize("env", ["maze", "minatar"])
def test_seed_batch_run_prints_the_speedup_last(env: str) -> None:
    if env == "minatar":
        pytest.importorskip("minatar")
    args = ["--env", env, "--seed-batch", "2", "--steps", "16", "--warmup", "128", "--buffer-size", "500", "--rounds", "2"]
    out = subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, check=True, timeout=600)
    lines = out.stdout.strip().splitlines()
    speedups = {}
    for line in lines[1:-1]:
        match = re.match(r"^(VLOGDQN|BaselineDQN)\s+(fp32|bf16) \(runs \w+\): 1 seed .* speedup ([0-9.]+);", line)
        assert match, line
        speedups[(match.group(1), match.group(2))] = float(match.group(3))
    assert sorted(speedups) == [("BaselineDQN", "bf16"), ("BaselineDQN", "fp32"), ("VLOGDQN", "bf16"), ("VLOGDQN", "fp32")]
    last = re.fullmatch(rf"vlog {env} seed-batch speedup: ([0-9.]+)", lines[-1])
    assert last and float(last.group(1)) == pytest.approx(speedups[("VLOGDQN", "fp32")], abs=0.006)
