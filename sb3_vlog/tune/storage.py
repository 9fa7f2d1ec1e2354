"""Where studies live: Optuna storages from one URL, and what keeps a killed worker from stalling a study.

Storage URLs (``--storage``):

- ``sqlite:///studies.db`` (relative path) or ``sqlite:////abs/studies.db``: an embedded SQLite
  file (the default, :data:`DEFAULT_STORAGE`); good for a few workers on one machine;
- ``postgresql://user:password@host:port/db`` (or ``mysql://...``): a database server, for many
  machines (the installed driver, ``psycopg2`` or ``psycopg``, is picked; see :func:`postgres_driver_url`);
- ``journal:///studies.log`` (relative) or ``journal:////abs/studies.log``, or any plain path
  ending in ``.log``: Optuna's ``JournalStorage`` on an append-only file (one machine, or a shared
  file system with working file locks);
- a plain path ending in ``.db``/``.sqlite``/``.sqlite3`` means that SQLite file.

A killed worker leaves its trial RUNNING. For database storages Optuna's heartbeat marks such a
trial FAIL once it has not beaten for ``grace_period`` seconds, and the trial is queued again with
the same parameters (:class:`RequeueTrial`). Journal storages have no heartbeat
in Optuna; :class:`HeartbeatJournalStorage` adds one (a system attribute of the trial holds the
last beat), so ``study.optimize`` fails and re-queues dead workers' trials there in the same way.
"""

from __future__ import annotations

import contextlib
import inspect
import os
import re
import socket
import time
import warnings
from collections.abc import Callable, Iterator
from typing import Any

import optuna
from optuna.storages import BaseStorage, JournalStorage, RDBStorage
from optuna.storages._heartbeat import BaseHeartbeat, is_heartbeat_enabled
from optuna.storages.journal import JournalFileBackend
from optuna.storages.journal._file import BaseJournalFileLock
from optuna.trial import FrozenTrial, TrialState

# optuna >= 4.9 names it heartbeat_stale_trial_callback, earlier versions failed_trial_callback
_STALE_CALLBACK_KWARG = (
    "heartbeat_stale_trial_callback"
    if "heartbeat_stale_trial_callback" in inspect.signature(RDBStorage.__init__).parameters
    else "failed_trial_callback"
)

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: Optuna's own lock file
    fcntl = None  # type: ignore[assignment]

DEFAULT_STORAGE = "sqlite:///sb3_vlog_studies.db"
"""The storage used when ``--storage`` is not given: a SQLite file in the working directory."""

DEFAULT_HEARTBEAT_INTERVAL = 15
"""Seconds between heartbeats of a running trial."""

DEFAULT_GRACE_PERIOD = 60
"""Seconds without a heartbeat after which a RUNNING trial counts as dead (its worker was killed)."""

JOURNAL_HEARTBEAT_ATTR = "sb3_vlog:heartbeat"
"""System attribute holding the last heartbeat (Unix time) of a trial in a journal storage."""

