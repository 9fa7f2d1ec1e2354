"""Offline runs: --out refuses an existing run unless --overwrite, NaN stops training with exit 2, diverged models
are refused, model files import only sb3_vlog's modules unless trusted; every error is one line."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
import torch as th

from sb3_vlog.commands import main
from sb3_vlog.mahjong.dataset import MahjongDataset
from sb3_vlog.offline.models import load_model, make_offline_model

SMALL_HP = ["batch_size=16", "policy_kwargs.hidden_size=16", "target_update_interval=2"]


def _errors(capsys: pytest.CaptureFixture[str]) -> list[str]:
    return [line for line in capsys.readouterr().err.splitlines() if "error:" in line]


def _train(dataset: Path, out: Path, *extra: str) -> list[str]:
    args = ["mahjong", "train", "--dataset", str(dataset), "--algo", "baseline", "--objective", "cql", "--steps", "2"]
    return [*args, "--out", str(out), "--hp", *SMALL_HP, "--no-progress", "--log-interval", "1", *extra]


def test_train_out_refuses_an_existing_run_unless_overwrite(
    selfplay_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    assert main(_train(selfplay_path, out)) == 0
    (out / "my_notes.txt").write_text("keep me")
    first = (out / "model.zip").read_bytes()
    capsys.readouterr()
    assert main(_train(selfplay_path, out, "--seed", "1")) == 2
    errors = _errors(capsys)
    assert len(errors) == 1 and "already holds a run" in errors[0] and "--overwrite" in errors[0]
    assert (out / "model.zip").read_bytes() == first  # untouched
    assert main(_train(selfplay_path, out, "--seed", "1", "--overwrite", "--verify")) == 0
    assert (out / "model.zip").read_bytes() != first and (out / "my_notes.txt").read_text() == "keep me"
    assert [p.name for p in (out / "tb").iterdir()] == ["baseline_cql_1"]  # the old run's logs were replaced


def test_nan_rewards_stop_training_with_exit_2(
    selfplay_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ds = tmp_path / "nan_ds"
    shutil.copytree(selfplay_path, ds)
    reward = np.load(ds / "reward.npy")
    reward[:] = np.nan
    np.save(ds / "reward.npy", reward)  # same size: only --verify would notice the change
    assert main(_train(ds, tmp_path / "run")) == 2
    errors = _errors(capsys)
    assert len(errors) == 1 and "training stopped at gradient step 1" in errors[0] and "q_loss=nan" in errors[0]
    assert main(_train(selfplay_path, tmp_path / "run2", "--reward-scale", "nan")) == 2
    assert "reward_scale must be finite" in _errors(capsys)[0]
    assert not (tmp_path / "run2").exists()  # refused before any work


def test_accuracy_refuses_a_diverged_model(selfplay_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    dataset = MahjongDataset(selfplay_path, device="cpu")
    model = make_offline_model(
        "baseline", dataset.observation_space, dataset.action_space, {"policy_kwargs": {"hidden_size": 8}}
    )
    with th.no_grad():
        next(model.policy.parameters()).fill_(float("nan"))
    model.save(tmp_path / "nan.zip")
    assert main(["mahjong", "accuracy", str(tmp_path / "nan.zip"), "--dataset", str(selfplay_path), "--no-progress"]) == 2
    errors = _errors(capsys)
    assert len(errors) == 1 and "NaN/inf" in errors[0] and "diverged" in errors[0]


def test_model_files_import_only_trusted_modules(
    selfplay_path: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    name = f"planted_{tmp_path.name.replace('-', '_')}"
    (tmp_path / f"{name}.py").write_text(
        "import builtins\nfrom sb3_vlog import BaselineDQN\nbuiltins.PLANTED_MODEL_IMPORTED = True\n"
        "class MyDQN(BaselineDQN):\n    pass\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    module = __import__(name)
    dataset = MahjongDataset(selfplay_path, device="cpu")
    model = module.MyDQN("MultiInputPolicy", None, buffer_size=1, _init_setup_model=False, policy_kwargs={"hidden_size": 8})
    model.observation_space, model.action_space, model.n_envs = dataset.observation_space, dataset.action_space, 1
    model._setup_model()
    model.save(tmp_path / "mine.zip")
    del sys.modules[name]
    import builtins

    monkeypatch.setattr(builtins, "PLANTED_MODEL_IMPORTED", False, raising=False)
    with pytest.raises(ValueError, match=rf"names the module '{name}'.*--trust-module {name}"):
        load_model(tmp_path / "mine.zip")
    assert builtins.PLANTED_MODEL_IMPORTED is False  # type: ignore[attr-defined]
    accuracy = ["mahjong", "accuracy", str(tmp_path / "mine.zip"), "--dataset", str(selfplay_path), "--no-progress"]
    assert main(accuracy) == 2 and "--trust-module" in _errors(capsys)[0]
    assert main([*accuracy, "--max-records", "8", "--trust-module", name]) == 0
    assert builtins.PLANTED_MODEL_IMPORTED is True  # type: ignore[attr-defined]
    assert type(load_model(tmp_path / "mine.zip", trusted_modules=[name])).__name__ == "MyDQN"
