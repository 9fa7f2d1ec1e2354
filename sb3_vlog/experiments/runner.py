"""One training run of one method on one env and seed, with the paper's defaults and evaluation.

A run directory holds::

    config.json          what was run (env, method, seed, steps, the hyperparameters given and
                         every setting the model was built with, package versions)
    monitor.csv          training episodes (SB3 Monitor)
    evaluations.npz      periodic evaluations (SB3 EvalCallback: timesteps, results, successes)
    tb/                  TensorBoard logs
    model.zip            the final model
    result.json          the summary (final and area-under-curve return, final beta and KL)
"""

from __future__ import annotations

import contextlib
import inspect
import json
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.utils import get_device
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_vlog.common.save_util import write_json
from sb3_vlog.common.settings import merge, to_json_value
from sb3_vlog.experiments.checkpoint import (
    CHECKPOINT_DIRS,
    RunCheckpoint,
    earlier_training_time,
    load_checkpoint_model,
    load_checkpoint_state,
    reopen_monitor_csv,
    restore_env_state,
    set_rng_state,
    truncate_monitor_csv,
)
from sb3_vlog.experiments.evaluation import (
    ALL_PROTOCOLS,
    PROTOCOL_PREFIX,
    PaperEvalCallback,
    eval_protocols,
    make_eval_vec_env,
    paper_eval_freq,
)
from sb3_vlog.experiments.run_lock import RUN_LOCK_FILE, RunLock
from sb3_vlog.experiments.train_log import TrainStatsLog
from sb3_vlog.registry import env_defaults, get_method


@dataclass
class ExperimentResult:
    """
    The summary of a run.

    :param env_id: the env
    :param algo: the method name
    :param seed: the seed
    :param steps: env steps trained
    :param timesteps: env steps at each evaluation
    :param mean_returns: mean evaluation return at each evaluation
    :param success_rates: success rate at each evaluation (envs that report ``is_success``), else empty
    :param final_return: the last evaluation's mean return
    :param auc_return: the mean of the evaluation returns over training (area under the curve / length)
    :param final_beta: beta at the end (VLOG methods), else None
    :param final_kl: the last logged KL (VLOG methods), else None
    :param wall_time_s: seconds the run trained, over all its sessions: a resumed run adds this session
        to the earlier ones up to the checkpoint it resumed from (what an interrupted session did after
        its last checkpoint was redone, and counts once)
    :param out_dir: where the run was written (None: nothing written)
    :param eps_success_rates: success rate of the epsilon-greedy evaluation episodes
    :param eval_wall_time_s: seconds spent in evaluations
    :param completed: whether the run reached its budget (False: stopped early, e.g. by a callback)
    """

    env_id: str
    algo: str
    seed: int
    steps: int
    timesteps: list[int]
    mean_returns: list[float]
    success_rates: list[float]
    final_return: float
    auc_return: float
    final_beta: float | None
    final_kl: float | None
    wall_time_s: float
    out_dir: str | None
    eps_success_rates: list[float] = field(default_factory=list)
    eval_wall_time_s: float = 0.0
    completed: bool = True


