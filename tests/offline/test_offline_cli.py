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


def test_train_curve_best_model_and_early_stop_flags(
    selfplay_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    args = ["mahjong", "train", "--dataset", str(selfplay_path), "--algo", "baseline", "--objective", "cql", "--steps", "10"]
    args += ["--out", str(out), "--hp", *SMALL_HP, "--no-progress", "--eval-freq", "2", "--eval-records", "0"]
    # an accuracy cannot improve by 2: the first evaluation stays the best, patience 1 stops at the second
    args += ["--best-metric", "accuracy", "--early-stop-patience", "1", "--early-stop-min-delta", "2"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "stopped early after 4 of 10 gradient steps" in text
    assert "best model by validation accuracy" in text and "at gradient step 2" in text
    for name in ("model.zip", "best_model.zip", "evaluations.csv", "evaluations.png", "result.json"):
        assert (out / name).is_file(), name
    config = json.loads((out / "config.json").read_text())
    assert config["best_metric"] == "accuracy" and config["early_stop_patience"] == 1 and config["eval_max_records"] is None
    base = ["mahjong", "train", "--dataset", str(selfplay_path), "--algo", "baseline", "--objective", "bc", "--steps", "2"]
    assert main([*base, "--out", str(tmp_path / "r2"), "--early-stop-patience", "3", "--no-progress"]) == 2
    assert "early stopping needs periodic evaluations" in capsys.readouterr().err
    assert not (tmp_path / "r2").exists()  # refused before any work
