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

The code lives in three modules, and this one gives all their names: the config in
:mod:`sb3_vlog.tune.config`, the study's queue of planned trials (creating and joining the study,
claiming trials) in :mod:`sb3_vlog.tune.trial_queue`, and the worker loops in
:mod:`sb3_vlog.tune.workers`.
"""

from sb3_vlog.tune.config import (
    CONFIG_ATTR,
    CONFIG_CLASSES,
    DEFAULT_BETAS,
    DEFAULT_TARGET_KLS,
    METRICS,
    BetaStudyConfig,
    RunSpec,
    SearchConfig,
    parse_floats,
    stored_config,
)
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
from sb3_vlog.tune.trial_queue import (
    PLAN_KEY_ATTR,
    PLAN_READY_ATTR,
    claim_waiting_trial,
    open_study,
    plan_status,
    requeue_failed,
    trials_by_key,
)
from sb3_vlog.tune.workers import (
    Objective,
    WorkerReport,
    count_finished,
    grace_note,
    run_planned_trials,
    run_sampled_trials,
    run_trial,
)

__all__ = [
    "CONFIG_ATTR",
    "CONFIG_CLASSES",
    "DEFAULT_BETAS",
    "DEFAULT_TARGET_KLS",
    "FAIL_REASON_ATTR",
    "METRICS",
    "PLAN_KEY_ATTR",
    "PLAN_READY_ATTR",
    "PRUNE_REASON_ATTR",
    "WORKER_ATTR",
    "BetaStudyConfig",
    "Objective",
    "RunSpec",
    "SearchConfig",
    "WorkerReport",
    "claim_waiting_trial",
    "count_finished",
    "fail_stale_trials",
    "grace_note",
    "grace_period",
    "heartbeat_enabled",
    "open_study",
    "parse_floats",
    "plan_status",
    "requeue_failed",
    "requeue_trial",
    "run_planned_trials",
    "run_sampled_trials",
    "run_trial",
    "stored_config",
    "trials_by_key",
    "worker_name",
]
