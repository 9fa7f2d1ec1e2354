"""Studies shared by many workers: what a study is (its config and plan), joining it, and the worker loop.

A study's config lives in the study itself (user attribute :data:`CONFIG_ATTR`), so a worker on
another machine joins with only ``--storage`` and ``--study-name``. A beta study's trials are
planned up front: the worker that creates the study queues one WAITING trial per grid point, and
every worker then claims queued trials one at a time. A claim is a single atomic state change
(WAITING -> RUNNING) in the storage, so each planned trial runs once however many workers share
the study, and a worker stops when nothing is left to claim (after waiting for the trials other
workers still run, which may come back to the queue if their worker died).

Dead workers: a running trial beats (see :mod:`sb3_vlog.tune.storage`); a RUNNING trial that stops
beating is failed and queued again with the same parameters, so a killed worker loses only the
trial it was running and running the command again finishes the study. A trial that raises or
produces NaN is recorded as FAIL with the reason in its ``fail_reason`` user attribute, and the
worker goes on with the next one.
"""

from __future__ import annotations

import math
import time
import warnings
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import optuna
from optuna.storages import BaseStorage
from optuna.storages._heartbeat import BaseHeartbeat, get_heartbeat_thread
from optuna.trial import FrozenTrial, TrialState

from sb3_vlog.common.settings import parse_assignments
from sb3_vlog.registry import get_method
from sb3_vlog.tune.storage import (
    FAIL_REASON_ATTR,
    PRUNE_REASON_ATTR,
    WORKER_ATTR,
    fail_stale_trials,
    grace_period,
    heartbeat_enabled,
    requeue_trial,
    worker_name,
)
from sb3_vlog.version import __version__

CONFIG_ATTR = "sb3_vlog"
"""Study user attribute holding ``{"kind": "beta" | "search", "config": {...}, "version": ...}``."""

PLAN_READY_ATTR = "sb3_vlog_plan_ready"
"""Study user attribute set once every planned trial of a beta study is queued."""

PLAN_KEY_ATTR = "plan_key"
"""Trial user attribute naming the grid point a planned trial runs."""

DEFAULT_BETAS: tuple[float, ...] = (1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0)
"""The fixed-beta grid: one value per decade, 1e-4 .. 1e2."""

DEFAULT_TARGET_KLS: tuple[float, ...] = (50.0,)
"""KL targets of the adaptive runs (the paper's 50)."""

METRICS = ("final", "auc")