_SQLITE_SUFFIXES = (".db", ".sqlite", ".sqlite3")


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """Silence Optuna's "experimental" notes on the heartbeat API this module is built on."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        warnings.simplefilter("ignore", FutureWarning)
        yield


WORKER_ATTR = "worker"
"""Trial user attribute ``host:pid`` of the worker running it, set right after its first heartbeat."""

FAIL_REASON_ATTR = "fail_reason"
"""Trial user attribute with the error of a failed trial."""

PRUNE_REASON_ATTR = "prune_reason"
"""Trial user attribute saying why a trial was pruned."""

_PER_RUN_USER_ATTRS = (WORKER_ATTR, FAIL_REASON_ATTR, PRUNE_REASON_ATTR)
_PER_RUN_SYSTEM_ATTRS = (JOURNAL_HEARTBEAT_ATTR, "fail_reason")


class RequeueTrial:
    """
    Queue a WAITING copy of a lost trial (its worker died or was interrupted): the same parameters
    and user attributes, without what belonged to the lost run (its worker, failure reason and last
    heartbeat). As Optuna's ``RetryHeartbeatStaleTrialCallback``, the copy's system attributes
    ``failed_trial`` (the first lost trial) and ``retry_history`` (all of them) say where it comes from.

    :param max_retry: how often one grid point is queued again (``None``: always)
    """

    def __init__(self, max_retry: int | None = 3) -> None:
        self.max_retry = max_retry

    def __call__(self, study: optuna.Study, trial: FrozenTrial) -> None:
        history = [*trial.system_attrs.get("retry_history", []), trial.number]
        if self.max_retry is not None and len(history) > self.max_retry:
            return
        system_attrs = {k: v for k, v in trial.system_attrs.items() if k not in _PER_RUN_SYSTEM_ATTRS}
        system_attrs["failed_trial"] = system_attrs.get("failed_trial", trial.number)
        system_attrs["retry_history"] = history
        study.add_trial(
            optuna.trial.create_trial(
                state=TrialState.WAITING,
                params=trial.params,
                distributions=trial.distributions,
                user_attrs={k: v for k, v in trial.user_attrs.items() if k not in _PER_RUN_USER_ATTRS},
                system_attrs=system_attrs,
            )
        )


def worker_name() -> str:
    """``host:pid`` of this process, recorded on the trials it runs."""
    return f"{socket.gethostname()}:{os.getpid()}"


def redact(url: str) -> str:
    """``url`` with the password replaced by ``***`` (for messages and logs)."""
    return re.sub(r"(://[^:/@]+:)[^@]*@", r"\1***@", url)


def normalize_storage_url(url: str | None) -> str:
    """
    The canonical form of a storage string: ``None`` -> :data:`DEFAULT_STORAGE`; a plain ``*.db``
    path -> ``sqlite:///path``; a plain ``*.log`` path -> ``journal:///path``; URLs unchanged.

    :raises ValueError: for a plain path with an unknown suffix
    """
    if url is None or url == "":
        return DEFAULT_STORAGE
    if "://" in url:
        return url
    if url.endswith(".log"):
        return "journal:///" + url
    if url.endswith(_SQLITE_SUFFIXES):
        return "sqlite:///" + url
    raise ValueError(
        f"storage {url!r} is neither a URL nor a known file: use sqlite:///FILE.db, postgresql://USER:PASS@HOST:PORT/DB, "
        "journal:///FILE.log, or a path ending in .db or .log."
    )


def journal_path(url: str) -> str | None:
    """The file of a ``journal:///...`` URL (``journal:////abs`` is absolute), else ``None``."""
    url = normalize_storage_url(url)
    if not url.startswith("journal://"):
        return None
    path = url[len("journal://") :]
    if not path.startswith("/"):
        raise ValueError(f"expected journal:///relative.log or journal:////absolute.log, got {url!r}.")
    path = path[1:]
    if not path:
        raise ValueError(f"{url!r} names no file; use journal:///studies.log.")
    return path


def sqlite_path(url: str) -> str | None:
    """
    The database file of a SQLite URL, as the sqlite3 driver opens it, else ``None``.

    ``sqlite:///studies.db`` (relative) and ``sqlite:////abs/studies.db`` name the path after
    ``:///``; the URI form ``sqlite:///file:PATH?mode=ro&uri=true`` names ``PATH`` (``file:`` and
    the query are SQLite's, not part of the file name). ``sqlite://`` and ``:memory:`` give ``""``.
    """
    url = normalize_storage_url(url)
    if not url.startswith("sqlite"):
        return None
    database, _, query = url.split("://", 1)[-1].removeprefix("/").partition("?")
    if re.search(r"(^|&)uri=(true|1)(&|$)", query, re.I) and database.startswith("file:"):
        from urllib.parse import unquote

        database = unquote(database.removeprefix("file:"))
        if database.startswith("///"):  # file:///abs/path
            database = database[2:]
    return "" if database == ":memory:" else database


