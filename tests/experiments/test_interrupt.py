"""Ctrl-C on `sb3-vlog train`: finished runs are kept, the others resume from their checkpoint."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest


@pytest.mark.skipif(sys.platform == "win32", reason="process groups and SIGINT are POSIX")
def test_ctrl_c_keeps_finished_runs_and_the_rest_resume(tmp_path: Path) -> None:
    out = tmp_path / "runs"
    cli = [sys.executable, "-m", "sb3_vlog.commands", "train"]
    args = ["--env", "sb3_vlog/Maze-v0", "--algo", "vlog", "baseline", "--seeds", "0", "--jobs", "1", "--steps", "3000"]
    args += ["--eval-freq", "500", "--eval-episodes", "2", "--no-progress", "--out", str(out)]
    args += ["--hp", "learning_starts=300", "policy_kwargs.hidden_size=16", "--env-kwargs", "max_episode_steps=100"]
    # a new session, as a terminal's process group: SIGINT reaches the command and its workers
    process = subprocess.Popen(
        [*cli, *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True
    )
    deadline = time.monotonic() + 240
    second = out / "baseline" / "seed_0"
    while not (second / "checkpoint" / "state.pkl").exists():  # the first run finished, the second is going
        assert process.poll() is None and time.monotonic() < deadline, process.communicate()[0]
        time.sleep(0.2)
    os.killpg(process.pid, signal.SIGINT)
    output, _ = process.communicate(timeout=120)
    assert process.returncode == 1, output
    assert (out / "vlog" / "seed_0" / "result.json").is_file()  # the finished run is kept
    assert not (second / "result.json").exists()
    assert (
        f"baseline/seed_0 on sb3_vlog/Maze-v0: not finished (interrupted); continue it with: sb3-vlog train --resume {second}"
        in output
    )
    # --resume on the parent continues only the unfinished run, to its budget
    resumed = subprocess.run([*cli, "--resume", str(out), "--no-progress"], capture_output=True, text=True, timeout=240)
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert "baseline on sb3_vlog/Maze-v0 (seed 0, 3000 steps)" in resumed.stdout
    assert "vlog on" not in resumed.stdout
    assert json.loads((second / "result.json").read_text())["timesteps"][-1] == 3000


def _children(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (from /proc)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue  # gone meanwhile
        if int(fields[1]) == pid:
            found.append(int(stat.parent.name))
    return found


def _wait_gone(pids: list[int], seconds: float) -> list[int]:
    deadline = time.monotonic() + seconds
    alive = pids
    while alive and time.monotonic() < deadline:
        time.sleep(0.2)
        alive = [p for p in alive if Path(f"/proc/{p}").exists() and "Z" not in _state(p)]
    return alive


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "gone"


def _start_two_long_runs(out: Path) -> tuple[subprocess.Popen[str], list[int]]:
    cli = [sys.executable, "-m", "sb3_vlog.commands", "train"]
    args = ["--env", "sb3_vlog/Maze-v0", "--algo", "vlog", "baseline", "--seeds", "0", "--jobs", "2"]
    args += ["--steps", "200000", "--eval-freq", "500", "--eval-episodes", "2", "--no-progress", "--out", str(out)]
    args += ["--hp", "learning_starts=300", "policy_kwargs.hidden_size=16", "--env-kwargs", "max_episode_steps=100"]
    process = subprocess.Popen([*cli, *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 240
    states = [out / algo / "seed_0" / "checkpoint" / "state.pkl" for algo in ("vlog", "baseline")]
    while not all(s.exists() for s in states):  # both workers are training
        assert process.poll() is None and time.monotonic() < deadline, process.communicate()[0]
        time.sleep(0.2)
    workers = _children(process.pid)
    assert len(workers) >= 2, workers  # the two runs (and multiprocessing's resource tracker)
    return process, workers


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads the process tree from /proc")
def test_sigterm_to_the_command_stops_its_workers_and_keeps_the_checkpoints(tmp_path: Path) -> None:
    out = tmp_path / "runs"
    process, workers = _start_two_long_runs(out)
    process.send_signal(signal.SIGTERM)  # to the command only, as `kill PID` or a scheduler does
    output, _ = process.communicate(timeout=120)
    assert process.returncode == 1, output
    for algo in ("vlog", "baseline"):
        assert f"{algo}/seed_0 on sb3_vlog/Maze-v0: not finished (interrupted)" in output, output
        assert (out / algo / "seed_0" / "checkpoint" / "state.pkl").is_file()
    alive = _wait_gone(workers, 30)
    for pid in alive:
        os.kill(pid, signal.SIGKILL)
    assert alive == []


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads the process tree from /proc")
def test_workers_stop_when_the_command_is_killed(tmp_path: Path) -> None:
    process, workers = _start_two_long_runs(tmp_path / "runs")
    process.kill()  # SIGKILL: no handler runs in the command
    process.wait(timeout=60)  # (its output pipe stays open while the workers live)
    # each worker notices at its next progress report (every 1,000 env steps) and stops
    alive = _wait_gone(workers, 90)
    for pid in alive:  # do not leave them running if the test fails
        os.kill(pid, signal.SIGKILL)
    assert alive == []


@pytest.mark.skipif(sys.platform == "win32", reason="SIGTERM is POSIX")
def test_sigterm_to_a_single_run_prints_the_resume_hint_and_exits_1(tmp_path: Path) -> None:
    run = tmp_path / "run"
    cli = [sys.executable, "-m", "sb3_vlog.commands", "train", "--env", "sb3_vlog/Maze-v0", "--algo", "baseline"]
    args = ["--steps", "1000000", "--eval-freq", "500", "--eval-episodes", "2", "--no-progress", "--out", str(run)]
    args += ["--hp", "learning_starts=300", "policy_kwargs.hidden_size=16", "--env-kwargs", "max_episode_steps=100"]
    process = subprocess.Popen([*cli, *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 240
    while not (run / "checkpoint" / "state.pkl").exists():  # one run in this process (no worker pool)
        assert process.poll() is None and time.monotonic() < deadline, process.communicate()[0]
        time.sleep(0.2)
    process.send_signal(signal.SIGTERM)
    output, _ = process.communicate(timeout=120)
    assert process.returncode == 1, output  # the documented status of an unfinished run, not 143
    assert (
        f"baseline/seed_0 on sb3_vlog/Maze-v0: not finished (interrupted); continue it with: sb3-vlog train --resume {run}"
        in output
    )
    assert (run / "checkpoint" / "state.pkl").is_file() and not (run / "result.json").exists()
