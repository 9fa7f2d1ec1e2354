"""Validation loss and curves, the best model, early stopping: what the trainer writes and what it leaves unchanged."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch as th

from sb3_vlog.mahjong.dataset import MahjongDataset
from sb3_vlog.offline import OfflineTrainer, load_model, make_offline_model, run_offline
from sb3_vlog.offline.curves import group_curve, plot_curves, read_curve
from sb3_vlog.offline.objectives import make_objective
from sb3_vlog.offline.selection import ModelSelection, make_selection
from sb3_vlog.offline.validation import validation_loss


def _params(model: th.nn.Module) -> th.Tensor:
    return th.cat([p.detach().reshape(-1).clone() for p in model.parameters()])


def test_evaluations_do_not_change_the_training(selfplay_path: Path, small: dict) -> None:
    # VLOG draws posterior samples in the validation loss; they come from a fork of torch's generator
    finals = []
    for eval_freq in (0, 2):
        ds = MahjongDataset(selfplay_path, device="cpu", reward_scale=1e-3, seed=0)
        model = make_offline_model("vlog", ds.observation_space, ds.action_space, small, seed=0, device="cpu")
        trainer = OfflineTrainer(model, ds, "cql", eval_freq=eval_freq, progress_bar=False, log_interval=2)
        trainer.train(6)
        assert len(trainer.curve) == (3 if eval_freq else 0)
        finals.append(_params(model.q_net))
    assert th.equal(finals[0], finals[1])


def test_validation_loss_is_the_objective_on_every_validation_record(selfplay: MahjongDataset, small: dict) -> None:
    model = make_offline_model("baseline", selfplay.observation_space, selfplay.action_space, small, seed=0, device="cpu")
    objective = make_objective("cql")
    with th.no_grad():
        whole = objective(model, selfplay.get(np.asarray(selfplay.split_indices["validation"])))  # one batch, by hand
    for batch_size in (7, 4096):  # record-weighted means: the batch size does not matter
        report = validation_loss(model, objective, selfplay, batch_size=batch_size)
        assert report.records == selfplay.n_records("validation")
        assert report.loss == pytest.approx(float(whole.loss), rel=1e-5)
        assert report.terms["cql_term"] == pytest.approx(float(whole.logs["cql_term"]), rel=1e-5)
    first = validation_loss(model, objective, selfplay, batch_size=7, max_records=10)
    assert first.records == 10
    rows = np.asarray(selfplay.split_indices["validation"])[:10]
    with th.no_grad():
        assert first.loss == pytest.approx(float(objective(model, selfplay.get(rows)).loss), rel=1e-5)
    bc = validation_loss(model, make_objective("bc"), selfplay)
    assert set(bc.terms) == {"bc_loss", "train_accuracy"} and bc.loss == pytest.approx(bc.terms["bc_loss"])


def test_curve_best_model_and_early_stopping(selfplay_path: Path, tmp_path: Path, small: dict) -> None:
    out = tmp_path / "run"
    # no evaluation can beat the first by 1e9: patience 2 stops at the third evaluation (step 6 of 20)
    result = run_offline(
        selfplay_path,
        "vlog",
        "bc",
        steps=20,
        out_dir=out,
        hyperparams=small,
        eval_freq=2,
        eval_max_records=None,
        best_metric="loss",
        early_stop_patience=2,
        early_stop_min_delta=1e9,
        checkpoint_freq=2,
        progress_bar=False,
        device="cpu",
    )
    assert result.stopped_early and result.steps == 6 and result.requested_steps == 20
    assert [step for step, _ in result.evaluations] == [2, 4, 6]
    n_val = MahjongDataset(selfplay_path).n_records("validation")
    curve = read_curve(out / "evaluations.csv")
    assert curve["step"].tolist() == [2, 4, 6] and (curve["records"] == n_val).all()
    for column in ("loss", "loss_bc_loss", "loss_kl", "accuracy", "accuracy_discard", "random_legal_accuracy"):
        assert column in curve and np.isfinite(curve[column]).all(), column
    assert (out / "evaluations.png").stat().st_size > 0
    summary = json.loads((out / "result.json").read_text())
    assert summary["stopped_early"] and summary["best"]["step"] == 2 and summary["best"]["metric"] == "loss"
    assert summary["best"]["value"] == pytest.approx(curve["loss"][0])
    assert summary["best"]["accuracy"]["records"] == n_val  # the best model, reloaded, on every validation record
    assert summary["best"]["accuracy"]["correct"] == round(curve["accuracy"][0] * n_val)
    # best_model.zip is the model of step 2, the final model.zip that of step 6
    best = load_model(out / "best_model.zip", device="cpu")
    assert th.equal(_params(best.q_net), _params(load_model(out / "checkpoints" / "model_2_steps.zip", device="cpu").q_net))
    assert best._n_updates == 2 and load_model(out / "model.zip", device="cpu")._n_updates == 6
    progress = list(csv.DictReader((out / "tb" / "vlog_bc_1" / "progress.csv").read_text().splitlines()))
    assert any(row.get("eval/loss") for row in progress) and any(row.get("eval/best_loss") for row in progress)
    # overwriting removes the previous run's best model and curve too
    run_offline(selfplay_path, "vlog", "bc", steps=1, out_dir=out, hyperparams=small, progress_bar=False, device="cpu",
                overwrite=True, best_metric=None)  # fmt: skip
    assert not (out / "best_model.zip").exists() and read_curve(out / "evaluations.csv")["step"].tolist() == [1]


def test_without_early_stopping_the_last_step_is_evaluated_and_kept_when_best(selfplay: MahjongDataset, small: dict) -> None:
    model = make_offline_model("baseline", selfplay.observation_space, selfplay.action_space, small, seed=0, device="cpu")
    trainer = OfflineTrainer(model, selfplay, "bc", eval_freq=3, best_metric="accuracy", progress_bar=False)
    result = trainer.train(7)  # evaluations at 3, 6 and the last step, 7
    assert [p.step for p in trainer.curve] == [3, 6, 7] and not result.stopped_early and result.steps == 7
    accuracies = [p.accuracy for p in trainer.curve]
    assert result.best is not None and result.best["path"] is None  # nothing written without out_dir
    assert result.best["value"] == max(accuracies) and result.best["step"] == [3, 6, 7][accuracies.index(max(accuracies))]


def test_selection_rules_and_errors() -> None:
    acc = ModelSelection("accuracy", patience=2, min_delta=0.01)
    assert [acc.update(s, v) for s, v in enumerate([0.5, 0.505, 0.52, math.nan, 0.3])] == [True, False, True, False, False]
    assert acc.best_step == 2 and acc.best_value == 0.52 and acc.should_stop
    loss = ModelSelection("loss")
    assert [loss.update(s, v) for s, v in enumerate([3.0, 2.0, 2.5, 1.0])] == [True, True, False, True]
    assert loss.best_step == 3 and not loss.should_stop  # patience 0 never stops
    with pytest.raises(ValueError, match="must be one of"):
        ModelSelection("reward")
    with pytest.raises(ValueError, match="patience"):
        ModelSelection("loss", patience=-1)
    with pytest.raises(ValueError, match="early stopping needs periodic evaluations"):
        make_selection("accuracy", eval_freq=0, patience=3)
    with pytest.raises(ValueError, match="early stopping needs periodic evaluations"):
        make_selection(None, eval_freq=10, patience=3)
    assert make_selection(None, eval_freq=0) is None


def test_group_curves_of_runs_of_different_lengths(tmp_path: Path) -> None:
    runs = []
    for i, losses in enumerate(([3.0, 2.0, 1.0], [5.0, 4.0])):  # the second run stopped early
        path = tmp_path / f"run{i}.csv"
        path.write_text("step,records,loss,accuracy\n" + "".join(f"{10 * (j + 1)},5,{v},0.5\n" for j, v in enumerate(losses)))
        runs.append(path)
    steps, mean, sem, count = group_curve([read_curve(p) for p in runs], "loss")
    assert steps.tolist() == [10, 20, 30] and count.tolist() == [2, 2, 1]
    np.testing.assert_allclose(mean, [4.0, 3.0, 1.0])
    np.testing.assert_allclose(sem, [1.0, 1.0, 0.0])
    figure = plot_curves({"a": runs}, tmp_path / "fig.png", best_steps={"a": [20]})
    assert figure.stat().st_size > 0
    with pytest.raises(ValueError, match="no curve has the column"):
        plot_curves({"a": runs}, tmp_path / "fig.png", metrics=["accuracy_riichi"])
