"""A run folder has one owner, a resume says what it does, and a failed start leaves nothing."""

from __future__ import annotations

import importlib
import json
import os
import pickle
import re
import signal
import subprocess
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cloudpickle
import gymnasium as gym
import pytest

from sb3_vlog import VLOGDQN
from sb3_vlog.commands import main
from sb3_vlog.commands.errors import TRACEBACK_ENV
from sb3_vlog.experiments import run_experiment
from sb3_vlog.experiments.checkpoint import CHECKPOINT_DIR
from sb3_vlog.experiments.run_lock import RunLock, RunLockedError
from sb3_vlog.experiments.runner import resume_experiment

TOY = "sb3_vlog/OracleHintBandit-v0"
HP = ["learning_starts=20", "train_freq=1", "batch_size=16", "policy_kwargs.hidden_size=16"]
COMMON = ["--env", TOY, "--algo", "vlog", "--eval-episodes", "2", "--no-progress"]


@pytest.fixture(autouse=True)
def _no_traceback(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(TRACEBACK_ENV, raising=False)


def _errors(capsys: pytest.CaptureFixture[str]) -> list[str]:
    return [line for line in capsys.readouterr().err.splitlines() if line.strip()]


def _interrupted_run(run: Path, capsys: pytest.CaptureFixture[str]) -> dict[str, bytes]:
    """A 300-step run made to look cut after its checkpoint at 200 (monitor.csv has 300 episodes of 1 step)."""
    assert main(["train", *COMMON, "--steps", "300", "--out", str(run), "--eval-freq", "100", "--hp", *HP]) == 0
    (run / "result.json").unlink()
    (run / "model.zip").unlink()
    capsys.readouterr()
    return {name: (run / name).read_bytes() for name in ("config.json", "monitor.csv", "evaluations.npz")}


def _unchanged(run: Path, files: dict[str, bytes]) -> bool:
    return all((run / name).read_bytes() == content for name, content in files.items())


def _hold_lock(run: Path) -> subprocess.Popen[str]:
    script = textwrap.dedent(
        f"""
        import sys, time
        from sb3_vlog.experiments.run_lock import RunLock
        RunLock({str(run)!r}).acquire()
        print("held", flush=True)
        time.sleep(600)
        """
    )
    holder = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
    return holder


def test_a_second_writer_is_refused_naming_the_holder_and_a_killed_holder_does_not_block(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    files = _interrupted_run(run, capsys)
    holder = _hold_lock(run)
    try:
        for argv in (
            ["train", "--resume", str(run), "--no-progress"],
            ["train", *COMMON, "--steps", "300", "--out", str(run), "--overwrite", "--hp", *HP],
            ["train", *COMMON, "--steps", "300", "--out", str(run), "--hp", *HP],
        ):
            assert main(argv) == 2
            errors = _errors(capsys)
            assert len(errors) == 1 and f"{run} is in use by process {holder.pid} on " in errors[0], errors
        with pytest.raises(RunLockedError, match=f"in use by process {holder.pid}"):
            resume_experiment(run)  # the Python API too, before it touches a file
        with pytest.raises(RunLockedError):
            run_experiment(TOY, "vlog", steps=50, out_dir=run)
        assert _unchanged(run, files)
    finally:
        os.kill(holder.pid, signal.SIGKILL)
        holder.wait()
    # the killed holder's lock file stays, unlocked: the resume just runs
    assert (run / ".lock").is_file()
    assert main(["train", "--resume", str(run), "--no-progress"]) == 0
    assert json.loads((run / "result.json").read_text())["timesteps"] == [100, 200, 300]
    with RunLock(run) as lock:  # and it let the lock go
        assert lock.held


def test_resume_refuses_changed_settings_and_extends_only_the_budget(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    files = _interrupted_run(run, capsys)
    argv = ["train", "--resume", str(run), "--no-progress"]
    hp = ["gamma=0.9", "batch_size=32", "policy_kwargs.hidden_size=16"]
    assert main([*argv, "--steps", "500", "--hp", *hp, "--eval-freq", "50"]) == 2
    errors = _errors(capsys)
    assert len(errors) == 1, errors
    assert "--eval-freq: the run has 100, given 50" in errors[0]
    assert "--hp gamma: the run has the default, given 0.9" in errors[0]
    assert "--hp batch_size: the run has 16, given 32" in errors[0]
    assert "hidden_size" not in errors[0]  # a flag that agrees with the run is no difference
    assert main([*argv, "--algo", "baseline", "--seed", "3"]) == 2
    errors = _errors(capsys)
    assert "--seed: the run has 0, given 3" in errors[0] and "--algo: the run has 'vlog'" in errors[0]
    assert main([*argv, "--steps", "250"]) == 2
    assert "can only extend it" in _errors(capsys)[0]
    assert _unchanged(run, files)
    # --steps extends the budget: the run goes on to 500 and its config says so
    assert main([*argv, "--steps", "500"]) == 0
    assert json.loads((run / "config.json").read_text())["steps"] == 500
    assert json.loads((run / "result.json").read_text())["timesteps"] == [100, 200, 300, 400, 500]
    assert len((run / "monitor.csv").read_text().splitlines()) == 2 + 500  # one-step episodes, none counted twice


@pytest.mark.parametrize(
    ("damaged", "content"),
    [
        (f"{CHECKPOINT_DIR}/state.pkl", b"cut sh"),
        (f"{CHECKPOINT_DIR}/model.zip", b"PK\x03\x04 cut short"),
        (f"{CHECKPOINT_DIR}/replay_buffer.pkl", b"\x80\x05cut"),
        ("config.json", b'{"env_id": "sb3_vlog/Ora'),
    ],
)
def test_resume_names_a_damaged_file_and_touches_nothing(
    damaged: str, content: bytes, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    files = _interrupted_run(run, capsys)
    (run / damaged).write_bytes(content)
    files[damaged] = content
    assert main(["train", "--resume", str(run), "--no-progress"]) == 2
    errors = _errors(capsys)
    assert len(errors) == 1 and f"{run / damaged} is damaged" in errors[0], errors
    assert "--overwrite" in errors[0]
    assert _unchanged(run, files)  # monitor.csv was not cut
    with pytest.raises(ValueError, match="is damaged"):
        resume_experiment(run)
    assert _unchanged(run, files)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--seed", "-1"], r"--seed: seed must be an integer in \[0, 2\*\*32 - 1\]"),
        (["--device", "gpu0"], r"--device: device 'gpu0' is not a torch device"),
        (["--hp", *HP, "buffer_size=10000000000000"], r"MemoryError|Unable to allocate"),
    ],
)
def test_a_failed_start_leaves_nothing_and_the_corrected_command_runs(
    extra: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "runs" / "run"
    assert main(["train", *COMMON, "--steps", "60", "--out", str(run), *extra]) == 2
    errors = _errors(capsys)
    assert len(errors) == 1 and __import__("re").search(message, errors[0]), errors
    assert not (tmp_path / "runs").exists()
    assert main(["train", *COMMON, "--steps", "60", "--out", str(run), "--hp", *HP]) == 0
    assert (run / "result.json").is_file()


def test_a_run_that_fails_while_starting_removes_what_it_made(tmp_path: Path) -> None:
    # past every check the CLI makes: the replay buffer of the budget cannot be allocated
    run = tmp_path / "deep" / "run"
    with pytest.raises(MemoryError):
        run_experiment(TOY, "vlog", steps=60, out_dir=run, hyperparams=dict(buffer_size=10**13))
    assert not (tmp_path / "deep").exists()
    keep = tmp_path / "kept"
    keep.mkdir()
    (keep / "notes.txt").write_text("mine")
    with pytest.raises(MemoryError):
        run_experiment(TOY, "vlog", steps=60, out_dir=keep, hyperparams=dict(buffer_size=10**13))
    assert sorted(p.name for p in keep.iterdir()) == ["notes.txt"]  # only what the run made is removed


class _Payload:
    """Pickles as ``os.system("touch MARKER")``: what a crafted checkpoint file can hold."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[object, tuple[str]]:
        return os.system, (f"touch {self.marker}",)


def _rewrite(path: Path, change: Callable[[Any], Any]) -> None:
    with open(path, "rb") as f:
        content = pickle.load(f)
    with open(path, "wb") as f:
        pickle.dump(change(content), f)


def _with_env(state: dict[str, Any], env_bytes: bytes) -> dict[str, Any]:
    return {**state, "env": env_bytes}


@pytest.mark.parametrize("target", ["state.pkl", "its training env", "replay_buffer.pkl"])
def test_resume_refuses_a_crafted_checkpoint_file_and_runs_none_of_its_code(
    target: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run, marker = tmp_path / "run", tmp_path / "ran"
    files = _interrupted_run(run, capsys)
    state, buffer = run / CHECKPOINT_DIR / "state.pkl", run / CHECKPOINT_DIR / "replay_buffer.pkl"
    if target == "state.pkl":
        _rewrite(state, lambda content: {**content, "evaluation": _Payload(marker)})
    elif target == "its training env":
        _rewrite(state, lambda content: _with_env(content, pickle.dumps(_Payload(marker))))
    else:
        _rewrite(buffer, lambda content: setattr(content, "extra", _Payload(marker)) or content)
    files.update({str(p.relative_to(run)): p.read_bytes() for p in (state, buffer)})
    named = f"{buffer if target == 'replay_buffer.pkl' else state}{' (its training env)' if target.startswith('its') else ''}"
    system = f"{os.system.__module__}.system"
    assert main(["train", "--resume", str(run), "--no-progress"]) == 2
    errors = _errors(capsys)
    assert len(errors) == 1 and f"{named} names {system}, which is not a class" in errors[0], errors
    assert "--trust-module" in errors[0]
    assert not marker.exists() and _unchanged(run, files)  # monitor.csv was not cut
    with pytest.raises(ValueError, match=re.escape(f"{named} names {system}")):
        resume_experiment(run)
    assert not marker.exists() and _unchanged(run, files)
    if target == "replay_buffer.pkl":  # the Python API keeps SB3's behaviour: it runs the file's code
        model = VLOGDQN("MultiInputPolicy", gym.make(TOY), policy_kwargs=dict(hidden_size=16))
        model.load_replay_buffer(buffer)
        assert marker.exists()


def test_resume_loads_an_env_of_another_module_only_when_trusted(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    files = _interrupted_run(run, capsys)
    module = f"my_envs_{tmp_path.name.replace('-', '_')}"
    (tmp_path / f"{module}.py").write_text(
        "from sb3_vlog.envs.toy import OracleHintBandit\n\n\nclass MyBandit(OracleHintBandit):\n    pass\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    my_bandit = importlib.import_module(module).MyBandit

    def as_mine(state: dict[str, Any]) -> dict[str, Any]:
        env = pickle.loads(state["env"])
        env.unwrapped.__class__ = my_bandit  # the checkpoint of a run on the user's own env
        return _with_env(state, cloudpickle.dumps(env))

    _rewrite(run / CHECKPOINT_DIR / "state.pkl", as_mine)
    monkeypatch.delitem(sys.modules, module)
    files[f"{CHECKPOINT_DIR}/state.pkl"] = (run / CHECKPOINT_DIR / "state.pkl").read_bytes()
    assert main(["train", "--resume", str(run), "--no-progress"]) == 2
    errors = _errors(capsys)
    expected = f"{run / CHECKPOINT_DIR / 'state.pkl'} (its training env) names {module}.MyBandit"
    assert len(errors) == 1 and expected in errors[0] and f"--trust-module {module}" in errors[0], errors
    assert module not in sys.modules and _unchanged(run, files)  # refused before it is imported
    assert main(["train", "--resume", str(run), "--no-progress", "--trust-module", module]) == 0
    assert json.loads((run / "result.json").read_text())["timesteps"] == [100, 200, 300]
