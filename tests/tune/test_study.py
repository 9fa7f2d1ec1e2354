"""Beta studies in one process: planning, failing trials, joining, the plot and the summaries; a small search."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import optuna
import pytest
from optuna.trial import TrialState

from sb3_vlog.commands import main
from sb3_vlog.tune.plotting import beta_study_points, format_points, plot_beta_study
from sb3_vlog.tune.storage import make_storage
from sb3_vlog.tune.study import (
    FAIL_REASON_ATTR,
    PLAN_KEY_ATTR,
    BetaStudyConfig,
    SearchConfig,
    open_study,
    plan_status,
    requeue_failed,
)

from .conftest import TINY_EVAL, TINY_HP, TINY_STEPS, beta_cli, storage_url


def test_plan_queue_order_keys_and_validation() -> None:
    config = BetaStudyConfig(env_id="sb3_vlog/OracleHintBandit-v0", steps=100, seeds=[0], betas=[1.0, 1e-4], target_kls=[50.0])
    plan = config.plan()
    assert [s["key"] for s in plan] == ["target_kl=50", "beta=0.0001", "beta=1"]
    assert plan[1] == {"key": "beta=0.0001", "mode": "fixed", "beta": 1e-4}
    config.validate()
    bad = [
        (dict(betas=[0.0]), "--betas must be finite and > 0"),
        (dict(target_kls=[-1.0]), "--target-kls must be finite and > 0"),
        (dict(betas=[1e-3, 1.0000001e-3]), "grid points repeat"),
        (dict(betas=[], target_kls=[]), "nothing to run"),
        (dict(algo="baseline"), "needs a VLOG method"),
        (dict(hyperparams=["target_kl=5"]), "use --target-kls"),
        (dict(seeds=[]), "at least one seed"),
        (dict(eval_freq=1000), "--eval-freq must be in"),
        (dict(hyperparams=["learning_starts"]), "expected key=value"),
    ]
    for change, message in bad:
        kwargs = dict(env_id="sb3_vlog/OracleHintBandit-v0", steps=100, seeds=[0]) | change
        with pytest.raises(ValueError, match=message):
            BetaStudyConfig(**kwargs).validate()  # type: ignore[arg-type]
    assert BetaStudyConfig.from_dict(config.to_dict()) == config


@pytest.mark.parametrize("kind", ["sqlite", "postgres"])
def test_failing_trials_are_recorded_and_the_study_goes_on(kind: str, tmp_path: Path, study_name: str, capsys) -> None:
    url = storage_url(kind, tmp_path)
    # beta 1e300 overflows to inf in float32: the loss is NaN, training stops with a FloatingPointError
    args = beta_cli(url, study_name, "--betas", "1e300", "0.01", "--target-kls")
    assert main(args) == 1  # a trial failed: the worker goes on, then exits non-zero
    captured = capsys.readouterr()
    out = captured.out
    assert "1 of the 2 trial(s) this worker ran FAILED" in captured.err and "beta=1e+300" in captured.err
    study = optuna.load_study(study_name=study_name, storage=make_storage(url, None, None))
    trials = {t.user_attrs[PLAN_KEY_ATTR]: t for t in study.trials}
    assert [t.user_attrs[PLAN_KEY_ATTR] for t in sorted(study.trials, key=lambda t: t.number)] == ["beta=0.01", "beta=1e+300"]
    reason = trials["beta=1e+300"].user_attrs[FAIL_REASON_ATTR]
    assert trials["beta=1e+300"].state == TrialState.FAIL
    assert "FloatingPointError" in reason and "non-finite" in reason and "gradient step" in reason
    done = trials["beta=0.01"]
    assert done.state == TrialState.COMPLETE
    assert done.value == pytest.approx(done.user_attrs["final_return"])
    assert done.user_attrs["final_beta"] == pytest.approx(0.01, rel=1e-6)  # fixed: it did not move
    assert done.user_attrs["auc_return"] == pytest.approx(np.mean(done.user_attrs["curve_mean_returns"]))
    assert done.params == {"mode": "fixed", "beta": 0.01}
    assert "1 COMPLETE, 1 FAIL" in out
    config = BetaStudyConfig.from_dict(study.user_attrs["sb3_vlog"]["config"])
    assert plan_status(study, config) == {"beta=0.01": "COMPLETE", "beta=1e+300": "FAIL"}

    # the summary table and the figure show the completed point and mark the failed one
    points = {p.key: p for p in beta_study_points(study)}
    assert points["beta=0.01"].final_returns == done.user_attrs["final_returns"]
    assert points["beta=1e+300"].state == "FAIL" and "FloatingPointError" in points["beta=1e+300"].reason
    table = format_points(list(points.values()))
    assert table.count("FAIL") == 1 and "beta=0.01" in table
    png = plot_beta_study(study, tmp_path / "fig.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000

    # --retry-failed queues the failed grid points again (and only those)
    assert requeue_failed(study, config) == ["beta=1e+300"]
    waiting = study.get_trials(states=(TrialState.WAITING,))
    assert [t.user_attrs[PLAN_KEY_ATTR] for t in waiting] == ["beta=1e+300"]


def test_joining_uses_the_stored_config_and_refuses_a_different_one(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 's.db'}"
    storage = make_storage(url, None, None)
    config = BetaStudyConfig(env_id="sb3_vlog/OracleHintBandit-v0", steps=100, seeds=[0, 1], betas=[1e-2], target_kls=[])
    study, stored, created = open_study(storage, "s", config, "beta")
    assert created and stored == config
    assert [t.state for t in study.trials] == [TrialState.WAITING]
    # a second worker with no settings joins with the stored ones; the plan is not queued twice
    study2, stored2, created2 = open_study(storage, "s", None, "beta")
    assert not created2 and stored2 == config and len(study2.trials) == 1
    other = BetaStudyConfig(env_id="sb3_vlog/OracleHintBandit-v0", steps=200, seeds=[0, 1], betas=[1e-2], target_kls=[])
    with pytest.raises(ValueError, match=r"steps: study has 100, given 200"):
        open_study(storage, "s", other, "beta")
    with pytest.raises(ValueError, match="is a beta study"):
        open_study(storage, "s", None, "search")
    with pytest.raises(ValueError, match="does not exist"):
        open_study(storage, "nope", None, "beta")


def test_cli_reports_bad_input_in_one_line(tmp_path: Path, capsys) -> None:
    url = f"sqlite:///{tmp_path / 's.db'}"
    assert main(["study", "beta", "--env", "sb3_vlog/OracleHintBandit-v0", "--storage", url, "--study-name", "x"]) == 2
    assert "needs both --env and --steps" in capsys.readouterr().err
    assert main(["study", "beta", "--storage", url, "--study-name", "x"]) == 2
    assert "does not exist" in capsys.readouterr().err
    args = ["study", "beta", "--env", "sb3_vlog/OracleHintBandit-v0", "--steps", "10", "--betas", "abc"]
    assert main([*args, "--storage", url, "--study-name", "x"]) == 2
    assert "'abc' is not a number" in capsys.readouterr().err
    search = ["study", "search", "--env", "sb3_vlog/OracleHintBandit-v0", "--steps", "10", "--algo", "opd"]
    assert main([*search, "--storage", url, "--study-name", "y"]) == 2
    assert "pass --teacher PATH" in capsys.readouterr().err
    assert main(["study", "plot", "--storage", "studies.txt", "--study-name", "x"]) == 2
    assert "neither a URL nor a known file" in capsys.readouterr().err


def test_search_runs_its_budget_and_records_what_it_sampled(tmp_path: Path, capsys) -> None:
    url = f"journal:///{tmp_path / 'search.log'}"
    args = ["study", "search", "--env", "sb3_vlog/OracleHintBandit-v0", "--algo", "vlog", "--steps", str(TINY_STEPS)]
    args += ["--n-trials", "2", "--sampler", "random", "--sampler-seed", "0", *TINY_EVAL, "--hp", *TINY_HP]
    args += ["--storage", url, "--study-name", "search", "--heartbeat-interval", "1", "--grace-period", "3"]
    assert main(args) == 0
    out = capsys.readouterr().out
    study = optuna.load_study(study_name="search", storage=make_storage(url, None, None))
    assert [t.state for t in study.trials] == [TrialState.COMPLETE, TrialState.COMPLETE]
    for trial in study.trials:
        assert {"learning_rate", "batch_size", "target_kl", "beta_init", "hidden_size"} <= set(trial.params)
        used = trial.user_attrs["hyperparams"]
        # --hp wins over the sampler, and the overridden names are recorded
        assert used["batch_size"] == 16 and used["policy_kwargs"]["hidden_size"] == 16
        assert used["target_kl"] == pytest.approx(trial.params["target_kl"])
        assert set(trial.user_attrs["overridden_by_hp"]) == {
            "batch_size",
            "learning_rate",
            "policy_kwargs.hidden_size",
            "train_freq",
        }
        assert len(trial.intermediate_values) == 2  # one report per evaluation
    assert "the study has its 2 trials" in out
    # a second run finds the budget spent and runs nothing
    assert main(["study", "search", "--storage", url, "--study-name", "search"]) == 0
    assert "ran no trial; the study has its 2 trials" in capsys.readouterr().out
    assert isinstance(SearchConfig.from_dict(study.user_attrs["sb3_vlog"]["config"]), SearchConfig)
