"""Storage URLs, the journal heartbeat and lock, and how dead workers' trials are found."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import optuna
import pytest
from optuna.trial import TrialState

from sb3_vlog.tune import storage as st


def test_storage_strings() -> None:
    assert st.normalize_storage_url(None) == st.DEFAULT_STORAGE == "sqlite:///sb3_vlog_studies.db"
    assert st.normalize_storage_url("runs/a.db") == "sqlite:///runs/a.db"
    assert st.normalize_storage_url("runs/a.log") == "journal:///runs/a.log"
    assert st.normalize_storage_url("postgresql://u:p@h:5432/d") == "postgresql://u:p@h:5432/d"
    assert st.journal_path("journal:///rel/a.log") == "rel/a.log"
    assert st.journal_path("journal:////abs/a.log") == "/abs/a.log"
    assert st.journal_path("sqlite:///a.db") is None
    with pytest.raises(ValueError, match="neither a URL nor a known file"):
        st.normalize_storage_url("studies.txt")
    with pytest.raises(ValueError, match="names no file"):
        st.journal_path("journal:///")
    assert st.redact("postgresql://user:secret@host:5432/db") == "postgresql://user:***@host:5432/db"
    assert st.postgres_driver_url("postgresql://u:p@h/d") in ("postgresql+psycopg2://u:p@h/d", "postgresql+psycopg://u:p@h/d")
    assert st.postgres_driver_url("postgresql+psycopg2://u:p@h/d") == "postgresql+psycopg2://u:p@h/d"
    with pytest.raises(ValueError, match="must exceed heartbeat_interval"):
        st.make_storage("sqlite:///:memory:", heartbeat_interval=5, grace_period=5)


@pytest.mark.filterwarnings("ignore:Heartbeat of storage")
def test_journal_heartbeat_fails_and_requeues_a_silent_trial(tmp_path: Path) -> None:
    storage = st.make_storage(f"journal:///{tmp_path / 'j.log'}", heartbeat_interval=1, grace_period=2)
    assert isinstance(storage, st.HeartbeatJournalStorage) and st.heartbeat_enabled(storage)
    study = optuna.create_study(storage=storage, study_name="j")
    study.enqueue_trial({"x": 1.0}, user_attrs={"plan_key": "x=1"})
    silent, alive = study.ask(), study.ask()
    for trial in (silent, alive):
        trial.suggest_float("x", 0, 2)
        trial.set_user_attr(st.WORKER_ATTR, "test")
    storage.set_trial_system_attr(silent._trial_id, st.JOURNAL_HEARTBEAT_ATTR, time.time() - 10)
    storage.record_heartbeat(alive._trial_id)
    assert st.fail_stale_trials(study) == [silent.number]
    states = {t.number: t.state for t in study.trials}
    assert states[silent.number] == TrialState.FAIL and states[alive.number] == TrialState.RUNNING
    retry = study.trials[-1]
    assert retry.state == TrialState.WAITING and retry.params == {"x": 1.0}
    assert retry.user_attrs == {"plan_key": "x=1"}  # the lost run's worker is not copied
    assert retry.system_attrs["failed_trial"] == silent.number and retry.system_attrs["retry_history"] == [silent.number]
    assert st.JOURNAL_HEARTBEAT_ATTR not in retry.system_attrs  # nor its last heartbeat
    assert st.fail_stale_trials(study) == []  # nothing stale is left


def test_a_trial_whose_worker_died_before_its_first_heartbeat_is_failed_after_the_grace_period(tmp_path: Path) -> None:
    storage = st.make_storage(f"sqlite:///{tmp_path / 's.db'}", heartbeat_interval=1, grace_period=2)
    study = optuna.create_study(storage=storage, study_name="s")
    study.enqueue_trial({})
    trial_id = study.get_trials(states=(TrialState.WAITING,))[0]._trial_id
    assert study._storage.set_trial_state_values(trial_id, state=TrialState.RUNNING)  # claimed, then the worker died
    assert st.fail_stale_trials(study) == []  # first sight: it may just be starting
    time.sleep(2.2)
    assert st.fail_stale_trials(study) == [0]
    assert [t.state for t in study.trials] == [TrialState.FAIL, TrialState.WAITING]


def test_the_journal_lock_is_released_when_its_holder_is_killed(tmp_path: Path) -> None:
    pytest.importorskip("fcntl")
    path = str(tmp_path / "j.log")
    code = (
        "import sys, time\n"
        "from sb3_vlog.tune.storage import FlockJournalLock\n"
        "FlockJournalLock(sys.argv[1]).acquire()\n"
        "print('locked', flush=True)\n"
        "time.sleep(120)\n"
    )
    holder = subprocess.Popen([sys.executable, "-c", code, path], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        lock = st.FlockJournalLock(path)
        import fcntl
        import os

        fd = os.open(lock.lock_path, os.O_RDWR)
        with pytest.raises(BlockingIOError):  # held by the other process
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        os.close(fd)
    finally:
        holder.kill()
        holder.wait()
    start = time.monotonic()
    assert lock.acquire()
    lock.release()
    assert time.monotonic() - start < 1.0


@pytest.mark.filterwarnings("ignore:Heartbeat of storage")
def test_an_interrupted_trial_is_failed_and_queued_again_and_retries_are_bounded(tmp_path: Path) -> None:
    from sb3_vlog.tune.study import run_trial

    study = optuna.create_study(storage=st.make_storage(f"sqlite:///{tmp_path / 's.db'}", 1, 2), study_name="s")
    study.enqueue_trial({"x": 1.0}, user_attrs={"plan_key": "x=1"})

    def interrupted(trial: optuna.Trial) -> float:
        trial.suggest_float("x", 0, 2)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_trial(study, interrupted, study.ask())
    lost, copy = study.trials
    assert lost.state == TrialState.FAIL and "interrupted" in lost.user_attrs[st.FAIL_REASON_ATTR]
    assert copy.state == TrialState.WAITING and copy.params == {"x": 1.0} and copy.user_attrs == {"plan_key": "x=1"}
    # a grid point is queued again at most max_retry times: trial 0 and its retries 1, 2
    requeue = st.RequeueTrial(max_retry=2)
    requeue(study, copy)
    assert len(study.trials) == 3 and study.trials[-1].system_attrs["retry_history"] == [0, 1]
    requeue(study, study.trials[-1])
    assert len(study.trials) == 3


@pytest.mark.parametrize("form", ["plain", "uri", "uri-read-only"])
def test_a_sqlite_storage_creates_nothing_outside_its_database_path(
    form: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)  # anything made relative to the working directory would land here
    db = tmp_path / "data" / "s.db"
    if form == "uri-read-only":
        st.make_storage(f"sqlite:///{db}", None, None)  # the database exists, then is opened read-only
    before = {p for p in tmp_path.rglob("*")}
    url = {
        "plain": f"sqlite:///{db}",
        "uri": f"sqlite:///file:{db}?uri=true",
        "uri-read-only": f"sqlite:///file:{db}?mode=ro&uri=true",
    }[form]
    st.make_storage(url, None, None)
    made = {p for p in tmp_path.rglob("*")} - before
    assert list(work.iterdir()) == []  # e.g. no file:/... directory tree in the working directory
    assert made <= {db.parent, db}, sorted(map(str, made))
    assert db.is_file()
    assert st.sqlite_path(url) == str(db)


def test_sqlite_path_of_each_url_form() -> None:
    assert st.sqlite_path("sqlite:///studies.db") == "studies.db"
    assert st.sqlite_path("sqlite:////abs/studies.db") == "/abs/studies.db"
    assert st.sqlite_path("sqlite:///file:/abs/a%20b.db?mode=ro&uri=true") == "/abs/a b.db"
    assert st.sqlite_path("sqlite:///file:rel.db?uri=true") == "rel.db"
    assert st.sqlite_path("sqlite:///file:x.db") == "file:x.db"  # without uri=true, "file:" is part of the name
    assert st.sqlite_path("sqlite://") == ""
    assert st.sqlite_path("journal:///j.log") is None
    assert st.sqlite_path("studies.db") == "studies.db"
