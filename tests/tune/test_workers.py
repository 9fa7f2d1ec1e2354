"""Several worker processes on one study; a worker killed mid-trial; the command run again to finish the study."""

from __future__ import annotations

import signal
import time
from collections import Counter
from pathlib import Path

import optuna
import pytest
from optuna.trial import TrialState

from sb3_vlog.tune.storage import make_storage
from sb3_vlog.tune.study import FAIL_REASON_ATTR, PLAN_KEY_ATTR

from .conftest import beta_cli, spawn, storage_url

GRID = ["--betas", "1e-3", "1e-1", "10", "--target-kls", "50"]
KEYS = {"target_kl=50", "beta=0.001", "beta=0.1", "beta=10"}


def load(url: str, name: str) -> optuna.Study:
    return optuna.load_study(study_name=name, storage=make_storage(url, None, None))


def wait_all(procs: list, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    for proc in procs:
        proc.wait(timeout=max(1.0, deadline - time.monotonic()))


@pytest.mark.parametrize("kind", ["sqlite", "postgres"])
def test_two_workers_share_the_grid_and_run_each_point_once(kind: str, tmp_path: Path, study_name: str) -> None:
    url = storage_url(kind, tmp_path)
    args = beta_cli(url, study_name, *GRID)
    procs = [spawn(args, tmp_path / f"worker{i}.log") for i in range(2)]
    wait_all(procs, timeout=240)
    logs = [(tmp_path / f"worker{i}.log").read_text() for i in range(2)]
    assert [p.returncode for p in procs] == [0, 0], logs
    study = load(url, study_name)
    trials = study.get_trials()
    keys = Counter(t.user_attrs.get(PLAN_KEY_ATTR) for t in trials)
    # every grid point exactly once, no trial outside the grid, all complete
    assert keys == Counter(KEYS), keys
    assert all(t.state == TrialState.COMPLETE for t in trials), [(t.number, t.state, t.user_attrs) for t in trials]
    assert all(0.0 <= t.value <= 1.0 for t in trials)
    # both workers took part, and each stopped because the plan was done
    assert len({t.user_attrs["worker"] for t in trials}) == 2, [t.user_attrs["worker"] for t in trials]
    assert all("the plan is done" in log for log in logs), logs
    if kind == "sqlite":
        # the study opens with Optuna's own loader and in optuna-dashboard (its WSGI app, no server)
        assert len(optuna.load_study(study_name=study_name, storage=url).trials) == 4
        dashboard = pytest.importorskip("optuna_dashboard")
        app = dashboard.wsgi(url)
        status: list[str] = []
        body = b"".join(
            app(
                {"REQUEST_METHOD": "GET", "PATH_INFO": "/api/studies", "QUERY_STRING": "", "wsgi.input": None},
                lambda s, h, *_: status.append(s),
            )
        )
        assert status[0].startswith("200") and study_name.encode() in body


@pytest.mark.parametrize("kind", ["sqlite", "journal", "postgres"])
def test_killed_worker_loses_only_its_trial_and_a_rerun_finishes_the_study(kind: str, tmp_path: Path, study_name: str) -> None:
    url = storage_url(kind, tmp_path)
    args = beta_cli(url, study_name, "--betas", "1e-2", "--target-kls", "50", heartbeat=1, grace=2)
    first = spawn(args, tmp_path / "first.log")
    # kill the worker as soon as it runs a trial
    deadline = time.monotonic() + 120
    killed_key = None
    while killed_key is None:
        assert first.poll() is None, (tmp_path / "first.log").read_text()
        assert time.monotonic() < deadline, "the worker never started a trial"
        try:
            running = load(url, study_name).get_trials(states=(TrialState.RUNNING,))
        except KeyError:  # the study is not created yet
            running = []
        if running:
            killed_key = running[0].user_attrs[PLAN_KEY_ATTR]
            killed_number = running[0].number
            first.send_signal(signal.SIGKILL)
        else:
            time.sleep(0.05)
    first.wait(timeout=30)

    second = spawn(args, tmp_path / "second.log")
    wait_all([second], timeout=240)
    log = (tmp_path / "second.log").read_text()
    assert second.returncode == 0, log
    trials = load(url, study_name).get_trials()
    by_key: dict[str, list] = {}
    for t in trials:
        by_key.setdefault(t.user_attrs[PLAN_KEY_ATTR], []).append(t)
    assert set(by_key) == {"target_kl=50", "beta=0.01"}
    # the killed trial is FAIL (no error of its own), its retry completed; no grid point completed twice
    killed = next(t for t in trials if t.number == killed_number)
    assert killed.state == TrialState.FAIL and FAIL_REASON_ATTR not in killed.user_attrs
    retry = [t for t in by_key[killed_key] if t.number != killed_number]
    assert len(retry) == 1 and retry[0].state == TrialState.COMPLETE
    assert retry[0].system_attrs.get("failed_trial") == killed_number
    for key, group in by_key.items():
        assert sum(t.state == TrialState.COMPLETE for t in group) == 1, key
    assert len(trials) == 3
    assert f"queued again the trials of dead workers: [{killed_number}]" in log, log


def test_n_trials_is_a_budget_across_workers_a_running_trial_counts() -> None:
    from sb3_vlog.tune.workers import count_finished, run_sampled_trials

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study()
    calls: list[int] = []

    def objective(trial: optuna.Trial) -> float:
        calls.append(trial.number)
        return trial.suggest_float("x", 0.0, 1.0)

    study.tell(study.ask(), 0.5)  # one trial finished
    other = study.ask()  # another worker runs the second
    report = run_sampled_trials(study, objective, n_trials=2)
    assert calls == [] and report.ran == 0
    assert "finished or running on other workers" in report.note
    study.tell(other, 0.2)
    assert count_finished(study) == 2  # the budget, not 3: the trial given back unrun does not count
    # with room left, the worker runs exactly what is missing
    assert run_sampled_trials(study, objective, n_trials=4).ran == 2 and count_finished(study) == 4
