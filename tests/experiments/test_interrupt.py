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
