"""Several runs (methods x seeds) as parallel processes, one per core, with one progress line.

Each run is a separate process (``spawn``) with its own torch thread count (1 by default: two
processes with torch's default threads on a 2-core machine slow each other down many times over)
and its own run directory. Progress from every run is summed into one bar. Ctrl-C stops the
runs: those that finished keep their results, the others keep their last checkpoint and can be
continued with ``sb3-vlog train --resume DIR``. A ``SIGTERM`` to the parent (``kill``, a cluster
scheduler ending the job) does the same as Ctrl-C, and a worker whose parent is gone (even by
``SIGKILL``) stops at its next progress report instead of running on as an orphan.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import queue as queue_module
import signal
import threading
from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from sb3_vlog.experiments.runner import (
    ExperimentResult,
    read_run_config,
    resume_experiment,
    resume_seed_batch,
    run_experiment,
    run_seed_batch,
)

PROGRESS_EVERY = 1_000
"""Env steps between two progress messages of a run."""


@dataclass(frozen=True)
class RunRequest:
    """
    One run of :func:`run_many`: the arguments of :func:`~sb3_vlog.experiments.run_experiment`,
    or a run directory to resume.

    :param env_id: the env
    :param algo: the method
    :param seed: the seed
    :param steps: the budget in env steps
    :param out_dir: the run directory
    :param hyperparams: overrides of the method's arguments
    :param env_kwargs: ``gymnasium.make`` arguments
    :param teacher: an OracleDQN path (opd only)
    :param eval_freq: env steps between evaluations (None: the paper's)
    :param n_eval_episodes: episodes per evaluation and protocol
    :param device: torch device
    :param checkpoint_freq: env steps between checkpoints (None: one per evaluation)
    :param resume: continue ``out_dir`` from its checkpoint (the other fields but ``device`` are read from it)
    :param trusted_modules: with ``resume``: modules outside sb3_vlog whose classes the checkpoint may name
    """

    env_id: str
    algo: str
    seed: int
    steps: int
    out_dir: str
    hyperparams: dict[str, Any] = field(default_factory=dict)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    teacher: str | None = None
    eval_freq: int | None = None
    n_eval_episodes: int = 10
    device: str = "auto"
    checkpoint_freq: int | None = None
    resume: bool = False
    trusted_modules: tuple[str, ...] = ()

    @classmethod
    def resume_of(
        cls, run_dir: str | Path, device: str = "auto", steps: int | None = None, trusted_modules: Iterable[str] = ()
    ) -> RunRequest:
        """
        The request that continues the run in ``run_dir`` (what it is comes from its ``config.json``).

        :param steps: a new budget in env steps (at least the run's), else the run's
        :param trusted_modules: modules outside sb3_vlog whose classes the checkpoint may name (``--trust-module``)
        """
        config = read_run_config(run_dir)
        budget = config["steps"] if steps is None else steps
        return cls(
            config["env_id"],
            config["algo"],
            config["seed"],
            budget,
            str(run_dir),
            device=device,
            resume=True,
            trusted_modules=tuple(trusted_modules),
        )

    @property
    def label(self) -> str:
        """``algo/seed``, as in the progress line."""
        return f"{self.algo}/seed_{self.seed}"


_progress_queue: Any = None
_parent_pid: int | None = None


def _init_worker(progress_queue: Any, threads: int) -> None:
    import torch as th

    global _progress_queue, _parent_pid
    _progress_queue = progress_queue
    _parent_pid = os.getppid()  # the process that started the pool
    th.set_num_threads(threads)


class _ReportProgress(BaseCallback):
    """
    Sends ``(index, env steps done)`` to the parent every :data:`PROGRESS_EVERY` env steps, and
    stops the run there if the parent process is gone (the run keeps its last checkpoint).
    """

    def __init__(self, index: int, progress_queue: Any, parent_pid: int | None = None) -> None:
        super().__init__()
        self.index = index
        self.progress_queue = progress_queue
        self.parent_pid = parent_pid
        self.orphaned = False
        self._last = 0

    def _on_step(self) -> bool:
        if self.num_timesteps - self._last >= PROGRESS_EVERY:
            self._last = self.num_timesteps
            if self.parent_pid is not None and os.getppid() != self.parent_pid:
                self.orphaned = True  # whoever started the runs is gone
                return False
            self.progress_queue.put((self.index, self.num_timesteps))
        return True


def seed_batches(requests: Sequence[RunRequest], size: int) -> list[list[int]]:
    """
    The indices of ``requests`` grouped into seed batches of at most ``size`` runs: runs that
    differ only in their seed (same env, method, budget, settings; fresh or resumed), in order. A
    method the seed batch does not run (see :class:`~sb3_vlog.common.seed_batch.SeedBatch`) stays
    one run per group (``sb3-vlog train --seed-batch`` refuses such a method before this).
    """
    from sb3_vlog.common.seed_batch import SEED_BATCH_ATTR
    from sb3_vlog.registry import get_method

    groups: dict[str, list[int]] = {}
    for i, r in enumerate(requests):
        if not get_method(r.algo).algo_class.__dict__.get(SEED_BATCH_ATTR, False):
            groups[f"alone {i}"] = [i]
            continue
        key = repr((r.env_id, r.algo, r.steps, r.hyperparams, r.env_kwargs, r.teacher, r.eval_freq, r.n_eval_episodes,
                    r.device, r.checkpoint_freq, r.resume))  # fmt: skip
        groups.setdefault(key, []).append(i)
    return [members[j : j + size] for members in groups.values() for j in range(0, len(members), size)]


def _run_one(index: int, request: RunRequest) -> ExperimentResult:
    return _run_group([index], [request])[0]


def _run_group(indices: Sequence[int], requests: Sequence[RunRequest]) -> list[ExperimentResult]:
    """One run, or several as one seed batch, in this worker, reporting each seed's progress."""
    reports = [_ReportProgress(i, _progress_queue, _parent_pid) for i in indices] if _progress_queue is not None else []
    if len(requests) == 1:
        results = [_run(requests[0], reports)]
    else:
        results = _run_batch(requests, [[r] for r in reports] if reports else ())
    if any(report.orphaned for report in reports):
        # the run has closed its files; the pool's queues lead to a dead process and would block forever
        os._exit(0)
    if _progress_queue is not None:
        for i, result in zip(indices, results, strict=True):
            _progress_queue.put((i, result.steps))
    return results


def _run_batch(requests: Sequence[RunRequest], callbacks: Sequence[Sequence[BaseCallback]] = ()) -> list[ExperimentResult]:
    """Runs that differ only in their seed (see :func:`seed_batches`), as one seed batch."""
    first = requests[0]
    if first.resume:
        return resume_seed_batch(
            [r.out_dir for r in requests],
            device=first.device,
            callbacks=callbacks,
            steps=first.steps,
            trusted_modules=first.trusted_modules,
        )
    return run_seed_batch(
        first.env_id,
        first.algo,
        [r.seed for r in requests],
        first.steps,
        [r.out_dir for r in requests],
        hyperparams=first.hyperparams,
        env_kwargs=first.env_kwargs,
        eval_freq=first.eval_freq,
        n_eval_episodes=first.n_eval_episodes,
        device=first.device,
        callbacks=callbacks,
        checkpoint_freq=first.checkpoint_freq,
    )


def _run(
    request: RunRequest, callbacks: Sequence[BaseCallback] = (), progress_bar: bool = False, verbose: int = 0
) -> ExperimentResult:
    if request.resume:
        return resume_experiment(
            request.out_dir,
            device=request.device,
            callbacks=callbacks,
            progress_bar=progress_bar,
            steps=request.steps,
            trusted_modules=request.trusted_modules,
        )
    return run_experiment(
        request.env_id,
        request.algo,
        seed=request.seed,
        steps=request.steps,
        out_dir=request.out_dir,
        hyperparams=request.hyperparams,
        env_kwargs=request.env_kwargs,
        teacher=request.teacher,
        eval_freq=request.eval_freq,
        n_eval_episodes=request.n_eval_episodes,
        device=request.device,
        checkpoint_freq=request.checkpoint_freq,
        callbacks=callbacks,
        progress_bar=progress_bar,
        verbose=verbose,
    )


@dataclass
class RunOutcome:
    """
    What became of one run of :func:`run_many`.

    :param request: the run
    :param result: its summary, if it finished
    :param error: why it did not (an exception's message, or ``"interrupted"``)
    """

    request: RunRequest
    result: ExperimentResult | None = None
    error: str | None = None


def run_in_process(request: RunRequest, threads: int = 1, progress_bar: bool = True, verbose: int = 0) -> RunOutcome:
    """
    One run in this process (SB3's progress bar); Ctrl-C stops it, keeping its last checkpoint.

    :param request: the run
    :param threads: torch threads
    :param progress_bar: SB3's progress bar
    :param verbose: SB3 verbosity
    """
    import torch as th

    th.set_num_threads(threads)
    outcome = RunOutcome(request)
    try:
        with sigterm_as_interrupt():  # SIGTERM stops the run as Ctrl-C does: it keeps its last checkpoint
            outcome.result = _run(request, progress_bar=progress_bar, verbose=verbose)
    except KeyboardInterrupt:
        outcome.error = "interrupted"
    return outcome


def run_batch_in_process(requests: Sequence[RunRequest], threads: int = 1) -> list[RunOutcome]:
    """
    Runs that differ only in their seed as one seed batch in this process; Ctrl-C stops them, each
    keeping its last checkpoint.

    :param requests: the runs (see :func:`seed_batches`)
    :param threads: torch threads
    """
    import torch as th

    th.set_num_threads(threads)
    outcomes = [RunOutcome(r) for r in requests]
    try:
        with sigterm_as_interrupt():  # SIGTERM stops the runs as Ctrl-C does: each keeps its last checkpoint
            results = _run_batch(requests)
        for outcome, result in zip(outcomes, results, strict=True):
            outcome.result = result
    except KeyboardInterrupt:
        for outcome in outcomes:
            outcome.error = "interrupted"
    return outcomes


def _raise_keyboard_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """
    Within the block, ``SIGTERM`` (``kill``, a cluster scheduler ending the job) raises
    ``KeyboardInterrupt`` as Ctrl-C does; the previous handler is restored after. A handler can
    only be set from the main thread: elsewhere the block runs unchanged.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous if previous is not None else signal.SIG_DFL)


def run_many(
    requests: Sequence[RunRequest], jobs: int = 1, threads: int = 1, progress_bar: bool = True, seed_batch: int = 1
) -> list[RunOutcome]:
    """
    Run ``requests`` as up to ``jobs`` parallel processes, each with ``threads`` torch threads.

    :param requests: the runs (each writes its own ``out_dir``)
    :param jobs: parallel processes (one per core is the fastest)
    :param threads: torch threads per process
    :param progress_bar: one tqdm line summing every run's env steps
    :param seed_batch: runs that differ only in their seed go up to this many to a process, trained
        there as one seed batch (:func:`~sb3_vlog.experiments.runner.run_seed_batch`)
    :return: one outcome per request, in order; on Ctrl-C (or ``SIGTERM``) the unfinished ones say
        ``"interrupted"``
    :raises ValueError: for ``jobs`` or ``threads`` < 1, or two runs sharing an ``out_dir``
    """
    if jobs < 1 or threads < 1:
        raise ValueError(f"jobs and threads must be >= 1, got jobs={jobs}, threads={threads}.")
    dirs = [str(Path(r.out_dir).resolve()) for r in requests]
    if len(set(dirs)) != len(dirs):
        raise ValueError("two runs would write the same directory: give each (method, seed) its own out_dir.")
    ctx = mp.get_context("spawn")
    progress_queue = ctx.Queue()
    done_steps = [0] * len(requests)
    outcomes = [RunOutcome(r) for r in requests]
    stop = threading.Event()
    bar = None
    if progress_bar:
        from tqdm import tqdm

        bar = tqdm(total=sum(r.steps for r in requests), unit="step", desc=f"0/{len(requests)} runs done", smoothing=0.05)

    def follow() -> None:
        while not stop.is_set():
            try:
                index, steps = progress_queue.get(timeout=0.2)
            except queue_module.Empty:
                continue
            step = max(0, steps - done_steps[index])
            done_steps[index] = max(done_steps[index], steps)
            if bar is not None:
                bar.update(step)

    reader = threading.Thread(target=follow, daemon=True)
    reader.start()
    executor = ProcessPoolExecutor(
        max_workers=jobs, mp_context=ctx, initializer=_init_worker, initargs=(progress_queue, threads)
    )
    groups = seed_batches(requests, seed_batch) if seed_batch > 1 else [[i] for i in range(len(requests))]
    futures: list[Future[list[ExperimentResult]]] = [
        executor.submit(_run_group, group, [requests[i] for i in group]) for group in groups
    ]
    signals = contextlib.ExitStack()
    signals.enter_context(sigterm_as_interrupt())  # SIGTERM stops the runs as Ctrl-C does
    try:
        for group, future in zip(groups, futures, strict=True):
            try:
                for i, result in zip(group, future.result(), strict=True):
                    outcomes[i].result = result
            except KeyboardInterrupt:
                raise
            except Exception as err:
                for i in group:
                    outcomes[i].error = f"{type(err).__name__}: {err}"
            if bar is not None:
                finished = sum(o.result is not None or o.error is not None for o in outcomes)
                bar.set_description(f"{finished}/{len(requests)} runs done")
    except KeyboardInterrupt:
        for future in futures:
            future.cancel()
        # the runs' checkpoints are swapped in whole, so stopping a worker at any point is safe
        for process in list(getattr(executor, "_processes", {}).values()):
            process.terminate()
        for group, future in zip(groups, futures, strict=True):
            finished = future.done() and not future.cancelled() and future.exception() is None
            for j, i in enumerate(group):
                if outcomes[i].result is None and outcomes[i].error is None:
                    if finished:
                        outcomes[i].result = future.result()[j]
                    else:
                        outcomes[i].error = "interrupted"
    finally:
        signals.close()
        executor.shutdown(wait=True, cancel_futures=True)
        stop.set()
        reader.join()
        if bar is not None:
            bar.close()
    return outcomes