def _read_only_sqlite(url: str) -> bool:
    """Whether a SQLite URL opens its file read-only (``?mode=ro`` of the URI form)."""
    return re.search(r"[?&]mode=ro(&|$)", url, re.I) is not None


class FlockJournalLock(BaseJournalFileLock):
    """
    The write lock of a journal file as an ``flock`` on ``FILE.flock``: the kernel releases it when
    its process dies, so a worker killed while writing does not block the others (Optuna's default
    lock file stays behind and is broken only after 30 s). Works on local file systems and on NFS
    with lock support (Linux maps ``flock`` to NFS byte-range locks); POSIX only.

    :param file_path: the journal file
    """

    def __init__(self, file_path: str) -> None:
        self.lock_path = file_path + ".flock"
        self._fd: int | None = None

    def acquire(self) -> bool:
        assert fcntl is not None
        fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
        except BaseException:
            os.close(fd)
            raise
        self._fd = fd
        return True

    def release(self) -> None:
        assert fcntl is not None
        if self._fd is None:
            raise RuntimeError("release() of a journal lock that is not held")
        fd, self._fd = self._fd, None
        try:
            fcntl.flock(fd, fcntl.LOCK_UN)
        finally:
            os.close(fd)


class HeartbeatJournalStorage(JournalStorage, BaseHeartbeat):
    """
    Optuna's ``JournalStorage`` with the heartbeat of its database storages: a running trial
    beats every ``heartbeat_interval`` seconds (the last beat is the trial's system attribute
    :data:`JOURNAL_HEARTBEAT_ATTR`); a RUNNING trial silent for ``grace_period`` seconds is failed
    and, through ``heartbeat_stale_trial_callback``, queued again. Beats are compared with this
    machine's clock: machines sharing one journal file need synchronised clocks (well within the
    grace period).

    :param log_storage: the journal backend (e.g. ``JournalFileBackend(path)``)
    :param heartbeat_interval: seconds between beats; ``None`` disables the heartbeat
    :param grace_period: seconds of silence after which a trial is stale
    :param max_retry: how often a stale trial is queued again (``None``: always)
    """

    def __init__(
        self,
        log_storage: Any,
        heartbeat_interval: int | None = DEFAULT_HEARTBEAT_INTERVAL,
        grace_period: int | None = DEFAULT_GRACE_PERIOD,
        max_retry: int | None = 3,
    ) -> None:
        super().__init__(log_storage)
        self.heartbeat_interval = heartbeat_interval
        self.grace_period = grace_period if grace_period is not None else DEFAULT_GRACE_PERIOD
        self.heartbeat_stale_trial_callback = RequeueTrial(max_retry) if heartbeat_interval else None

    def record_heartbeat(self, trial_id: int) -> None:
        self.set_trial_system_attr(trial_id, JOURNAL_HEARTBEAT_ATTR, time.time())

    def _get_stale_trial_ids(self, study_id: int) -> list[int]:
        now = time.time()
        stale = []
        for trial in self.get_all_trials(study_id, deepcopy=False, states=(TrialState.RUNNING,)):
            last = trial.system_attrs.get(JOURNAL_HEARTBEAT_ATTR)
            if last is None and trial.datetime_start is not None:
                last = trial.datetime_start.timestamp()
            if last is not None and now - float(last) > self.grace_period:
                stale.append(trial._trial_id)
        return stale

    def get_heartbeat_interval(self) -> int | None:
        return self.heartbeat_interval

    def get_heartbeat_stale_trial_callback(self) -> Callable[[optuna.Study, FrozenTrial], None] | None:
        return self.heartbeat_stale_trial_callback

    def get_failed_trial_callback(self) -> Callable[[optuna.Study, FrozenTrial], None] | None:  # optuna < 4.9
        return self.heartbeat_stale_trial_callback


