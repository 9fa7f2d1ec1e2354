"""Offline training: every method with CQL and BC, target copies, progress, beta, run directory, OPD's teacher."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch as th

from sb3_vlog import OPDDQN, VLOGDQN, BaselineDQN, OracleDQN, SuphxDQN
from sb3_vlog.mahjong.dataset import MahjongDataset
from sb3_vlog.offline import OfflineTrainer, make_offline_model, offline_hyperparams, run_offline

CASES = [
    ("vlog", "cql", VLOGDQN),
    ("vlog", "bc", VLOGDQN),
    ("vlog-no-oracle", "cql", VLOGDQN),
    ("vlog-no-oracle", "bc", VLOGDQN),
    ("baseline", "cql", BaselineDQN),
    ("baseline", "bc", BaselineDQN),
    ("oracle", "cql", OracleDQN),
    ("oracle", "bc", OracleDQN),
    ("suphx", "cql", SuphxDQN),
    ("suphx", "bc", SuphxDQN),
]


def _params(model: th.nn.Module) -> th.Tensor:
    return th.cat([p.detach().reshape(-1).clone() for p in model.parameters()])


@pytest.mark.parametrize(("algo", "objective", "cls"), CASES)
def test_every_method_trains(algo: str, objective: str, cls: type, selfplay: MahjongDataset, small: dict) -> None:
    model = make_offline_model(algo, selfplay.observation_space, selfplay.action_space, small, seed=0, device="cpu")
    assert type(model) is cls and model.gamma == 1.0 and model.learning_rate == 1e-4
    before = _params(model.q_net)
    trainer = OfflineTrainer(model, selfplay, objective, progress_bar=False, log_interval=2)
    result = trainer.train(4)
    assert result.steps == 4 and model._n_updates == 4
    assert all(np.isfinite(v) for v in result.final_stats.values())
    assert not th.equal(before, _params(model.q_net))
    expected = {"cql": {"q_loss", "cql_term"}, "bc": {"bc_loss", "train_accuracy"}}[objective]
    assert expected <= set(result.final_stats)
    if cls is VLOGDQN:
        assert model.beta != pytest.approx(1e-5)  # beta stepped after each gradient step
        assert model.policy.posterior_input == ("executor" if algo == "vlog-no-oracle" else "oracle")


def test_target_copied_every_interval(selfplay: MahjongDataset, small: dict) -> None:
    model = make_offline_model("baseline", selfplay.observation_space, selfplay.action_space, small, seed=0, device="cpu")
    trainer = OfflineTrainer(model, selfplay, "cql", progress_bar=False)
    initial = _params(model.q_net_target)
    for step in range(1, 7):
        trainer.gradient_step()
        online, target = _params(model.q_net), _params(model.q_net_target)
        if step % 3 == 0:  # target_update_interval = 3 gradient steps
            assert th.equal(online, target)
        else:
            assert not th.equal(online, target)
    assert not th.equal(initial, _params(model.q_net_target))


def test_progress_drives_schedule_and_suphx_gates(selfplay: MahjongDataset, small: dict) -> None:
    hp = {**small, "learning_rate": lambda progress_remaining: 1e-3 * progress_remaining}
    model = make_offline_model("suphx", selfplay.observation_space, selfplay.action_space, hp, seed=0, device="cpu")
    trainer = OfflineTrainer(model, selfplay, "bc", progress_bar=False, log_interval=1)
    trainer.gradient_step(progress_remaining=0.5)
    assert model.policy.optimizer.param_groups[0]["lr"] == pytest.approx(5e-4)
    assert model.keep_probability == pytest.approx(1 - 0.5 / (2 / 3))
    trainer.train(3)  # progress 0, 1/3, 2/3 done: the keep probability falls to 0 by 2/3 of the run
    assert model._current_progress_remaining == 0.0 and model.keep_probability == 0.0
    assert model.last_train_stats["oracle_keep_probability"] == pytest.approx(0.0)  # the last step: progress 2/3


def test_opd_needs_a_teacher(selfplay: MahjongDataset, small: dict, tmp_path: Path) -> None:
    spaces = (selfplay.observation_space, selfplay.action_space)
    with pytest.raises(ValueError, match="--teacher PATH"):
        make_offline_model("opd", *spaces, small, device="cpu")
    with pytest.raises(ValueError, match="only used by the opd"):
        make_offline_model("baseline", *spaces, small, teacher="x.zip", device="cpu")
    teacher = make_offline_model("oracle", *spaces, small, seed=0, device="cpu")
    OfflineTrainer(teacher, selfplay, "cql", progress_bar=False).train(2)
    teacher.save(tmp_path / "teacher.zip")
    student = make_offline_model("opd", *spaces, small, teacher=tmp_path / "teacher.zip", seed=0, device="cpu")
    assert isinstance(student, OPDDQN) and student.mu == 0.01  # the paper's Mahjong mu
    result = OfflineTrainer(student, selfplay, "cql", progress_bar=False, log_interval=2).train(2)
    assert result.final_stats["distill_loss"] > 0
    with pytest.raises(ValueError, match="not defined for the OPD-style"):
        OfflineTrainer(student, selfplay, "bc", progress_bar=False)
    with pytest.raises(ValueError, match="OracleDQN"):
        make_offline_model("opd", *spaces, small, teacher=student, device="cpu")


def test_defaults_and_errors(selfplay: MahjongDataset, small: dict) -> None:
    hp = offline_hyperparams("vlog")
    assert (hp["gamma"], hp["batch_size"], hp["learning_rate"], hp["target_update_interval"]) == (1.0, 1024, 1e-4, 1000)
    assert (
        hp["policy_kwargs"]["hidden_size"] == 1024 and hp["policy_kwargs"]["features_extractor_class"].__name__ == "MahjongCNN"
    )
    assert offline_hyperparams("vlog-no-oracle", {"policy_kwargs": {"hidden_size": 8}})["policy_kwargs"] == {
        **hp["policy_kwargs"],
        "hidden_size": 8,
        "posterior_input": "executor",
    }
    spaces = (selfplay.observation_space, selfplay.action_space)
    with pytest.raises(ValueError, match="unknown method"):
        make_offline_model("dqn", *spaces)
    with pytest.raises(ValueError, match="bad hyperparameter"):
        make_offline_model("baseline", *spaces, {"not_a_parameter": 1})
    model = make_offline_model("baseline", *spaces, small, device="cpu")
    with pytest.raises(ValueError, match="n_steps"):
        OfflineTrainer(model, selfplay, progress_bar=False).train(0)


def test_run_directory(selfplay_path: Path, tmp_path: Path, small: dict) -> None:
    out = tmp_path / "run"
    hp = {**small, "cql_alpha": 0.5, "cql_logsumexp_over": "legal"}
    result = run_offline(
        selfplay_path,
        "vlog",
        "cql",
        steps=6,
        out_dir=out,
        hyperparams=hp,
        log_interval=2,
        eval_freq=3,
        checkpoint_freq=3,
        progress_bar=False,
        device="cpu",
    )
    config = json.loads((out / "config.json").read_text())
    assert config["algo_class"] == "sb3_vlog.vlog.vlog:VLOGDQN" and config["cql_alpha"] == 0.5
    assert config["cql_logsumexp_over"] == "legal" and config["hyperparams"]["gamma"] == 1.0
    assert (out / "model.zip").is_file() and sorted(p.name for p in (out / "checkpoints").iterdir()) == [
        "model_3_steps.zip",
        "model_6_steps.zip",
    ]
    tb = list((out / "tb").glob("vlog_cql_1/events.out.tfevents.*"))
    assert tb, "no TensorBoard events written"
    csv_text = (out / "tb" / "vlog_cql_1" / "progress.csv").read_text()
    assert "train/cql_term" in csv_text and "eval/accuracy" in csv_text
    summary = json.loads((out / "result.json").read_text())
    assert summary["accuracy"]["records"] == MahjongDataset(selfplay_path).n_records("validation")
    assert [step for step, _ in result.evaluations] == [3, 6]
    with pytest.raises(ValueError, match="'cql' objective"):
        run_offline(selfplay_path, "vlog", "bc", steps=1, hyperparams={"cql_alpha": 1.0}, progress_bar=False)


def test_real_tenhou_logs(tenhou_path: Path, small: dict) -> None:
    ds = MahjongDataset(tenhou_path, device="cpu", reward_scale=1e-3, seed=0)
    for algo, objective in (("vlog", "cql"), ("baseline", "bc")):
        model = make_offline_model(algo, ds.observation_space, ds.action_space, small, seed=0, device="cpu")
        result = OfflineTrainer(model, ds, objective, progress_bar=False, log_interval=3).train(3)
        assert all(np.isfinite(v) for v in result.final_stats.values())