def default_eval_freq(steps: int) -> int:
    """A study's evaluation interval: the paper's ``max(T / 200, 5000)``, but at least 10 evaluations in a short run."""
    return max(1, min(paper_eval_freq(steps), steps // 10))


def make_env(
    env_id: str,
    env_kwargs: dict[str, Any] | None = None,
    monitor_path: str | None = None,
    override_existing: bool = True,
) -> Monitor:
    """
    ``gymnasium.make`` after registering sb3_vlog's envs, wrapped in SB3's Monitor.

    :param override_existing: start ``monitor_path`` afresh (``False``: append, for a resumed run)
    """
    if env_id.startswith("sb3_vlog/"):
        import sb3_vlog.envs  # noqa: F401  (registers the ids)
    env = gym.make(env_id, **(env_kwargs or {}))
    return Monitor(env, filename=monitor_path, info_keywords=(), override_existing=override_existing)


def build_model(
    env_id: str,
    algo: str,
    env: gym.Env | DummyVecEnv,
    seed: int,
    hyperparams: dict[str, Any] | None = None,
    teacher: str | None = None,
    tensorboard_log: str | None = None,
    verbose: int = 0,
    device: str = "auto",
) -> BaseAlgorithm:
    """
    A model of method ``algo`` with the paper's defaults for ``env_id``, overridden by ``hyperparams``.

    :raises ValueError: for an unknown method, or OPD without a teacher
    """
    spec = get_method(algo)
    params = merge({"policy_kwargs": merge(env_defaults(env_id), spec.policy_kwargs)}, hyperparams or {})
    if spec.needs_teacher:
        if teacher is None:
            raise ValueError(f"method {algo!r} distils from a trained Oracle model: pass --teacher PATH (an OracleDQN .zip).")
        params["teacher"] = teacher
    elif teacher is not None:
        raise ValueError(f"--teacher is only used by the opd method, not {algo!r}.")
    return spec.algo_class(
        "MultiInputPolicy", env, seed=seed, tensorboard_log=tensorboard_log, verbose=verbose, device=device, **params
    )


_NOT_SETTINGS = frozenset({"self", "policy", "env", "tensorboard_log", "verbose", "device", "seed", "_init_setup_model"})


def resolved_settings(model: BaseAlgorithm) -> dict[str, Any]:
    """
    Every setting ``model`` was built with, as plain JSON values: each argument of its class's
    constructor that it keeps as an attribute (defaults included, so a run says what it ran even
    when a package default changes later), and its optimizer's class and arguments (e.g. Adam's
    ``eps``).

    :param model: a built model
    :return: ``{"hyperparams": {...}, "optimizer": {"class": ..., **arguments}}``
    """
    names = [name for name in inspect.signature(type(model).__init__).parameters if name not in _NOT_SETTINGS]
    settings = {name: to_json_value(getattr(model, name)) for name in names if hasattr(model, name)}
    optimizer = getattr(model.policy, "optimizer", None)
    described: dict[str, Any] = {}
    if optimizer is not None:
        described = {"class": type(optimizer).__name__, **to_json_value(dict(optimizer.defaults))}
    return {"hyperparams": settings, "optimizer": described}


def package_versions() -> dict[str, str]:
    """The versions of sb3_vlog, Stable-Baselines3, PyTorch, Gymnasium and NumPy in this process."""
    import stable_baselines3
    import torch

    from sb3_vlog.version import __version__

    return {
        "sb3_vlog": __version__,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "gymnasium": gym.__version__,
        "numpy": np.__version__,
    }


def run_experiment(
    env_id: str,
    algo: str,
    seed: int = 0,
    steps: int = 100_000,
    out_dir: str | Path | None = None,
    hyperparams: dict[str, Any] | None = None,
    env_kwargs: dict[str, Any] | None = None,
    teacher: str | None = None,
    eval_freq: int | None = None,
    n_eval_episodes: int = 10,
    progress_bar: bool = False,
    verbose: int = 0,
    device: str = "auto",
    callbacks: Sequence[BaseCallback] = (),
    evaluate: bool = True,
    checkpoint_freq: int | None = None,
    resume: bool = False,
    trusted_modules: Iterable[str] = (),
) -> ExperimentResult:
    """
    Train ``algo`` on ``env_id`` for ``steps`` env steps with the paper's evaluation protocol.

    The replay buffer holds the whole run (``buffer_size = steps``) unless ``hyperparams`` sets it.

    :param env_id: a Gymnasium id (``sb3_vlog/...`` ids are registered automatically)
    :param algo: a method name (see ``sb3_vlog.registry.METHODS``)
    :param seed: seed of the model and the envs (the evaluation envs get ``seed + 10_000 + ...``)
    :param steps: the training budget in env steps
    :param out_dir: where to write the run (see the module docstring); ``None`` writes nothing
    :param hyperparams: overrides of the algorithm's arguments (``policy_kwargs`` merged key by key)
    :param env_kwargs: keyword arguments of ``gymnasium.make``
    :param teacher: path of a trained OracleDQN (the opd method)
    :param eval_freq: env steps between evaluations (default: the paper's ``max(steps / 200, 5000)``);
        one more evaluation runs at the end of training
    :param n_eval_episodes: greedy episodes per evaluation, and as many epsilon-greedy ones (10 as
        in the paper), run side by side on a VecEnv of that many envs
    :param progress_bar: show SB3's progress bar
    :param verbose: SB3 verbosity
    :param device: torch device
    :param callbacks: more callbacks (e.g. a study's pruning callback)
    :param evaluate: run the evaluations (a study that evaluates with its own callback turns them off)
    :param checkpoint_freq: env steps between checkpoints (needs ``out_dir``; default: every
        evaluation interval when ``out_dir`` is given); ``0`` writes none
    :param resume: continue the run in ``out_dir`` from its checkpoint (see
        :func:`~sb3_vlog.experiments.runner.resume_experiment`)
    :param trusted_modules: with ``resume``: modules outside sb3_vlog whose classes the checkpoint's
        files may name (``--trust-module``; the files are read without running code from them)
    :return: the run's summary
    """
    start = time.perf_counter()
    out, freq, checkpoint_freq = _check_run(steps, seed, device, out_dir, resume, eval_freq, checkpoint_freq)
    with _run_folder(out, resume) as started:
        run = _prepare_run(
            env_id,
            algo,
            seed,
            steps,
            out,
            hyperparams,
            env_kwargs,
            teacher,
            freq,
            n_eval_episodes,
            verbose,
            device,
            evaluate,
            checkpoint_freq,
            resume,
            start,
            tuple(trusted_modules),
        )
        run.continue_files()
        started.append(True)
        remaining = steps - run.model.num_timesteps
        if remaining > 0:
            run.model.learn(
                remaining,
                callback=CallbackList([*run.callbacks, *callbacks]),
                progress_bar=progress_bar,
                tb_log_name=algo,
                reset_num_timesteps=run.fresh,
            )
        return _finish_run(run)


def _check_run(
    steps: int,
    seed: int,
    device: str,
    out_dir: str | Path | None,
    resume: bool,
    eval_freq: int | None,
    checkpoint_freq: int | None,
) -> tuple[Path | None, int, int]:
    """
    Refuse the arguments a run could only fail on later, before anything is made.

    :return: the run directory, the evaluation interval and the checkpoint interval
    """
    if steps < 1:
        raise ValueError(f"steps must be >= 1 env step, got {steps}.")
    check_run_arguments(seed, device)
    out = Path(out_dir) if out_dir is not None else None
    if resume and out is None:
        raise ValueError("resume=True needs the run's out_dir.")
    freq = eval_freq or paper_eval_freq(steps)
    if checkpoint_freq is None:
        checkpoint_freq = freq if out is not None else 0
    if checkpoint_freq and out is None:
        raise ValueError("checkpoints need an out_dir.")
    return out, freq, checkpoint_freq


@contextlib.contextmanager
def _run_folder(out: Path | None, resume: bool) -> Iterator[list[bool]]:
    """
    Make ``out`` and hold its lock (:class:`~sb3_vlog.experiments.run_lock.RunLock`) within the block
    (``None``: nothing to make or lock). The block appends to the list it gets once training begins:
    a fresh run that fails before that removes what it made (its files, the lock file, the directories).
    """
    started: list[bool] = []
    if out is None:
        yield started
        return
    created = [p for p in (out, *out.parents) if not p.exists()]  # what a failed start removes again
    out.mkdir(parents=True, exist_ok=True)
    lock = RunLock(out)
    try:
        lock.acquire()
    except BaseException:
        _remove_created(created)
        raise
    try:
        yield started
    except BaseException:
        if not resume and not started:  # a fresh run that failed before training leaves nothing
            remove_run_files(out)
            lock.release()
            (out / RUN_LOCK_FILE).unlink(missing_ok=True)
            _remove_created(created)
        raise
    finally:
        lock.release()


RUN_FILES = (
    "config.json",
    "monitor.csv",
    "evaluations.npz",
    "train_stats.csv",
    "model.zip",
    "result.json",
)
"""The files a run writes into its directory."""
RUN_DIRS = ("tb", *CHECKPOINT_DIRS)
"""The directories a run writes into its directory."""


def remove_run_files(out: Path) -> None:
    """Remove the files and directories of a run (and only those) from ``out``."""
    import shutil

    for name in RUN_FILES:
        (out / name).unlink(missing_ok=True)
    (out / "evaluations.tmp.npz").unlink(missing_ok=True)
    for name in RUN_DIRS:
        shutil.rmtree(out / name, ignore_errors=True)


def check_run_arguments(seed: int, device: str) -> None:
    """
    Refuse a seed or a device that a run could only fail on later (after making its directory).

    :raises ValueError: naming the argument
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or not 0 <= int(seed) < 2**32:
        raise ValueError(f"seed must be an integer in [0, 2**32 - 1] (NumPy's seeds), got {seed!r}.")
    try:
        get_device(device)  # SB3's reading: "auto" is the GPU if there is one
    except (RuntimeError, TypeError) as err:
        raise ValueError(f"device {device!r} is not a torch device (auto, cpu, cuda or cuda:N): {err}") from None


def _remove_created(created: list[Path]) -> None:
    """Remove the directories a failed start made (innermost first), if they are empty."""
    for path in created:
        try:
            path.rmdir()
        except OSError:
            return


def _no_files_to_continue() -> None:
    """A fresh run's :attr:`_Run.continue_files`: it has none."""


@dataclass
class _Run:
    """
    A run set up by :func:`_prepare_run`: its model, envs and callbacks, before training.

    ``continue_files`` changes a resumed run's files for its next session (cuts ``monitor.csv`` and
    ``train_stats.csv`` back to the checkpoint, writes an extended budget into ``config.json``):
    called once every file of the run (of every run of a seed batch) has been read.
    """

    env_id: str
    algo: str
    seed: int
    steps: int
    out: Path | None
    model: BaseAlgorithm
    train_env: DummyVecEnv
    eval_env: DummyVecEnv
    evaluation: PaperEvalCallback
    callbacks: list[BaseCallback]
    fresh: bool
    start: float
    earlier_wall_s: float
    continue_files: Callable[[], None] = _no_files_to_continue


def _prepare_run(
    env_id: str,
    algo: str,
    seed: int,
    steps: int,
    out: Path | None,
    hyperparams: dict[str, Any] | None,
    env_kwargs: dict[str, Any] | None,
    teacher: str | None,
    freq: int,
    n_eval_episodes: int,
    verbose: int,
    device: str,
    evaluate: bool,
    checkpoint_freq: int,
    resume: bool,
    start: float,
    trusted_modules: tuple[str, ...] = (),
) -> _Run:
    """
    Everything of :func:`run_experiment` before ``learn`` (arguments checked by :func:`_check_run`,
    run directory locked): the config, envs, model and callbacks. A resumed run reads its whole
    checkpoint here and changes none of its files (see :attr:`_Run.continue_files`).
    """
    hyperparams = dict(hyperparams or {})
    off_policy = issubclass(get_method(algo).algo_class, OffPolicyAlgorithm)
    if off_policy:
        hyperparams.setdefault("buffer_size", steps)  # the paper's replay holds the whole run
    checkpoint_state = load_checkpoint_state(out, trusted_modules) if resume and out is not None else None

    monitor_path = str(out / "monitor.csv") if out is not None else None
    # a resumed run reads its whole checkpoint before it touches a file of the run (monitor.csv is cut after)
    env = make_env(env_id, env_kwargs, monitor_path if checkpoint_state is None else None)
    train_env = DummyVecEnv([lambda: env])
    if checkpoint_state is None:
        train_env.seed(seed)
    eval_env = make_eval_vec_env(lambda: make_env(env_id, env_kwargs), n_eval_episodes)
    tb = str(out / "tb") if out is not None else None
    config: dict[str, Any] = {}
    if checkpoint_state is None:
        model = build_model(env_id, algo, train_env, seed, hyperparams, teacher, tb, verbose, device)
    else:
        assert out is not None
        model = load_checkpoint_model(out, get_method(algo).algo_class, train_env, device, trusted_modules)
        restore_env_state(env, checkpoint_state)
        set_rng_state(model, checkpoint_state["rng"])
        config = read_run_config(out)
    if checkpoint_state is None:
        protocols = eval_protocols(model)
    else:  # those the run was evaluated with (a checkpoint written before "prior_mean" existed has two)
        history = checkpoint_state["evaluation"]["history"]
        protocols = tuple(p for p in ALL_PROTOCOLS if f"{PROTOCOL_PREFIX[p]}results" in history)
    if out is not None and checkpoint_state is None:
        config = dict(
            env_id=env_id,
            algo=algo,
            seed=seed,
            steps=steps,
            hyperparams=hyperparams,
            env_kwargs=env_kwargs or {},
            teacher=teacher,
            eval_freq=freq,
            n_eval_episodes=n_eval_episodes,
            checkpoint_freq=checkpoint_freq,
            eval_protocols=list(protocols),
            resolved=resolved_settings(model),  # what the defaults of the day were; a resume reads none of it
            versions=package_versions(),
        )
        write_json(out / "config.json", to_json_value(config))

    evaluation = PaperEvalCallback(
        eval_env, freq, seed=seed + 10_000, log_path=out, protocols=protocols, total_timesteps=steps
    )
    run_callbacks: list[BaseCallback] = [evaluation] if evaluate else []
    stats = TrainStatsLog(out / "train_stats.csv", every=max(1, min(freq, 10_000))) if out is not None else None
    if stats is not None:
        run_callbacks.append(stats)
    earlier_wall_s = earlier_training_time(out, checkpoint_state) if checkpoint_state is not None else 0.0
    checkpoint = (
        RunCheckpoint(out, checkpoint_freq, evaluation, started=start, earlier_wall_s=earlier_wall_s)
        if checkpoint_freq and out is not None
        else None
    )
    if checkpoint is not None:
        run_callbacks.append(checkpoint)
    run = _Run(
        env_id,
        algo,
        seed,
        steps,
        out,
        model,
        train_env,
        eval_env,
        evaluation,
        run_callbacks,
        checkpoint_state is None,
        start,
        earlier_wall_s,
    )
    if checkpoint_state is not None:
        evaluation.load_state(checkpoint_state["evaluation"])
        if checkpoint is not None:
            checkpoint.next_checkpoint = checkpoint_state["next_checkpoint"]
        assert out is not None and monitor_path is not None
        state, path, run_dir, at = checkpoint_state, monitor_path, out, model.num_timesteps

        def continue_files() -> None:
            truncate_monitor_csv(path, state["monitor_rows"])
            reopen_monitor_csv(env, path)
            if config["steps"] != steps:  # resume_experiment(steps=...) extended the budget
                write_json(run_dir / "config.json", {**config, "steps": steps})
            if stats is not None:
                stats.resume_at(at)

        run.continue_files = continue_files
    return run


def _finish_run(run: _Run) -> ExperimentResult:
    """The summary of a trained run; a completed run also writes ``model.zip`` and ``result.json``."""
    env_id, algo, seed, steps, out, model = run.env_id, run.algo, run.seed, run.steps, run.out, run.model
    evaluation, train_env, eval_env, start, earlier_wall_s = (
        run.evaluation,
        run.train_env,
        run.eval_env,
        run.start,
        run.earlier_wall_s,
    )
    timesteps = [int(t) for t in evaluation.history["timesteps"]]
    returns = evaluation.mean_curve("results")
    successes = evaluation.mean_curve("successes")
    train_stats = getattr(model, "last_train_stats", {})
    result = ExperimentResult(
        env_id=env_id,
        algo=algo,
        seed=seed,
        steps=steps,
        timesteps=timesteps,
        mean_returns=returns,
        success_rates=successes,
        final_return=returns[-1] if returns else float("nan"),
        auc_return=float(np.mean(returns)) if returns else float("nan"),
        final_beta=float(model.beta) if hasattr(model, "beta") else None,
        final_kl=float(train_stats["kl"]) if "kl" in train_stats else None,
        wall_time_s=earlier_wall_s + time.perf_counter() - start,
        out_dir=str(out) if out is not None else None,
        eps_success_rates=evaluation.mean_curve("eps_successes"),
        eval_wall_time_s=float(np.sum(evaluation.history["eval_wall_s"])),
        completed=model.num_timesteps >= steps,
    )
    if out is not None and result.completed:
        model.save(out / "model.zip")
        write_json(out / "result.json", asdict(result))
    train_env.close()
    eval_env.close()
    return result


def run_seed_batch(
    env_id: str,
    algo: str,
    seeds: Sequence[int],
    steps: int,
    out_dirs: Sequence[str | Path],
    hyperparams: dict[str, Any] | None = None,
    env_kwargs: dict[str, Any] | None = None,
    eval_freq: int | None = None,
    n_eval_episodes: int = 10,
    verbose: int = 0,
    device: str = "auto",
    callbacks: Sequence[Sequence[BaseCallback]] = (),
    evaluate: bool = True,
    checkpoint_freq: int | None = None,
    resume: bool = False,
    trusted_modules: Iterable[str] = (),
) -> list[ExperimentResult]:
    """
    Train ``algo`` on ``env_id`` for each of ``seeds`` in one process, as one
    :class:`~sb3_vlog.common.seed_batch.SeedBatch` (the K networks stacked, one batched forward and
    backward pass for all), each seed writing the run directory :func:`run_experiment` writes for it
    (config, monitor, evaluations, train stats, checkpoints, model, result), loadable by its class.

    Each seed's env, model and evaluation are seeded as its own run, and it draws from its own
    random streams; its result's ``wall_time_s`` is the batch's. A checkpointed batch resumes
    (``resume=True``) from its seeds' checkpoints, which must be at the same env step.

    The K run directories are handled as :func:`run_experiment` handles one: each is locked for the
    whole batch, a fresh batch that fails while starting removes what it made in all of them, and a
    resumed batch reads every checkpoint of its K runs before it changes a file of any.

    :param seeds: the K seeds
    :param out_dirs: one run directory per seed
    :param callbacks: more callbacks, one sequence per seed (e.g. progress reports)
    :param resume: continue the K runs from their checkpoints
    :param trusted_modules: with ``resume``: modules outside sb3_vlog whose classes the checkpoints
        may name (see :func:`resume_experiment`)
    :return: one summary per seed, in order
    :raises ValueError: for a method or settings the seed batch cannot run (one line: why), or
        ``out_dirs`` that do not match ``seeds``
    """
    from sb3_vlog.common.seed_batch import SEED_BATCH_ATTR, SeedBatch, SeedStreams

    start = time.perf_counter()
    algo_class = get_method(algo).algo_class
    if not algo_class.__dict__.get(SEED_BATCH_ATTR, False):
        raise ValueError(
            f"--seed-batch runs vlog, vlog-no-oracle and baseline only, not {algo!r} ({algo_class.__name__} has its own "
            "update that the batch has not been shown to reproduce); train its seeds as separate runs."
        )
    if len(out_dirs) != len(seeds) or len(seeds) < 1:
        raise ValueError(f"run_seed_batch needs one out_dir per seed, got {len(seeds)} seeds and {len(out_dirs)} out_dirs.")
    if len({str(Path(d).resolve()) for d in out_dirs}) != len(out_dirs):
        raise ValueError("run_seed_batch: two seeds would write the same directory; give each its own out_dir.")
    extra = list(callbacks) or [[] for _ in seeds]
    if len(extra) != len(seeds):
        raise ValueError(f"run_seed_batch needs one callback sequence per seed, got {len(extra)} for {len(seeds)} seeds.")
    checked = [
        _check_run(steps, seed, device, out, resume, eval_freq, checkpoint_freq)
        for seed, out in zip(seeds, out_dirs, strict=True)
    ]
    streams = SeedStreams(len(seeds), cuda=str(device).startswith("cuda"))
    with contextlib.ExitStack() as folders:
        started = [folders.enter_context(_run_folder(out, resume)) for out, _, _ in checked]
        runs = []
        for k, (seed, (out, freq, every)) in enumerate(zip(seeds, checked, strict=True)):
            run = _prepare_run(
                env_id,
                algo,
                seed,
                steps,
                out,
                hyperparams,
                env_kwargs,
                None,
                freq,
                n_eval_episodes,
                verbose,
                device,
                evaluate,
                every,
                resume,
                start,
                tuple(trusted_modules),
            )
            streams.capture(k)  # seed k's random streams go on from here, as in its own run
            runs.append(run)
        at = {run.model.num_timesteps for run in runs}
        if len(at) != 1:
            raise ValueError(
                f"run_seed_batch: the seeds' checkpoints are at different env steps ({sorted(at)}); resume them separately."
            )
        batch = SeedBatch([run.model for run in runs], streams)  # type: ignore[arg-type,misc]
        for run in runs:  # every file of every run has been read
            run.continue_files()
        for flag in started:
            flag.append(True)
        remaining = steps - runs[0].model.num_timesteps
        if remaining > 0:
            batch.learn(
                remaining,
                callbacks=[CallbackList([*run.callbacks, *more]) for run, more in zip(runs, extra, strict=True)],
                tb_log_name=algo,
                reset_num_timesteps=runs[0].fresh,
            )
        return [_finish_run(run) for run in runs]


SEED_BATCH_SHARED = ("env_id", "algo", "steps", "hyperparams", "env_kwargs", "eval_freq", "n_eval_episodes", "checkpoint_freq")
"""The ``config.json`` entries the runs of one seed batch share (everything but the seed)."""


def resume_seed_batch(
    run_dirs: Sequence[str | Path],
    device: str = "auto",
    callbacks: Sequence[Sequence[BaseCallback]] = (),
    steps: int | None = None,
    trusted_modules: Iterable[str] = (),
) -> list[ExperimentResult]:
    """
    Continue interrupted runs as one seed batch (:func:`run_seed_batch` with ``resume=True``), with
    the settings of their ``config.json`` (read and checked by :func:`read_run_config`), which must
    agree but for the seed.

    :param steps: extend the runs' budget to this many env steps (see :func:`resume_experiment`)
    :param trusted_modules: modules outside sb3_vlog whose classes the checkpoints may name (see
        :func:`resume_experiment`)
    :raises FileNotFoundError: if a run has no config or no checkpoint
    :raises ValueError: naming a damaged file, if the runs' settings differ (resume them separately,
        or in matching groups), or for a ``steps`` below the budget
    """
    configs = [read_run_config(run_dir) for run_dir in run_dirs]
    for config, run_dir in zip(configs[1:], run_dirs[1:], strict=True):
        differ = [key for key in SEED_BATCH_SHARED if config.get(key) != configs[0].get(key)]
        if differ:
            raise ValueError(
                f"{run_dir} and {run_dirs[0]} differ in {', '.join(differ)}: they cannot resume as one seed batch."
            )
    first = configs[0]
    if steps is not None and steps < first["steps"]:
        raise ValueError(
            f"{run_dirs[0]}: steps={steps} is below the run's budget ({first['steps']}): it can only be extended."
        )
    return run_seed_batch(
        first["env_id"],
        first["algo"],
        [c["seed"] for c in configs],
        first["steps"] if steps is None else steps,
        list(run_dirs),
        hyperparams=first["hyperparams"],
        env_kwargs=first["env_kwargs"],
        eval_freq=first["eval_freq"],
        n_eval_episodes=first["n_eval_episodes"],
        device=device,
        callbacks=callbacks,
        checkpoint_freq=first["checkpoint_freq"],
        resume=True,
        trusted_modules=trusted_modules,
    )


CONFIG_KEYS = (
    "env_id",
    "algo",
    "seed",
    "steps",
    "hyperparams",
    "env_kwargs",
    "eval_freq",
    "n_eval_episodes",
    "checkpoint_freq",
)
"""The entries of a run's ``config.json`` that a resume reads."""


def read_run_config(run_dir: str | Path) -> dict[str, Any]:
    """
    The ``config.json`` of a run, checked.

    :raises FileNotFoundError: if there is none
    :raises ValueError: naming the file when it is damaged (not JSON, or an entry missing)
    """
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir} is not a run directory: {path} is missing.")
    try:
        config = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as err:
        raise ValueError(
            f"{path} is damaged ({err}); it says what the run is, so the run cannot be resumed: restore the file, "
            "or start the run again with --overwrite."
        ) from None
    missing = [key for key in CONFIG_KEYS if not isinstance(config, dict) or key not in config]
    if missing:
        raise ValueError(f"{path} is damaged: it lacks {missing}; restore the file, or start the run again with --overwrite.")
    return dict(config)


def resume_experiment(
    run_dir: str | Path,
    progress_bar: bool = False,
    device: str = "auto",
    callbacks: Sequence[BaseCallback] = (),
    steps: int | None = None,
    trusted_modules: Iterable[str] = (),
) -> ExperimentResult:
    """
    Continue an interrupted run from its last checkpoint, with the settings in its ``config.json``.

    The model, replay buffer, beta, random states, env (mid-episode), step counters and evaluation
    history all come from the checkpoint, so the resumed run computes what one uninterrupted run
    would have (bit for bit on a CPU; see the tests).

    :param run_dir: the run directory (``config.json`` and ``checkpoint/``)
    :param progress_bar: show SB3's progress bar
    :param device: torch device
    :param callbacks: more callbacks
    :param steps: extend the run's budget to this many env steps (at least its budget; ``config.json``
        is updated once the checkpoint is loaded). The replay buffer keeps the size it was made with
        (the old budget, unless ``buffer_size`` was set), so past it the oldest transitions are replaced
    :param trusted_modules: modules outside sb3_vlog whose classes the checkpoint's files may name
        (``--trust-module``, e.g. the module of your own env). The files (``model.zip``'s pickled
        entries, ``state.pkl`` with the env in it, ``replay_buffer.pkl``) are read without running
        code from them (:mod:`sb3_vlog.common.safe_load`)
    :raises FileNotFoundError: if the run has no config or no checkpoint
    :raises ValueError: naming a damaged ``config.json`` or checkpoint file, a checkpoint file that names
        something refused (a class of a module not trusted, a function), or a ``steps`` below the budget
    """
    run_dir = Path(run_dir)
    config = read_run_config(run_dir)
    if steps is not None and steps < config["steps"]:
        raise ValueError(f"{run_dir}: steps={steps} is below the run's budget ({config['steps']}): it can only be extended.")
    return run_experiment(
        env_id=config["env_id"],
        algo=config["algo"],
        seed=config["seed"],
        steps=config["steps"] if steps is None else steps,
        out_dir=run_dir,
        hyperparams=config["hyperparams"],
        env_kwargs=config["env_kwargs"],
        teacher=config.get("teacher"),
        eval_freq=config["eval_freq"],
        n_eval_episodes=config["n_eval_episodes"],
        progress_bar=progress_bar,
        device=device,
        checkpoint_freq=config["checkpoint_freq"],
        callbacks=callbacks,
        resume=True,
        trusted_modules=trusted_modules,
    )