def _sqlite_immediate_transactions(storage: RDBStorage) -> None:
    """
    Make every SQLite transaction ``BEGIN IMMEDIATE``.

    Python's sqlite3 driver runs SELECTs outside a transaction, so two processes can both read a
    queued trial as WAITING and both claim it (``SELECT ... FOR UPDATE`` does nothing on SQLite).
    With an immediate transaction the read and the write of a claim hold the write lock together,
    so exactly one worker gets each queued trial; the others wait (``timeout``) and then see it taken.
    """
    import sqlalchemy

    @sqlalchemy.event.listens_for(storage.engine, "connect")
    def _no_driver_transactions(dbapi_connection: Any, _record: Any) -> None:
        dbapi_connection.isolation_level = None

    @sqlalchemy.event.listens_for(storage.engine, "begin")
    def _begin_immediate(connection: Any) -> None:
        connection.exec_driver_sql("BEGIN IMMEDIATE")

    storage.engine.dispose()  # pooled connections were opened before the listeners


def postgres_driver_url(url: str) -> str:
    """
    ``postgresql://...`` with an installed driver: SQLAlchemy 2.1 defaults to ``psycopg`` (3), 2.0
    to ``psycopg2``; the one installed is named explicitly (``postgresql+psycopg2://...``). Other
    URLs, and URLs that name a driver, are returned unchanged.

    :raises ImportError: when neither driver is installed
    """
    if not url.startswith(("postgresql://", "postgres://")):
        return url
    import importlib.util

    rest = url.split("://", 1)[1]
    for module, driver in (("psycopg2", "psycopg2"), ("psycopg", "psycopg")):
        if importlib.util.find_spec(module) is not None:
            return f"postgresql+{driver}://{rest}"
    raise ImportError("a postgresql:// storage needs a driver: pip install psycopg2-binary (or 'sb3-vlog[tune]').")


def _rdb_storage(url: str, engine_kwargs: dict[str, Any], kwargs: dict[str, Any], attempts: int = 6) -> RDBStorage:
    """``RDBStorage``, retried: workers that open a new database at the same moment race to create its tables."""
    import sqlalchemy.exc

    for attempt in range(attempts):
        try:
            with _quiet():
                return RDBStorage(url, engine_kwargs=engine_kwargs, **kwargs)
        except (sqlalchemy.exc.IntegrityError, sqlalchemy.exc.OperationalError, sqlalchemy.exc.ProgrammingError):
            if attempt == attempts - 1:
                raise
            time.sleep(0.2 * (attempt + 1))
    raise AssertionError("unreachable")


def make_storage(
    url: str | None = None,
    heartbeat_interval: int | None = DEFAULT_HEARTBEAT_INTERVAL,
    grace_period: int | None = DEFAULT_GRACE_PERIOD,
    max_retry: int | None = 3,
) -> BaseStorage:
    """
    The Optuna storage for ``url`` (see the module docstring), with dead-worker handling.

    :param url: a storage URL or file (``None``: :data:`DEFAULT_STORAGE`)
    :param heartbeat_interval: seconds between heartbeats of a running trial; ``None`` or 0 disables
        dead-worker detection (a killed worker's trial then stays RUNNING)
    :param grace_period: seconds without heartbeat before a RUNNING trial is failed and queued again
    :param max_retry: how often one trial is queued again after its worker died (``None``: always)
    :return: an ``RDBStorage`` or a ``JournalStorage``
    :raises ValueError: for a malformed URL or inconsistent heartbeat settings
    """
    url = normalize_storage_url(url)
    heartbeat = int(heartbeat_interval) if heartbeat_interval else None
    grace = int(grace_period) if grace_period else None
    if heartbeat is not None and grace is not None and grace <= heartbeat:
        raise ValueError(f"grace_period ({grace} s) must exceed heartbeat_interval ({heartbeat} s), e.g. 4x it.")
    path = journal_path(url)
    if path is not None:
        directory = os.path.dirname(path)
        if directory:
            os.makedirs(directory, exist_ok=True)
        backend = JournalFileBackend(path, lock_obj=FlockJournalLock(path) if fcntl is not None else None)
        return HeartbeatJournalStorage(backend, heartbeat, grace or (4 * heartbeat if heartbeat else None), max_retry)
    url = postgres_driver_url(url)
    engine_kwargs: dict[str, Any] = {}
    is_sqlite = url.startswith("sqlite")
    if is_sqlite:
        engine_kwargs["connect_args"] = {"timeout": 120}
        directory = os.path.dirname(sqlite_path(url) or "")
        if directory and not _read_only_sqlite(url):  # a read-only database is opened, never made
            os.makedirs(directory, exist_ok=True)
    else:
        engine_kwargs["pool_pre_ping"] = True
    kwargs: dict[str, Any] = {}
    if heartbeat is not None:
        kwargs = dict(heartbeat_interval=heartbeat, grace_period=grace, **{_STALE_CALLBACK_KWARG: RequeueTrial(max_retry)})
    storage = _rdb_storage(url, engine_kwargs, kwargs)
    if is_sqlite:
        _sqlite_immediate_transactions(storage)
    return storage


