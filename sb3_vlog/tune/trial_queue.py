"""The trial queue of a study: creating or joining the study, queueing a beta study's planned trials, claiming them.

The worker that creates a beta study queues one WAITING trial per grid point; every worker then
claims queued trials one at a time, each claim a single atomic state change (WAITING -> RUNNING)
in the storage, so each planned trial runs once however many workers share the study.
:mod:`sb3_vlog.tune.study` re-exports every name of this module.
"""

from __future__ import annotations

import time
from typing import Any

import optuna
from optuna.storages import BaseStorage
from optuna.trial import FrozenTrial, TrialState

from sb3_vlog.tune.config import CONFIG_ATTR, BetaStudyConfig, RunSpec, _differences, stored_config
from sb3_vlog.version import __version__

PLAN_READY_ATTR = "sb3_vlog_plan_ready"
"""Study user attribute set once every planned trial of a beta study is queued."""

PLAN_KEY_ATTR = "plan_key"
"""Trial user attribute naming the grid point a planned trial runs."""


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
