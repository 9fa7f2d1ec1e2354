"""The worker loops: one trial run with a heartbeat and its outcome recorded, the loop of a planned study and of a search.

A trial that raises or produces NaN is recorded as FAIL with the reason in its ``fail_reason``
user attribute, and the worker goes on with the next one; a dead worker's trial (one that stopped
beating, see :mod:`sb3_vlog.tune.storage`) is failed and queued again with the same parameters.
:mod:`sb3_vlog.tune.study` re-exports every name of this module.
"""

from __future__ import annotations

import math
import time
import warnings
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import optuna
from optuna.storages import BaseStorage
from optuna.storages._heartbeat import BaseHeartbeat, get_heartbeat_thread
from optuna.trial import FrozenTrial, TrialState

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
from sb3_vlog.tune.trial_queue import claim_waiting_trial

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
        if count_claimed(study, below=trial.number) >= n_trials:
            # the trials before this one, finished or running on other workers, fill the budget: another
            # worker counted and asked at the same time. Trial numbers are handed out in order by the
            # storage, so of two such workers exactly the later one gives its trial back.
            trial.set_user_attr(OVER_BUDGET_ATTR, True)
            trial.set_user_attr(FAIL_REASON_ATTR, f"not run: the trials before it fill the study's {n_trials}")
            study.tell(trial, state=TrialState.FAIL)
            report.note = f"the study's {n_trials} trials are finished or running on other workers"
            break
        frozen = run_trial(study, objective, trial)
        report.states[frozen.state.name] += 1
        if on_trial is not None:
            on_trial(frozen)
    else:
        report.note = f"ran the {max_trials} trial(s) asked for"
    return report


OVER_BUDGET_ATTR = "over_budget"
"""User attribute of a trial a worker asked for and gave back unrun: the study's budget was already claimed."""


def _counts(trial: FrozenTrial) -> bool:
    if trial.user_attrs.get(OVER_BUDGET_ATTR):
        return False  # asked for and given back unrun
    return trial.state != TrialState.FAIL or FAIL_REASON_ATTR in trial.user_attrs  # else: its worker died, queued again


def count_finished(study: optuna.Study) -> int:
    """Finished trials that count towards a search's budget (a dead worker's trial, queued again, does not)."""
    states = (TrialState.COMPLETE, TrialState.PRUNED, TrialState.FAIL)
    return sum(_counts(t) for t in study.get_trials(deepcopy=False, states=states))


def count_claimed(study: optuna.Study, below: int | None = None) -> int:
    """
    Trials that count towards a search's budget, finished or running (on any worker).

    :param below: count only the trials numbered below this one
    """
    states = (TrialState.COMPLETE, TrialState.PRUNED, TrialState.FAIL, TrialState.RUNNING)
    trials = study.get_trials(deepcopy=False, states=states)
    return sum(_counts(t) for t in trials if below is None or t.number < below)


def grace_note(storage: BaseStorage) -> str:
    """A sentence on dead-worker handling for messages."""
    grace = grace_period(storage)
    if grace is None:
        return "no heartbeat: a killed worker's trial stays RUNNING"
    return f"a killed worker's trial is queued again {grace} s after its last heartbeat"