def heartbeat_enabled(storage: BaseStorage) -> bool:
    """Whether dead workers' trials are detected on this storage."""
    return is_heartbeat_enabled(storage)


def grace_period(storage: BaseStorage) -> int | None:
    """Seconds without heartbeat after which a RUNNING trial counts as dead (``None``: never)."""
    if not heartbeat_enabled(storage):
        return None
    backend = getattr(storage, "_backend", storage)  # a study wraps an RDBStorage in a cache
    return getattr(backend, "grace_period", None) or DEFAULT_GRACE_PERIOD


def requeue_trial(study: optuna.Study, trial: FrozenTrial, max_retry: int | None = None) -> None:
    """Queue a copy of a finished ``trial`` (same parameters and user attributes; its system
    attribute ``failed_trial`` names the original), as a dead worker's trial is."""
    RequeueTrial(max_retry)(study, trial)


# (study id, trial id) -> when this process first saw the trial RUNNING without a worker (monotonic clock)
_UNBEATEN: dict[tuple[int, int], float] = {}


def fail_stale_trials(study: optuna.Study) -> list[int]:
    """
    Mark the RUNNING trials of dead workers FAIL and queue each again (same parameters and user
    attributes); Optuna also does this before each trial of ``study.optimize``.

    Besides the trials whose heartbeat went silent (Optuna's rule), this catches a worker that died
    between claiming a trial and its first heartbeat: such a trial never gets the ``worker`` user
    attribute, and is failed once this process has seen it so for ``grace_period`` seconds of its
    own clock (so no clock of another machine is trusted).

    :return: the numbers of the trials that became FAIL during this call (by this or another worker)
    """
    storage = study._storage
    if not heartbeat_enabled(storage):
        return []
    running = study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
    if not running:
        return []
    with _quiet():
        optuna.storages.fail_stale_trials(study)
    grace = grace_period(storage) or DEFAULT_GRACE_PERIOD
    now = time.monotonic()
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        key = (study._study_id, trial._trial_id)
        if WORKER_ATTR in trial.user_attrs:
            _UNBEATEN.pop(key, None)
            continue
        if now - _UNBEATEN.setdefault(key, now) <= grace:
            continue
        _UNBEATEN.pop(key, None)
        try:
            if not storage.set_trial_state_values(trial._trial_id, state=TrialState.FAIL):
                continue
        except optuna.exceptions.UpdateFinishedTrialError:  # finished meanwhile, or another worker failed it
            continue
        callback = storage.get_heartbeat_stale_trial_callback() if isinstance(storage, BaseHeartbeat) else None
        if callback is not None:
            callback(study, storage.get_trial(trial._trial_id))
    numbers = {t.number for t in running}
    failed = {t.number for t in study.get_trials(deepcopy=False, states=(TrialState.FAIL,))}
    return sorted(numbers & failed)
