"""``sb3-vlog mahjong train`` and ``sb3-vlog mahjong accuracy``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sb3_vlog.commands import main

SMALL_HP = ["batch_size=16", "policy_kwargs.hidden_size=16", "target_update_interval=2"]


def test_train_and_accuracy_commands(selfplay_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    args = ["mahjong", "train", "--dataset", str(selfplay_path), "--algo", "baseline", "--objective", "bc", "--steps", "4"]
    args += ["--out", str(out), "--hp", *SMALL_HP, "bc_logits_over=all", "--no-progress", "--log-interval", "2"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "held-out (validation)" in text and "overall" in text and "random legal" in text
    config = json.loads((out / "config.json").read_text())
    assert config["objective"] == "bc" and config["bc_logits_over"] == "all" and config["hyperparams"]["batch_size"] == 16
    acc_json = tmp_path / "acc.json"
    assert (
        main(
            [
                "mahjong",
                "accuracy",
                str(out / "model.zip"),
                "--dataset",
                str(selfplay_path),
                "--json",
                str(acc_json),
                "--no-progress",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "BaselineDQN" in text and "discard" in text and "overall" in text
    report = json.loads(acc_json.read_text())
    result = json.loads((out / "result.json").read_text())
    assert report["correct"] == result["accuracy"]["correct"] and report["records"] == result["accuracy"]["records"]


def test_command_errors(selfplay_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    base = ["mahjong", "train", "--dataset", str(selfplay_path), "--steps", "1", "--out", str(tmp_path / "r"), "--no-progress"]
    assert main([*base, "--algo", "opd", "--objective", "cql"]) == 2
    assert "--teacher PATH" in capsys.readouterr().err
    assert main([*base, "--algo", "vlog", "--objective", "bc", "--hp", "cql_alpha=1"]) == 2
    assert "'cql' objective" in capsys.readouterr().err
    no_dataset = ["mahjong", "train", "--dataset", str(tmp_path / "nothing"), "--steps", "1", "--out", str(tmp_path / "r")]
    assert main([*no_dataset, "--algo", "vlog", "--objective", "bc", "--no-progress"]) == 2
    assert "not a Mahjong dataset" in capsys.readouterr().err
    assert main(["mahjong", "accuracy", str(tmp_path / "none.zip"), "--dataset", str(selfplay_path)]) == 2
    assert "no saved model" in capsys.readouterr().err
