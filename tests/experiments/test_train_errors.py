"""`sb3-vlog train` errors: checked once before any run (and before --overwrite removes anything), one
line and exit status 2; a run that goes NaN stops with exit status 2 naming the step."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import gymnasium as gym
import pytest

from sb3_vlog.commands import main
from sb3_vlog.commands.errors import TRACEBACK_ENV
from sb3_vlog.envs.toy import OracleHintBandit

TOY = "sb3_vlog/OracleHintBandit-v0"
NAN_ENV = "sb3_vlog_test/NanRewardBandit-v0"
SMALL = ["learning_starts=20", "train_freq=1", "batch_size=16", "policy_kwargs.hidden_size=16"]


class NanReward(gym.Wrapper):
    """The bandit, whose reward is NaN from the 30th step on."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.t = 0

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.t += 1
        return obs, float("nan") if self.t >= 30 else float(reward), terminated, truncated, info


if NAN_ENV not in gym.registry:
    gym.register(NAN_ENV, entry_point=lambda **kwargs: NanReward(OracleHintBandit(**kwargs)))


def _errors(capsys: pytest.CaptureFixture[str]) -> list[str]:
    return [line for line in capsys.readouterr().err.splitlines() if line.strip()]


def _old_run(folder: Path) -> dict[str, bytes]:
    folder.mkdir(parents=True)
    (folder / "config.json").write_text('{"algo": "vlog"}')
    (folder / "model.zip").write_bytes(b"the old run's model")
    return {p.name: p.read_bytes() for p in folder.iterdir()}


@pytest.fixture(autouse=True)
def _no_traceback(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(TRACEBACK_ENV, raising=False)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--env", "NoSuchEnv-v0"], r"--env 'NoSuchEnv-v0' is not a Gymnasium env id"),
        (["--env", TOY, "--env-kwargs", "n_contexts=-1"], r"--env-kwargs \['n_contexts=-1'\] does not build"),
        (["--env", TOY, "--hp", "learning_rat=1e-3"], r"--hp learning_rat=1e-3: .*unexpected keyword argument 'learning_rat'"),
        (["--env", TOY, "--hp", "policy_kwargs.hiden_size=8"], r"unexpected keyword argument 'hiden_size'"),
        (["--env", TOY, "--hp", "gamma=1.5"], r"gamma must be in \[0, 1\]"),
        (["--env", TOY, "--algo", "opd", "--teacher", "no/such/teacher.zip"], r"--teacher no/such/teacher.zip: no such"),
    ],
)
def test_bad_settings_are_one_line_before_any_run_and_keep_the_old_runs(
    extra: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "runs"
    old = _old_run(out / "vlog" / "seed_0")
    algos = ["--algo", "vlog", "baseline"] if "--algo" not in extra else []
    argv = ["train", *algos, "--seeds", "0", "1", "--steps", "50", "--out", str(out), "--overwrite", "--no-progress"]
    assert main([*argv, *extra]) == 2
    errors = _errors(capsys)
    assert len(errors) == 1 and errors[0].startswith("sb3-vlog train: error: ")
    assert re.search(message, errors[0]), errors[0]
    assert {p.name: p.read_bytes() for p in (out / "vlog" / "seed_0").iterdir()} == old  # --overwrite removed nothing
    assert sorted(p.name for p in out.rglob("*") if p.is_file()) == ["config.json", "model.zip"]  # no run started


def test_a_run_that_goes_nan_exits_2_naming_the_step(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["train", "--env", NAN_ENV, "--algo", "vlog", "--steps", "400", "--eval-episodes", "1", "--no-progress"]
    assert main([*argv, "--out", str(tmp_path / "run"), "--hp", *SMALL]) == 2
    errors = _errors(capsys)
    assert len(errors) == 1, errors
    assert errors[0].startswith("sb3-vlog train: error: VLOGDQN: training stopped at gradient step ")
    assert "(env step " in errors[0] and "loss=nan" in errors[0]
    assert not (tmp_path / "run" / "result.json").exists()
