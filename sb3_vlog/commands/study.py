"""``sb3-vlog study ...``: beta-sensitivity studies, hyperparameter searches, their plots and summaries.

Examples::

    # the paper's Fig. 6 on your task: 7 fixed betas + the adaptive rule (KL target 50), 3 seeds each
    sb3-vlog study beta --env sb3_vlog/Maze-v0 --steps 200000 --seeds 0-2 --study-name maze-beta
    # more workers (other shells or machines) on the same study: only the storage and the name
    sb3-vlog study beta --storage postgresql://user:pass@db-host:5432/studies --study-name maze-beta
    sb3-vlog study plot --study-name maze-beta --figure maze_beta.png
    sb3-vlog study search --env sb3_vlog/Maze-v0 --algo vlog --steps 100000 --n-trials 50 --study-name maze-tpe

``--n-trials`` is the size of the whole study, all workers together (a search only: a beta study's
grid fixes its size); ``--max-trials`` caps the trials of one worker, in both.

Exit status: 0 when every trial this worker ran completed (or was pruned); 1 when some of them
failed (a NaN/inf loss or return, an error: the reasons are in ``sb3-vlog study show``); 2 when
nothing ran because of bad input, an untrusted module or a storage that cannot be used (one line
on stderr names the problem). The env id and the hyperparameters are checked before any trial.
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
import warnings
from collections.abc import Callable
from typing import Any

import optuna
from optuna.trial import FrozenTrial, TrialState

from sb3_vlog.commands.errors import one_line
from sb3_vlog.commands.parsing import (
    add_command,
    add_device,
    add_env,
    add_eval_episodes,
    add_progress,
    add_seeds,
    add_threads,
    method_name,
    removed_option,
    set_command,
    set_threads,
)
from sb3_vlog.registry import get_method, method_names
from sb3_vlog.tune.storage import (
    DEFAULT_GRACE_PERIOD,
    DEFAULT_HEARTBEAT_INTERVAL,
    DEFAULT_STORAGE,
    journal_path,
    make_storage,
    normalize_storage_url,
    redact,
    sqlite_path,
)
from sb3_vlog.tune.study import (
    DEFAULT_BETAS,
    DEFAULT_TARGET_KLS,
    FAIL_REASON_ATTR,
    PLAN_KEY_ATTR,
    PRUNE_REASON_ATTR,
    BetaStudyConfig,
    RunSpec,
    SearchConfig,
    WorkerReport,
    grace_note,
    open_study,
    parse_floats,
    plan_status,
    requeue_failed,
    run_planned_trials,
    run_sampled_trials,
    stored_config,
)

EXIT_NOTES = (
    "Exit status: 0 when every trial this worker ran completed (or was pruned); 1 when some of them failed (a "
    "NaN/inf loss or return, an error: the reasons are in sb3-vlog study show); 2 when nothing ran because of bad "
    "input, an untrusted module or a storage that cannot be used (one line on stderr names the problem)."
)


def vlog_method_names() -> list[str]:
    """The registered methods with a Gaussian latent and a beta: those a beta study can run."""
    return [name for name in method_names() if get_method(name).vlog]


def _add_storage_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--storage",
        default=DEFAULT_STORAGE,
        metavar="URL",
        help="Optuna storage: sqlite:///FILE.db, postgresql://USER:PASS@HOST:PORT/DB or journal:///FILE.log",
    )
    parser.add_argument("--study-name", required=True, metavar="NAME", help="the study's name in the storage")


def _add_worker_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--heartbeat-interval",
        type=int,
        default=DEFAULT_HEARTBEAT_INTERVAL,
        metavar="SECONDS",
        help="seconds between heartbeats of a running trial; 0 disables dead-worker detection",
    )
    parser.add_argument(
        "--grace-period",
        type=int,
        default=DEFAULT_GRACE_PERIOD,
        metavar="SECONDS",
        help="seconds without heartbeat before a RUNNING trial is failed and queued again",
    )
    add_device(parser, what="torch device of this worker")
    add_progress(parser, False, what="each training run")
    add_threads(parser, what="this worker (1: start one worker per core rather than threads that contend)")
    parser.add_argument(
        "--trust-module",
        action="append",
        default=[],
        metavar="NAME",
        help="a module outside sb3_vlog that the study's stored settings may import (its env modules, an env id "
        "'module:Name-v0'); by default workers import only sb3_vlog's own. Trust only studies whose storage you control.",
    )


def _add_run_args(parser: argparse.ArgumentParser, default_seeds: list[int]) -> None:
    add_env(parser, help="Gymnasium env id, e.g. sb3_vlog/Maze-v0 (needed to create the study)", dest="env_id")
    parser.add_argument("--steps", type=int, help="env steps per seed (needed to create the study)")
    add_seeds(parser, default_seeds, what="the seeds each trial trains")
    removed_option(parser, "--first-seed", "--seeds lists the seeds themselves, e.g. --seeds 3-5")
    parser.add_argument(
        "--hp",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="method arguments, e.g. learning_starts=1000 policy_kwargs.hidden_size=64",
    )
    parser.add_argument("--env-kwargs", nargs="*", default=[], metavar="KEY=VALUE", help="keyword arguments of gymnasium.make")
    parser.add_argument(
        "--env-module", nargs="*", default=[], metavar="MODULE", help="modules to import first (they register env ids)"
    )
    parser.add_argument(
        "--metric",
        choices=("final", "auc"),
        default="final",
        help="objective: last evaluation or mean over training",
    )
    parser.add_argument(
        "--eval-freq",
        type=int,
        default=None,
        metavar="STEPS",
        help="env steps between evaluations (default: the runner's, max(steps/200, 5000))",
    )
    add_eval_episodes(parser, help="greedy episodes per evaluation", dest="n_eval_episodes")


def _add_max_trials(parser: argparse.ArgumentParser) -> argparse.Action:
    return parser.add_argument(
        "--max-trials",
        type=int,
        default=None,
        metavar="N",
        help="at most N trials for this worker, then it stops (default: no limit)",
    )


def register(subparsers: Any) -> None:
    """Add the ``study`` command group to ``sb3-vlog``."""
    study = add_command(
        subparsers,
        "study",
        help="Optuna studies: beta sensitivity (Fig. 6), hyperparameter search",
        description="Optuna studies in a shared storage (SQLite, a journal file or PostgreSQL): the beta "
        "sensitivity of the paper's Fig. 6 (beta) and a hyperparameter search for any method (search), run by one "
        "worker or many at once on the same --storage and --study-name; plot and show read a study back. "
        "Needs the tune extra. Run sb3-vlog study SUBCOMMAND --help for each.",
        examples=[
            "sb3-vlog study beta --env sb3_vlog/Maze-v0 --steps 200000 --seeds 0-2 --study-name maze-beta",
            "sb3-vlog study plot --study-name maze-beta --figure maze_beta.png",
            "sb3-vlog study search --env sb3_vlog/Maze-v0 --algo vlog --steps 100000 --n-trials 50 --study-name maze-tpe",
            "sb3-vlog study show --study-name maze-tpe --top 5",
        ],
        notes=EXIT_NOTES,
    )
    commands = study.add_subparsers(dest="study_command", metavar="SUBCOMMAND", help="the sub-command to run")
    commands.required = True

    beta = add_command(
        commands,
        "beta",
        help="fixed-beta grid + adaptive-beta runs (the paper's Fig. 6); start it on many workers at once",
        description="Create or join a beta study and run its queued trials: one trial per grid point (each fixed "
        "beta of --betas, each KL target of --target-kls), each over the seeds of --seeds. The grid fixes the study's size; "
        "every worker takes queued trials until none is left (or --max-trials). To join a study, --storage and "
        "--study-name suffice: its settings come from the storage.",
        examples=[
            "sb3-vlog study beta --env sb3_vlog/Maze-v0 --steps 200000 --seeds 0-2 --study-name maze-beta",
            "# another worker (another shell or machine) on the same study",
            "sb3-vlog study beta --storage postgresql://user:pass@db-host:5432/studies --study-name maze-beta",
            "sb3-vlog study beta --study-name maze-beta --retry-failed --max-trials 2",
        ],
        notes=EXIT_NOTES,
    )
    _add_run_args(beta, default_seeds=[0, 1, 2])
    beta.add_argument(
        "--algo",
        default="vlog",
        metavar="ALGO",
        type=method_name(vlog_method_names, what="VLOG method"),
        help=f"a VLOG method (one with a beta), one of: {', '.join(vlog_method_names())}",
    )
    beta.add_argument(
        "--betas",
        nargs="+",
        default=None,
        metavar="BETA",
        help=f"fixed betas (default: {' '.join(f'{b:g}' for b in DEFAULT_BETAS)})",
    )
    beta.add_argument(
        "--target-kls",
        nargs="*",
        default=None,
        metavar="KL",
        help=f"KL targets of the adaptive runs (default: {' '.join(f'{k:g}' for k in DEFAULT_TARGET_KLS)}; "
        "the option alone: no adaptive runs)",
    )
    _add_storage_args(beta)
    _add_worker_args(beta)
    _add_max_trials(beta)
    # `study search --n-trials` sizes the whole study; a beta study's grid fixes its size
    removed_option(beta, "--n-trials", "a beta study's grid fixes its size; --max-trials N caps this worker's trials")
    beta.add_argument(
        "--no-wait", action="store_true", help="stop when nothing is queued, even while other workers run trials"
    )
    beta.add_argument("--retry-failed", action="store_true", help="queue again the grid points whose trials all failed")
    beta.add_argument("--figure", metavar="PNG", default=None, help="draw the study to this PNG file at the end")
    removed_option(beta, "--plot", "use --figure PNG")
    set_command(beta, _friendly(_beta))

    search = add_command(
        commands,
        "search",
        help="hyperparameter search (TPE + median pruner) for any method",
        description="Create or join a search study and run trials until the study holds --n-trials finished "
        "trials, all workers together (or this worker has run --max-trials). Each trial samples the method's "
        "hyperparameters (--hp fixes some), trains over the seeds of --seeds and reports its evaluations to the pruner.",
        examples=[
            "sb3-vlog study search --env sb3_vlog/Maze-v0 --algo vlog --steps 100000 --n-trials 50 --study-name maze-tpe",
            "# another worker on the same study, at most 10 trials",
            "sb3-vlog study search --study-name maze-tpe --max-trials 10",
            "sb3-vlog study search --env sb3_vlog/Maze-v0 --algo baseline --steps 100000 --sampler random "
            "--pruner none --study-name maze-random",
        ],
        notes=EXIT_NOTES,
    )
    _add_run_args(search, default_seeds=[0])
    search.add_argument(
        "--algo",
        default="vlog",
        metavar="ALGO",
        type=method_name(),
        help=f"the method, one of: {', '.join(method_names())}",
    )
    search.add_argument("--teacher", default=None, metavar="PATH", help="a trained OracleDQN model .zip (the opd method)")
    search.add_argument(
        "--n-trials",
        type=int,
        default=None,
        metavar="N",
        help="finished trials of the whole study, all workers together (default: 20; set when the study is created)",
    )
    _add_max_trials(search)
    search.add_argument("--sampler", choices=("tpe", "random"), default="tpe", help="how trials pick their hyperparameters")
    search.add_argument("--sampler-seed", type=int, default=None, metavar="SEED", help="seed of this worker's sampler")
    search.add_argument(
        "--pruner", choices=("median", "none"), default="median", help="stop trials below the median early, or never"
    )
    search.add_argument(
        "--n-startup-trials",
        type=int,
        default=5,
        metavar="N",
        help="trials before TPE models the results and the pruner prunes",
    )
    search.add_argument(
        "--n-warmup-steps",
        type=int,
        default=None,
        metavar="STEPS",
        help="env steps before a trial can be pruned (default: steps/3)",
    )
    _add_storage_args(search)
    _add_worker_args(search)
    set_command(search, _friendly(_search))

    plot = add_command(
        commands,
        "plot",
        help="draw a beta study to PNG (return vs fixed beta, adaptive runs as bands)",
        description="Read a beta study from its storage and draw the paper's Fig. 6: the mean return (± SEM over "
        "seeds) of each fixed beta, and each adaptive run as a band at its final beta; prints the points too. "
        "Reads the storage only: it never creates one.",
        examples=[
            "sb3-vlog study plot --study-name maze-beta",
            "sb3-vlog study plot --storage journal:///studies.log --study-name maze-beta --figure fig6.png --title Maze",
        ],
        notes="Exit status: 0 when the PNG is written; 2 when the storage or the study does not exist or cannot be "
        "read (one line on stderr names the problem).",
    )
    _add_storage_args(plot)
    plot.add_argument("--figure", default=None, metavar="PNG", help="the PNG file to write (default: STUDY_NAME.png)")
    removed_option(plot, "--out", "the figure's file is --figure PNG (--out is a directory in every command)")
    plot.add_argument("--title", default=None, help="the figure title (default: the study's env and method)")
    set_command(plot, _friendly(_plot))

    show = add_command(
        commands,
        "show",
        help="print a study's trials",
        description="Print a study from its storage: for a beta study, the return of each grid point over its "
        "seeds; for a search, the trial counts by state and the best trials with their hyperparameters. Reads the "
        "storage only: it never creates one.",
        examples=[
            "sb3-vlog study show --study-name maze-beta",
            "sb3-vlog study show --storage sqlite:///studies.db --study-name maze-tpe --top 20",
        ],
        notes="Exit status: 0 on success; 2 when the storage or the study does not exist or cannot be read (one "
        "line on stderr names the problem).",
    )
    _add_storage_args(show)
    show.add_argument("--top", type=int, default=10, metavar="N", help="best trials to list for a search")
    set_command(show, _friendly(_show))


def _load(study_name: str, storage: Any) -> optuna.Study:
    try:
        return optuna.load_study(study_name=study_name, storage=storage)
    except KeyError:
        raise ValueError(
            f"study {study_name!r} does not exist in this storage; give --env and --steps to create it."
        ) from None


def _storage_errors() -> tuple[type[BaseException], ...]:
    errors: list[type[BaseException]] = [optuna.exceptions.StorageInternalError]
    try:
        import sqlalchemy.exc

        errors.append(sqlalchemy.exc.SQLAlchemyError)
    except ImportError:  # pragma: no cover - optuna depends on sqlalchemy
        pass
    return tuple(errors)


def _friendly(func: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    """
    An unusable storage becomes an error naming it, with any password hidden; ``sb3-vlog`` prints it
    as one line with exit status 2, as it does bad input or an untrusted module
    (see :mod:`sb3_vlog.commands.errors`).
    """

    @functools.wraps(func)
    def call(args: argparse.Namespace) -> int:
        try:
            return int(func(args) or 0)
        except _storage_errors() as err:
            where = redact(str(getattr(args, "storage", "")))
            cause = err.__cause__ or err.__context__  # optuna's own message is generic: name the database's
            detail = one_line(err) if cause is None else f"{one_line(err)} ({one_line(cause)})"
            raise ValueError(f"the storage {where} cannot be used: {redact(detail)}") from err

    return call


def _existing_storage(args: argparse.Namespace) -> Any:
    """The storage of a command that only reads (``show``, ``plot``): a missing file is an error, never created."""
    url = normalize_storage_url(args.storage)
    path = journal_path(url)
    if path is None:
        path = sqlite_path(url)
    if path is not None and (path in ("", ":memory:") or not os.path.isfile(path)):
        raise ValueError(
            f"no study storage at {path or url!r} (--storage {args.storage}); this command only reads a storage and "
            "does not create one. Check the path, or create a study with `sb3-vlog study beta|search --env ... --steps ...`."
        )
    return make_storage(args.storage, None, None)


def _trusted(args: argparse.Namespace) -> list[str]:
    """Modules the user trusts: ``--trust-module``, and the ``--env-module`` given on this command line."""
    return [*args.trust_module, *args.env_module]


def _failed_trials(failed: list[FrozenTrial], ran: int) -> int:
    """Exit status 1 with one line when trials this worker ran failed, else 0."""
    if not failed:
        return 0
    first = failed[0]
    name = first.user_attrs.get(PLAN_KEY_ATTR) or f"trial {first.number}"
    reason = first.user_attrs.get(FAIL_REASON_ATTR, "no reason recorded")
    print(
        f"sb3-vlog study: error: {len(failed)} of the {ran} trial(s) this worker ran FAILED (first: trial {first.number} "
        f"[{name}]: {one_line(Exception(reason))}); `sb3-vlog study show` lists every reason.",
        file=sys.stderr,
    )
    return 1


def _storage(args: argparse.Namespace) -> Any:
    return make_storage(args.storage, getattr(args, "heartbeat_interval", None), getattr(args, "grace_period", None))


def _quiet_optuna() -> None:
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    warnings.filterwarnings("ignore", category=FutureWarning, module="optuna")


def _creating(args: argparse.Namespace) -> bool:
    if args.env_id is None and args.steps is None:
        return False
    if args.env_id is None or args.steps is None:
        raise ValueError("creating a study needs both --env and --steps (to join one, give neither).")
    return True


def _trial_line(trial: FrozenTrial) -> str:
    attrs = trial.user_attrs
    name = attrs.get(PLAN_KEY_ATTR) or ", ".join(
        f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in trial.params.items()
    )
    if trial.state == TrialState.COMPLETE:
        extra = ""
        if attrs.get("final_beta") is not None:
            extra = f", final beta {attrs['final_beta']:.3g}, KL {attrs.get('final_kl') or float('nan'):.3g}"
        return (
            f"trial {trial.number} [{name}] COMPLETE: final {attrs.get('final_return', float('nan')):.4g}, "
            f"AUC {attrs.get('auc_return', float('nan')):.4g}{extra} ({attrs.get('wall_time_s', 0):.0f} s)"
        )
    reason = attrs.get(FAIL_REASON_ATTR) or attrs.get(PRUNE_REASON_ATTR) or ""
    return f"trial {trial.number} [{name}] {trial.state.name}: {reason}"


def _print_report(report: WorkerReport) -> None:
    states = ", ".join(f"{n} {s}" for s, n in sorted(report.states.items())) or "no trial"
    print(f"this worker ran {states}; {report.note}.")
    if report.requeued:
        print(f"queued again the trials of dead workers: {report.requeued}")


def _run_settings(args: argparse.Namespace) -> dict[str, Any]:
    """The run settings shared by beta studies and searches (env, method, budget, seeds, evaluation)."""
    return dict(
        env_id=args.env_id,
        algo=args.algo,
        steps=args.steps,
        seeds=list(args.seeds),
        hyperparams=list(args.hp),
        env_kwargs=list(args.env_kwargs),
        metric=args.metric,
        eval_freq=args.eval_freq,
        n_eval_episodes=args.n_eval_episodes,
    )


def _beta(args: argparse.Namespace) -> int:
    from tqdm.auto import tqdm

    from sb3_vlog.tune.checks import check_runnable
    from sb3_vlog.tune.objective import BetaObjective
    from sb3_vlog.tune.plotting import beta_study_points, format_points, plot_beta_study

    _quiet_optuna()
    set_threads(args.threads)
    config = None
    if _creating(args):
        config = BetaStudyConfig(
            **_run_settings(args),
            env_modules=list(args.env_module),
            betas=parse_floats(args.betas, "--betas") if args.betas is not None else list(DEFAULT_BETAS),
            target_kls=parse_floats(args.target_kls, "--target-kls")
            if args.target_kls is not None
            else list(DEFAULT_TARGET_KLS),
        )
        config.validate()
        check_runnable(config, _trusted(args))  # before the study exists: a bad setting never binds its name
    storage = _storage(args)
    study, stored, created = open_study(storage, args.study_name, config, "beta")
    assert isinstance(stored, BetaStudyConfig)
    if not created:
        check_runnable(stored, _trusted(args))  # the stored settings, before any trial of this worker
    plan = stored.plan()
    where = redact(normalize_storage_url(args.storage))
    print(
        f"{'created' if created else 'joined'} beta study {args.study_name!r} in {where}: {len(plan)} grid points x "
        f"{len(stored.seeds)} seeds of {stored.steps:,} steps on {stored.env_id} ({grace_note(storage)})"
    )
    if args.retry_failed:
        again = requeue_failed(study, stored)
        print(f"queued again {len(again)} failed grid point(s): {again}")
    keys = {s["key"] for s in plan}

    def finished() -> int:
        return sum(state in ("COMPLETE", "FAIL", "PRUNED") for key, state in plan_status(study, stored).items() if key in keys)

    failed: list[FrozenTrial] = []
    with tqdm(total=len(plan), initial=finished(), desc=args.study_name, unit="trial", dynamic_ncols=True) as bar:

        def on_trial(trial: FrozenTrial) -> None:
            if trial.state == TrialState.FAIL:
                failed.append(trial)
            bar.write(_trial_line(trial))
            bar.n = finished()
            bar.refresh()

        objective = BetaObjective(stored, device=args.device, progress_bar=args.progress)
        report = run_planned_trials(study, objective, n_trials=args.max_trials, wait=not args.no_wait, on_trial=on_trial)
    _print_report(report)
    print(format_points(beta_study_points(study)))
    if args.figure:
        try:
            print(f"wrote {plot_beta_study(study, args.figure)}")
        except ValueError as err:
            print(f"no plot: {err}", file=sys.stderr)
    return _failed_trials(failed, report.ran)


def _search(args: argparse.Namespace) -> int:
    from tqdm.auto import tqdm

    from sb3_vlog.tune.checks import check_runnable
    from sb3_vlog.tune.objective import SearchObjective
    from sb3_vlog.tune.study import count_finished

    _quiet_optuna()
    set_threads(args.threads)
    config = None
    if _creating(args):
        config = SearchConfig(
            **_run_settings(args),
            teacher=args.teacher,
            env_modules=list(args.env_module),
            n_trials=args.n_trials if args.n_trials is not None else 20,
            sampler=args.sampler,
            pruner=args.pruner,
            n_startup_trials=args.n_startup_trials,
            n_warmup_steps=args.n_warmup_steps,
        )
        config.validate()
        check_runnable(config, _trusted(args))  # before the study exists: a bad setting never binds its name
    storage = _storage(args)
    # the sampler and pruner of this worker follow the study's stored config
    probe: RunSpec | None = config
    if probe is None:
        probe = stored_config(_load(args.study_name, storage))
    if not isinstance(probe, SearchConfig):
        raise ValueError(f"study {args.study_name!r} is not a search study made by `sb3-vlog study search`.")
    study, stored, created = open_study(
        storage, args.study_name, config, "search", sampler=probe.make_sampler(args.sampler_seed), pruner=probe.make_pruner()
    )
    assert isinstance(stored, SearchConfig)
    if not created:
        check_runnable(stored, _trusted(args))  # the stored settings, before any trial of this worker
    objective = SearchObjective(stored, device=args.device, progress_bar=args.progress)
    where = redact(normalize_storage_url(args.storage))
    print(
        f"{'created' if created else 'joined'} search study {args.study_name!r} in {where}: "
        f"{stored.algo} on {stored.env_id}, {stored.n_trials} trials of {len(stored.seeds)} seed(s) x {stored.steps:,} steps "
        f"({grace_note(storage)})"
    )
    if objective.note:
        print(objective.note)
    failed: list[FrozenTrial] = []
    with tqdm(
        total=stored.n_trials, initial=count_finished(study), desc=args.study_name, unit="trial", dynamic_ncols=True
    ) as bar:

        def on_trial(trial: FrozenTrial) -> None:
            if trial.state == TrialState.FAIL:
                failed.append(trial)
            bar.write(_trial_line(trial))
            bar.n = min(count_finished(study), stored.n_trials)
            bar.refresh()

        report = run_sampled_trials(study, objective, stored.n_trials, max_trials=args.max_trials, on_trial=on_trial)
    _print_report(report)
    _print_search(study, top=5)
    return _failed_trials(failed, report.ran)


def _print_search(study: optuna.Study, top: int) -> None:
    complete = [t for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))]
    counts = {s.name: len(study.get_trials(deepcopy=False, states=(s,))) for s in TrialState}
    print("trials: " + ", ".join(f"{n} {s}" for s, n in counts.items() if n))
    for trial in sorted(complete, key=lambda t: t.value if t.value is not None else float("-inf"), reverse=True)[:top]:
        params = ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in trial.params.items())
        overridden = trial.user_attrs.get("overridden_by_hp")
        note = f"  (sampled; --hp set {', '.join(overridden)})" if overridden else ""
        print(f"  trial {trial.number}: {trial.value:.4g}  {params}{note}")


def _plot(args: argparse.Namespace) -> int:
    from sb3_vlog.tune.plotting import beta_study_points, format_points, plot_beta_study

    _quiet_optuna()
    study = _load(args.study_name, _existing_storage(args))
    print(format_points(beta_study_points(study)))
    out = plot_beta_study(study, args.figure or f"{args.study_name}.png", title=args.title)
    print(f"wrote {out}")
    return 0


def _show(args: argparse.Namespace) -> int:
    from sb3_vlog.tune.plotting import beta_study_points, format_points

    _quiet_optuna()
    study = _load(args.study_name, _existing_storage(args))
    config = stored_config(study)
    if isinstance(config, BetaStudyConfig):
        print(format_points(beta_study_points(study)))
    else:
        _print_search(study, top=args.top)
    return 0