@dataclass(kw_only=True)
class RunSpec:
    """
    What each trial trains: a method on an env for ``steps`` env steps, once per seed.

    :param env_id: a Gymnasium id (``sb3_vlog/...`` ids are registered automatically)
    :param algo: a method name (``sb3_vlog.registry.METHODS``)
    :param steps: env steps per seed
    :param seeds: the seeds each trial runs, one after the other
    :param hyperparams: ``key=value`` overrides of the method's arguments (``policy_kwargs.hidden_size=64``)
    :param env_kwargs: ``key=value`` keyword arguments of ``gymnasium.make``
    :param metric: the objective: mean over seeds of the last evaluation (``"final"``) or of the
        mean of all evaluations (``"auc"``, the area under the learning curve)
    :param eval_freq: env steps between evaluations (``None``: the runner's default)
    :param n_eval_episodes: greedy episodes per evaluation
    :param teacher: path of a trained OracleDQN (the ``opd`` method)
    :param env_modules: modules to import before making the env (they register custom env ids)
    """

    env_id: str
    algo: str
    steps: int
    seeds: list[int]
    hyperparams: list[str] = field(default_factory=list)
    env_kwargs: list[str] = field(default_factory=list)
    metric: str = "final"
    eval_freq: int | None = None
    n_eval_episodes: int = 10
    teacher: str | None = None
    env_modules: list[str] = field(default_factory=list)

    def validate(self) -> None:
        """:raises ValueError: naming the first bad field and how to fix it"""
        spec = get_method(self.algo)
        if spec.needs_teacher and self.teacher is None:
            raise ValueError(
                f"method {self.algo!r} distils from a trained Oracle model: pass --teacher PATH (an OracleDQN .zip)."
            )
        if not spec.needs_teacher and self.teacher is not None:
            raise ValueError(f"--teacher is only used by methods that distil (opd), not {self.algo!r}.")
        if self.steps < 1:
            raise ValueError(f"--steps must be >= 1, got {self.steps}.")
        if not self.seeds:
            raise ValueError("each trial needs at least one seed (--seeds N >= 1).")
        if len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds repeat: {self.seeds}.")
        if self.metric not in METRICS:
            raise ValueError(f"--metric must be one of {METRICS}, got {self.metric!r}.")
        if self.n_eval_episodes < 1:
            raise ValueError(f"--n-eval-episodes must be >= 1, got {self.n_eval_episodes}.")
        if self.eval_freq is not None and not 1 <= self.eval_freq <= self.steps:
            raise ValueError(f"--eval-freq must be in [1, steps={self.steps}], got {self.eval_freq}.")
        self.parsed_hyperparams()
        self.parsed_env_kwargs()

    def parsed_hyperparams(self) -> dict[str, Any]:
        """The ``hyperparams`` strings as a nested dict."""
        return parse_assignments(self.hyperparams)

    def parsed_env_kwargs(self) -> dict[str, Any]:
        """The ``env_kwargs`` strings as a dict."""
        return parse_assignments(self.env_kwargs)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able dict (stored in the study)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunSpec:
        """The inverse of :meth:`to_dict`; unknown keys (a newer version's) raise."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(
                f"the study's config has fields {unknown} this version of sb3_vlog does not know; upgrade sb3_vlog."
            )
        return cls(**data)


@dataclass(kw_only=True)
class BetaStudyConfig(RunSpec):
    """
    A beta-sensitivity study (the paper's Fig. 6): one trial per fixed beta (``target_kl=None``,
    ``beta_init=beta``) and one per KL target of the adaptive rule.

    :param betas: the fixed-beta grid
    :param target_kls: the KL targets of the adaptive runs
    """

    algo: str = "vlog"
    betas: list[float] = field(default_factory=lambda: list(DEFAULT_BETAS))
    target_kls: list[float] = field(default_factory=lambda: list(DEFAULT_TARGET_KLS))

    def validate(self) -> None:
        super().validate()
        if not get_method(self.algo).vlog:
            raise ValueError(f"a beta study needs a VLOG method (one with a beta), got {self.algo!r}; use --algo vlog.")
        for name, values in (("--betas", self.betas), ("--target-kls", self.target_kls)):
            bad = [v for v in values if not (math.isfinite(v) and v > 0)]
            if bad:
                raise ValueError(f"{name} must be finite and > 0, got {bad}.")
        if not self.betas and not self.target_kls:
            raise ValueError("nothing to run: give --betas and/or --target-kls.")
        if "target_kl" in self.parsed_hyperparams():
            raise ValueError("--hp target_kl=... conflicts with the grid, which sets it: use --target-kls.")
        keys = [s["key"] for s in self.plan()]
        repeated = sorted(k for k, n in Counter(keys).items() if n > 1)
        if repeated:
            raise ValueError(f"grid points repeat (or are too close to tell apart): {repeated}.")

    def plan(self) -> list[dict[str, Any]]:
        """
        The planned trials in queue order: the adaptive runs first (``{"key", "mode": "adaptive",
        "target_kl"}``, the reference a partial study is read against), then the fixed betas in
        increasing order (``{"key", "mode": "fixed", "beta"}``).
        """
        adaptive = [{"key": f"target_kl={k:g}", "mode": "adaptive", "target_kl": float(k)} for k in sorted(self.target_kls)]
        fixed = [{"key": f"beta={b:g}", "mode": "fixed", "beta": float(b)} for b in sorted(self.betas)]
        return adaptive + fixed


@dataclass(kw_only=True)
class SearchConfig(RunSpec):
    """
    A hyperparameter search: ``n_trials`` trials sampled by TPE (or at random), pruned by a median
    pruner on the evaluations.

    :param n_trials: trials of the whole study (all workers together)
    :param sampler: ``"tpe"`` or ``"random"``
    :param pruner: ``"median"`` or ``"none"``
    :param n_startup_trials: trials before the sampler models and the pruner prunes
    :param n_warmup_steps: reported steps before a trial can be pruned (``None``: a third of ``steps``)
    """

    n_trials: int = 20
    sampler: str = "tpe"
    pruner: str = "median"
    n_startup_trials: int = 5
    n_warmup_steps: int | None = None

    def validate(self) -> None:
        super().validate()
        if self.n_trials < 1:
            raise ValueError(f"--n-trials must be >= 1, got {self.n_trials}.")
        if self.sampler not in ("tpe", "random"):
            raise ValueError(f"--sampler must be tpe or random, got {self.sampler!r}.")
        if self.pruner not in ("median", "none"):
            raise ValueError(f"--pruner must be median or none, got {self.pruner!r}.")
        if self.n_startup_trials < 0:
            raise ValueError(f"--n-startup-trials must be >= 0, got {self.n_startup_trials}.")

    def make_sampler(self, seed: int | None = None) -> optuna.samplers.BaseSampler:
        """The sampler (TPE with the constant liar, so parallel workers spread out)."""
        if self.sampler == "random":
            return optuna.samplers.RandomSampler(seed=seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            return optuna.samplers.TPESampler(n_startup_trials=self.n_startup_trials, constant_liar=True, seed=seed)

    def make_pruner(self) -> optuna.pruners.BasePruner:
        """The median pruner (or none)."""
        if self.pruner == "none":
            return optuna.pruners.NopPruner()
        warmup = self.n_warmup_steps if self.n_warmup_steps is not None else self.steps // 3
        return optuna.pruners.MedianPruner(n_startup_trials=self.n_startup_trials, n_warmup_steps=warmup)


CONFIG_CLASSES: dict[str, type[RunSpec]] = {"beta": BetaStudyConfig, "search": SearchConfig}


def stored_config(study: optuna.Study) -> RunSpec | None:
    """The config a study was created with (``None`` for a study not made by sb3_vlog)."""
    data = study.user_attrs.get(CONFIG_ATTR)
    if not data:
        return None
    return CONFIG_CLASSES[data["kind"]].from_dict(data["config"])


def _kind(config: RunSpec) -> str:
    return "beta" if isinstance(config, BetaStudyConfig) else "search"


def _differences(a: RunSpec, b: RunSpec) -> list[str]:
    da, db = a.to_dict(), b.to_dict()
    return [f"{k}: study has {db.get(k)!r}, given {da.get(k)!r}" for k in sorted(set(da) | set(db)) if da.get(k) != db.get(k)]


def _enqueue(study: optuna.Study, setting: dict[str, Any]) -> None:
    params = {"mode": setting["mode"]}
    params.update({k: setting[k] for k in ("beta", "target_kl") if k in setting})
    study.enqueue_trial(params, user_attrs={PLAN_KEY_ATTR: setting["key"]})


def trials_by_key(study: optuna.Study) -> dict[str, list[FrozenTrial]]:
    """The trials of each planned grid point (retries included), by plan key."""
    out: dict[str, list[FrozenTrial]] = {}
    for trial in study.get_trials(deepcopy=False):
        key = trial.user_attrs.get(PLAN_KEY_ATTR)
        if key is not None:
            out.setdefault(key, []).append(trial)
    return out


def _queue_missing(study: optuna.Study, plan: list[dict[str, Any]]) -> list[str]:
    """Queue the grid points that have no trial at all (a creator that died while queueing)."""
    have = trials_by_key(study)
    missing = [s for s in plan if s["key"] not in have]
    for setting in missing:
        _enqueue(study, setting)
    return [s["key"] for s in missing]


def open_study(
    storage: BaseStorage,
    study_name: str,
    config: RunSpec | None,
    kind: str,
    sampler: optuna.samplers.BaseSampler | None = None,
    pruner: optuna.pruners.BasePruner | None = None,
    join_timeout: float = 60.0,
) -> tuple[optuna.Study, RunSpec, bool]:
    """
    Create the study (and, for a beta study, queue its plan), or join it.

    Exactly one of several workers starting at once creates it (the storage refuses a second
    study of the same name); the others wait until its config and plan are stored, and check that
    theirs agrees.

    :param storage: from :func:`~sb3_vlog.tune.storage.make_storage`
    :param study_name: the study's name
    :param config: what to run; ``None`` joins an existing study with its stored config
    :param kind: ``"beta"`` or ``"search"``
    :param sampler: the sampler of this worker (search studies)
    :param pruner: the pruner of this worker (search studies)
    :param join_timeout: seconds to wait for the creator to store the config and the plan
    :return: (study, its config, whether this call created it)
    :raises ValueError: the study does not exist and no config is given; the study is of the
        other kind or was created with a different config
    """
    sampler = sampler or optuna.samplers.RandomSampler()
    created = False
    if config is not None:
        config.validate()
        try:
            study = optuna.create_study(
                storage=storage, study_name=study_name, direction="maximize", sampler=sampler, pruner=pruner
            )
            created = True
        except optuna.exceptions.DuplicatedStudyError:
            study = optuna.load_study(study_name=study_name, storage=storage, sampler=sampler, pruner=pruner)
    else:
        try:
            study = optuna.load_study(study_name=study_name, storage=storage, sampler=sampler, pruner=pruner)
        except KeyError:
            raise ValueError(
                f"study {study_name!r} does not exist in this storage; give --env and --steps to create it."
            ) from None
    if created:
        assert config is not None
        study.set_user_attr(CONFIG_ATTR, {"kind": kind, "config": config.to_dict(), "version": __version__})
        if isinstance(config, BetaStudyConfig):
            for setting in config.plan():
                _enqueue(study, setting)
        study.set_user_attr(PLAN_READY_ATTR, True)
        return study, config, True

    deadline = time.monotonic() + join_timeout
    while study.user_attrs.get(CONFIG_ATTR) is None:
        if time.monotonic() > deadline:
            raise ValueError(
                f"study {study_name!r} exists but was not created by sb3_vlog (no {CONFIG_ATTR!r} user attribute)."
            )
        time.sleep(0.2)
    stored = study.user_attrs[CONFIG_ATTR]
    if stored["kind"] != kind:
        raise ValueError(f"study {study_name!r} is a {stored['kind']} study; use `sb3-vlog study {stored['kind']}`.")
    stored_cfg = stored_config(study)
    assert stored_cfg is not None
    if config is not None:
        diff = _differences(config, stored_cfg)
        if diff:
            raise ValueError(
                f"study {study_name!r} was created with other settings ({'; '.join(diff)}). Join it with only "
                "--storage and --study-name (its settings are stored in it), or pick a new --study-name."
            )
    while not study.user_attrs.get(PLAN_READY_ATTR):
        if time.monotonic() > deadline:
            # the creator died while queueing: queue what is missing, once
            if isinstance(stored_cfg, BetaStudyConfig):
                _queue_missing(study, stored_cfg.plan())
            study.set_user_attr(PLAN_READY_ATTR, True)
            break
        time.sleep(0.2)
    return study, stored_cfg, False


def requeue_failed(study: optuna.Study, config: BetaStudyConfig) -> list[str]:
    """
    Queue again the grid points whose every trial FAILED (e.g. after fixing the cause). Run it
    from one worker: two workers doing it at once queue a point twice.

    :return: the plan keys queued again
    """
    by_key = trials_by_key(study)
    again = []
    for setting in config.plan():
        trials = by_key.get(setting["key"], [])
        if trials and all(t.state == TrialState.FAIL for t in trials):
            _enqueue(study, setting)
            again.append(setting["key"])
    return again


def claim_waiting_trial(study: optuna.Study) -> int | None:
    """
    Take one queued trial (WAITING -> RUNNING, atomic in the storage) and return its id, or
    ``None`` when the queue is empty. Unlike ``study.ask()`` this never creates a new trial.
    """
    storage = study._storage
    for trial in study.get_trials(deepcopy=False, states=(TrialState.WAITING,)):
        try:
            if storage.set_trial_state_values(trial._trial_id, state=TrialState.RUNNING):
                return trial._trial_id
        except optuna.exceptions.UpdateFinishedTrialError:
            continue
    return None


Objective = Callable[[optuna.Trial], float]


def run_trial(study: optuna.Study, objective: Objective, trial: optuna.Trial) -> FrozenTrial:
    """
    Run ``objective`` on a RUNNING trial with a heartbeat and record the outcome: COMPLETE with its
    value; PRUNED on ``optuna.TrialPruned``; FAIL with ``fail_reason`` on any error or a non-finite
    value. An interrupt (Ctrl-C) fails the trial, queues it again and re-raises.
    """
    storage = study._storage
    if heartbeat_enabled(storage):
        assert isinstance(storage, BaseHeartbeat)
        storage.record_heartbeat(trial._trial_id)  # beat first: a trial with a worker has a heartbeat
    trial.set_user_attr(WORKER_ATTR, worker_name())
    value: float | None = None
    state = TrialState.COMPLETE
    try:
        with get_heartbeat_thread(trial._trial_id, storage):
            value = float(objective(trial))
        if not math.isfinite(value):
            raise FloatingPointError(f"the objective is {value}")
    except optuna.TrialPruned as err:
        state = TrialState.PRUNED
        if str(err):
            trial.set_user_attr(PRUNE_REASON_ATTR, str(err))
    except Exception as err:
        state = TrialState.FAIL
        trial.set_user_attr(FAIL_REASON_ATTR, f"{type(err).__name__}: {err}")
    except BaseException:
        trial.set_user_attr(FAIL_REASON_ATTR, "interrupted (the trial is queued again)")
        frozen = study.tell(trial, state=TrialState.FAIL)
        requeue_trial(study, frozen)
        raise
    if state == TrialState.COMPLETE:
        return study.tell(trial, value)
    return study.tell(trial, state=state)


@dataclass
class WorkerReport:
    """
    What one worker did.

    :param states: state name -> number of trials this worker finished
    :param requeued: numbers of dead workers' trials this worker failed and queued again
    :param note: why the worker stopped
    """

    states: Counter[str] = field(default_factory=Counter)
    requeued: list[int] = field(default_factory=list)
    note: str = ""

    @property
    def ran(self) -> int:
        """Trials this worker ran."""
        return sum(self.states.values())


def run_planned_trials(
    study: optuna.Study,
    objective: Objective,
    n_trials: int | None = None,
    wait: bool = True,
    poll_interval: float | None = None,
    on_trial: Callable[[FrozenTrial], None] | None = None,
) -> WorkerReport:
    """
    The worker loop of a planned study: claim a queued trial, run it, repeat; when the queue is
    empty, wait (if ``wait``) while other workers' trials run, since a dead worker's trial comes
    back to the queue once its heartbeat expires; stop when nothing is queued or running.

    :param study: the study
    :param objective: the trial function
    :param n_trials: at most this many trials for this worker (``None``: until the plan is done)
    :param wait: wait for running trials of other workers (see above)
    :param poll_interval: seconds between looks at the queue while waiting (default: the
        heartbeat interval, at most 5)
    :param on_trial: called with each finished trial
    :return: what this worker did
    """
    report = WorkerReport()
    storage = study._storage
    beat = storage.get_heartbeat_interval() if isinstance(storage, BaseHeartbeat) else None
    interval = poll_interval if poll_interval is not None else min(float(beat or 5), 5.0)
    while n_trials is None or report.ran < n_trials:
        report.requeued += fail_stale_trials(study)
        trial_id = claim_waiting_trial(study)
        if trial_id is None:
            running = study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
            if not running:
                report.note = "the plan is done: no trial queued or running"
                break
            if not wait or not heartbeat_enabled(storage):
                report.note = f"nothing queued; {len(running)} trial(s) still RUNNING elsewhere" + (
                    "" if heartbeat_enabled(storage) else " (no heartbeat: a dead worker's trial stays RUNNING)"
                )
                break
            time.sleep(interval)
            continue
        frozen = run_trial(study, objective, optuna.Trial(study, trial_id))
        report.states[frozen.state.name] += 1
        if on_trial is not None:
            on_trial(frozen)
    else:
        report.note = f"ran the {n_trials} trial(s) asked for"
    return report


def run_sampled_trials(
    study: optuna.Study,
    objective: Objective,
    n_trials: int,
    max_trials: int | None = None,
    on_trial: Callable[[FrozenTrial], None] | None = None,
) -> WorkerReport:
    """
    The worker loop of a search: queued trials (dead workers' ones) first, then new sampled ones,
    until the study holds ``n_trials`` finished trials (all workers together; dead workers'
    trials that were queued again do not count) or this worker ran ``max_trials``.
    """
    report = WorkerReport()
    while max_trials is None or report.ran < max_trials:
        report.requeued += fail_stale_trials(study)
        if count_finished(study) >= n_trials:
            report.note = f"the study has its {n_trials} trials"
            break
        with warnings.catch_warnings():  # Optuna warns that heartbeats are meant for study.optimize: run_trial beats
            warnings.simplefilter("ignore", UserWarning)
            trial = study.ask()
        frozen = run_trial(study, objective, trial)
        report.states[frozen.state.name] += 1
        if on_trial is not None:
            on_trial(frozen)
    else:
        report.note = f"ran the {max_trials} trial(s) asked for"
    return report


def count_finished(study: optuna.Study) -> int:
    """Finished trials that count towards a search's budget (a dead worker's trial, queued again, does not)."""
    n = 0
    for trial in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED, TrialState.FAIL)):
        if trial.state == TrialState.FAIL and FAIL_REASON_ATTR not in trial.user_attrs:
            continue  # its worker died; the trial was queued again
        n += 1
    return n


def plan_status(study: optuna.Study, config: BetaStudyConfig) -> dict[str, str]:
    """
    The state of each grid point: ``COMPLETE`` if one of its trials completed, else the state of
    its latest trial (``WAITING``, ``RUNNING``, ``FAIL``, ``PRUNED``), or ``MISSING``.
    """
    by_key = trials_by_key(study)
    out: dict[str, str] = {}
    for setting in config.plan():
        trials = sorted(by_key.get(setting["key"], []), key=lambda t: t.number)
        if any(t.state == TrialState.COMPLETE for t in trials):
            out[setting["key"]] = "COMPLETE"
        elif trials:
            out[setting["key"]] = trials[-1].state.name
        else:
            out[setting["key"]] = "MISSING"
    return out


def grace_note(storage: BaseStorage) -> str:
    """A sentence on dead-worker handling for messages."""
    grace = grace_period(storage)
    if grace is None:
        return "no heartbeat: a killed worker's trial stays RUNNING"
    return f"a killed worker's trial is queued again {grace} s after its last heartbeat"


def parse_floats(values: Sequence[str], name: str) -> list[float]:
    """``--betas 1e-4 1e-3`` (also ``1e-4,1e-3``) as floats. :raises ValueError: naming the bad value"""
    out: list[float] = []
    for raw in values:
        for item in str(raw).split(","):
            item = item.strip()
            if not item:
                continue
            try:
                out.append(float(item))
            except ValueError:
                raise ValueError(f"{name}: {item!r} is not a number.") from None
    return out
