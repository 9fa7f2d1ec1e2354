"""Offline runs continue from their checkpoint as if never interrupted (``resume_offline``, ``mahjong train --resume``)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import torch as th

from sb3_vlog.commands import main
from sb3_vlog.offline import load_model, resume_offline, run_offline
from sb3_vlog.offline.trainer import OfflineTrainer

STEPS = 12


class Interrupted(Exception):
    """Stands in for a kill of the process."""


def _train(path: Path, out: Path, algo: str, objective: str, small: dict, **kwargs: Any) -> Any:
    return run_offline(
        path,
        algo,
        objective,
        steps=STEPS,
        out_dir=out,
        hyperparams=small,
        seed=3,
        log_interval=2,
        eval_freq=4,
        eval_max_records=64,
        checkpoint_freq=4,
        progress_bar=False,
        **kwargs,
    )


def _interrupt_after(monkeypatch: pytest.MonkeyPatch, steps: int) -> None:
    original = OfflineTrainer.gradient_step

    def step(self: OfflineTrainer, progress_remaining: float = 1.0) -> dict[str, th.Tensor]:
        if self.n_steps == steps:
            raise Interrupted
        return original(self, progress_remaining)

    monkeypatch.setattr(OfflineTrainer, "gradient_step", step)


def _parameters(path: Path) -> dict[str, th.Tensor]:
    model = load_model(path, device="cpu")
    out = {f"policy.{k}": v for k, v in model.policy.state_dict().items()}
    beta_coef = getattr(model, "beta_coef", None)
    if beta_coef is not None:
        out.update({f"beta_coef.{k}": v for k, v in beta_coef.state_dict().items()})
    return out


@pytest.mark.parametrize(("algo", "objective"), [("vlog", "cql"), ("baseline", "bc")])
def test_resumed_run_equals_one_run(
    algo: str, objective: str, selfplay_path: Path, small: dict, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    whole = _train(selfplay_path, tmp_path / "whole", algo, objective, small)
    with monkeypatch.context() as patch:
        _interrupt_after(patch, 10)  # killed two steps past the checkpoint at step 8
        with pytest.raises(Interrupted):
            _train(selfplay_path, tmp_path / "cut", algo, objective, small)
    cut = tmp_path / "cut"
    assert not (cut / "result.json").exists() and (cut / "checkpoint" / "state.pkl").is_file()
    resumed = resume_offline(cut, device="cpu", progress_bar=False)
    assert resumed.steps == whole.steps == STEPS
    for name in ("model.zip", "best_model.zip"):
        a, b = _parameters(tmp_path / "whole" / name), _parameters(cut / name)
        assert a.keys() == b.keys()
        for key in a:
            assert th.equal(a[key], b[key]), f"{name}: {key} differs after the resume"
    assert (cut / "evaluations.csv").read_text() == (tmp_path / "whole" / "evaluations.csv").read_text()
    same = json.dumps  # the reports hold nan (no records of a type), which json writes as NaN on both sides
    assert same(resumed.best, sort_keys=True) == same({**whole.best, "path": str(cut / "best_model.zip")}, sort_keys=True)
    assert same(resumed.accuracy, sort_keys=True) == same(whole.accuracy, sort_keys=True)
    assert resumed.evaluations == whole.evaluations
    assert resumed.final_stats == pytest.approx(whole.final_stats)


def test_resume_puts_back_the_best_model_of_the_checkpoint(
    selfplay_path: Path, small: dict, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A best model written after the checkpoint (which the resumed run will redo) is replaced by the checkpoint's."""
    out = tmp_path / "run"
    with monkeypatch.context() as patch:
        _interrupt_after(patch, 6)
        with pytest.raises(Interrupted):
            _train(selfplay_path, out, "vlog", "bc", small)
    (out / "best_model.zip").write_bytes(b"written after the checkpoint")
    (out / "evaluations.csv").write_text("step\n4\n8\n")
    from sb3_vlog.offline.checkpoint import load_offline_checkpoint_state

    state = load_offline_checkpoint_state(out)
    assert state["step"] == 4 and state["requested_steps"] == STEPS
    trainer_curve = [point["step"] for point in state["curve"]]
    assert trainer_curve == [4]
    resume_offline(out, device="cpu", progress_bar=False)
    load_model(out / "best_model.zip", device="cpu")  # a model again, not the bytes above
    assert [int(line.split(",")[0]) for line in (out / "evaluations.csv").read_text().splitlines()[1:]] == [4, 8, 12]


def test_resume_refusals(selfplay_path: Path, small: dict, tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"config\.json"):
        resume_offline(tmp_path / "nothing")
    finished = tmp_path / "finished"
    _train(selfplay_path, finished, "baseline", "bc", small)
    with pytest.raises(FileExistsError, match="has finished"):
        resume_offline(finished)
    plain = tmp_path / "plain"
    run_offline(selfplay_path, "baseline", "bc", steps=2, out_dir=plain, hyperparams=small, progress_bar=False)
    (plain / "result.json").unlink()  # as if it had been killed: it has no checkpoint to go on from
    with pytest.raises(FileNotFoundError, match="--checkpoint-freq"):
        resume_offline(plain)


def test_cli_resume(
    selfplay_path: Path, small: dict, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "runs" / "vlog_bc"
    args = [
        "mahjong", "train", "--dataset", str(selfplay_path), "--algo", "vlog", "--objective", "bc",
        "--steps", "8", "--eval-freq", "4", "--eval-records", "64", "--checkpoint-freq", "4", "--no-progress",
        "--out", str(out), "--hp", "batch_size=32", "policy_kwargs.hidden_size=32",
    ]  # fmt: skip
    with monkeypatch.context() as patch:
        _interrupt_after(patch, 5)
        assert main(args) == 2  # the command reports the interruption in one line
    assert "Interrupted" in capsys.readouterr().err
    # a flag that would change the run is refused, naming it, and nothing starts
    assert main(["mahjong", "train", "--resume", str(tmp_path / "runs"), "--eval-freq", "2"]) == 2
    err = capsys.readouterr().err
    assert "--eval-freq: the run has 4, given 2" in err and err.count("\n") == 1
    assert not (out / "result.json").exists()
    assert main(["mahjong", "train", "--resume", str(tmp_path / "runs"), "--overwrite"]) == 2
    assert "--overwrite" in capsys.readouterr().err
    # the flags it keeps (equal to the run's), then on to the end
    assert main(["mahjong", "train", "--resume", str(tmp_path / "runs"), "--eval-freq", "4", "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert f"resuming {out}" in printed and "8 gradient steps" in printed
    assert json.loads((out / "result.json").read_text())["steps"] == 8
    assert main(["mahjong", "train", "--resume", str(tmp_path / "runs")]) == 2
    assert "already finished" in capsys.readouterr().err
    # without --resume the run-defining flags are needed
    assert main(["mahjong", "train", "--dataset", str(selfplay_path), "--algo", "vlog"]) == 2
    assert "--objective, --steps, --out are required" in capsys.readouterr().err


def test_train_again_does_more_steps(selfplay: Any, small: dict) -> None:
    """Outside a resume, each train(n) call is n more gradient steps of the same model, as before checkpoints."""
    from sb3_vlog.offline import make_offline_model

    model = make_offline_model("baseline", selfplay.observation_space, selfplay.action_space, small, seed=0, device="cpu")
    trainer = OfflineTrainer(model, selfplay, "bc", progress_bar=False, log_interval=1)
    assert trainer.train(3).steps == 3
    assert trainer.train(2).steps == 2 and model._n_updates == trainer.n_steps == 5
