"""Checkpoints of a run, so that an interrupted run continues where it stopped (``sb3-vlog train --resume``).

A checkpoint (``checkpoint/`` in the run directory) holds everything the rest of the run depends on:

- ``model.zip``: the model with its optimizers, beta and its optimizer, the step and update counters
  and the last observation (SB3's ``save``);
- ``replay_buffer.pkl``: the replay buffer (SB3's ``save_replay_buffer``) of an off-policy method;
  an on-policy method (AsymmetricPPO) needs none, since its rollout buffer is refilled each rollout;
- ``state.pkl``: the random states (Python, NumPy, torch, the action space), the training env in
  the middle of its episode with its Monitor counters, the evaluation history and the number of
  ``monitor.csv`` rows written so far.

Checkpoints are taken at the start of a rollout, after the previous rollout's gradient steps, so
that a resumed run collects and trains on the same schedule as one run in one go. A new checkpoint
is written beside the old one and swapped in only once complete.

A resume reads every file of the checkpoint without running code from it
(:mod:`sb3_vlog.common.safe_load`): ``model.zip``'s pickled entries, ``state.pkl`` and the env in
it, and ``replay_buffer.pkl``, each with the restricted unpickler; a name it refuses (a class of a
module the user does not trust, a function) is named in a one-line error.
"""

from __future__ import annotations

import io
import pickle
import random
import shutil
import time
import warnings
import zipfile
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import cloudpickle
import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor, ResultsWriter
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from sb3_vlog.common.safe_load import (
    RefusedGlobalError,
    refused_message,
    safe_custom_objects,
    safe_load_pickle,
    safe_unpickle,
)
from sb3_vlog.common.save_util import replace_atomically
from sb3_vlog.experiments.evaluation import PaperEvalCallback

CHECKPOINT_DIR = "checkpoint"
CHECKPOINT_TMP_DIR = CHECKPOINT_DIR + ".tmp"
"""Where :meth:`RunCheckpoint.save` writes a new checkpoint before swapping it in."""
CHECKPOINT_OLD_DIR = CHECKPOINT_DIR + ".old"
"""Where the previous checkpoint waits while the new one is swapped in."""
CHECKPOINT_DIRS = (CHECKPOINT_DIR, CHECKPOINT_TMP_DIR, CHECKPOINT_OLD_DIR)
"""Every directory a run's checkpoints use."""
MONITOR_STATE = ("t_start", "rewards", "needs_reset", "episode_returns", "episode_lengths", "episode_times", "total_steps")
"""The Monitor attributes a resumed run needs (its counters and the episode in progress)."""


def rng_state(model: BaseAlgorithm) -> dict[str, Any]:
    """Every random state the training loop draws from."""
    state: dict[str, Any] = {
        "python": random.getstate(),
        "numpy": np.random.get_state(),
        "torch": th.get_rng_state(),
        "action_space": model.action_space.np_random.bit_generator.state,
    }
    if th.cuda.is_available():
        state["cuda"] = th.cuda.get_rng_state_all()
    return state


def set_rng_state(model: BaseAlgorithm, state: dict[str, Any]) -> None:
    """Restore :func:`rng_state`."""
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    th.set_rng_state(state["torch"])
    model.action_space.np_random.bit_generator.state = state["action_space"]
    if "cuda" in state and th.cuda.is_available():
        th.cuda.set_rng_state_all(state["cuda"])


def training_monitor(model: BaseAlgorithm) -> Monitor:
    """The Monitor of the model's (single) training env."""
    env = model.get_env()
    envs = getattr(env, "envs", None)
    if envs is None or len(envs) != 1 or not isinstance(envs[0], Monitor):
        raise ValueError("checkpoints need the runner's training env: one Monitor-wrapped env in a DummyVecEnv.")
    return envs[0]


class RunCheckpoint(BaseCallback):
    """
    Writes a checkpoint of the run every ``every`` env steps (at the first rollout start past it).

    :param run_dir: the run directory
    :param every: env steps between checkpoints
    :param evaluation: the run's evaluation callback (its history goes into the checkpoint)
    :param started: ``time.perf_counter()`` when this session of the run started (default: now)
    :param earlier_wall_s: seconds the run trained in earlier sessions, up to the checkpoint it resumed from
    """

    def __init__(
        self,
        run_dir: str | Path,
        every: int,
        evaluation: PaperEvalCallback,
        started: float | None = None,
        earlier_wall_s: float = 0.0,
    ) -> None:
        super().__init__()
        if every < 1:
            raise ValueError(f"checkpoint interval must be >= 1 env step, got {every}.")
        self.run_dir = Path(run_dir)
        self.every = every
        self.evaluation = evaluation
        self.next_checkpoint = every
        self.started = time.perf_counter() if started is None else started
        self.earlier_wall_s = earlier_wall_s

    def wall_time_s(self) -> float:
        """Seconds the run has trained, over its sessions: the earlier ones (up to the checkpoint
        resumed from) and this one so far."""
        return self.earlier_wall_s + time.perf_counter() - self.started

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        if self.num_timesteps >= self.next_checkpoint:
            self.save()
            while self.next_checkpoint <= self.num_timesteps:
                self.next_checkpoint += self.every

    def save(self) -> Path:
        """Write a checkpoint now; returns its directory."""
        model = self.model
        monitor = training_monitor(model)

        def write(tmp: Path) -> dict[str, Any]:
            model.save(tmp / "model.zip")
            if isinstance(model, OffPolicyAlgorithm):
                model.save_replay_buffer(tmp / "replay_buffer.pkl")
            return {
                "rng": rng_state(model),
                "env": cloudpickle.dumps(monitor.env),
                "monitor": {name: getattr(monitor, name) for name in MONITOR_STATE},
                "monitor_rows": len(monitor.episode_returns),
                "evaluation": self.evaluation.state(),
                "next_checkpoint": max(self.next_checkpoint, self.num_timesteps + self.every),
                "num_timesteps": self.num_timesteps,
                "wall_time_s": self.wall_time_s(),
            }

        return write_checkpoint_dir(self.run_dir, write)


def write_checkpoint_dir(run_dir: str | Path, write: Callable[[Path], dict[str, Any]]) -> Path:
    """
    Write a run's checkpoint so that a kill at any moment leaves a complete one: ``write`` fills a
    fresh ``checkpoint.tmp/`` and returns the state, pickled last as ``state.pkl``; the new
    directory then replaces ``checkpoint/`` by two renames (:func:`finish_interrupted_swap` repairs
    a kill between them).

    :param run_dir: the run directory
    :param write: writes the checkpoint's files into the folder it is given and returns ``state.pkl``'s content
    :return: the checkpoint directory
    """
    run_dir = Path(run_dir)
    final = run_dir / CHECKPOINT_DIR
    tmp = run_dir / CHECKPOINT_TMP_DIR
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    state = write(tmp)
    with open(tmp / "state.pkl", "wb") as f:
        pickle.dump(state, f)
    old = run_dir / CHECKPOINT_OLD_DIR
    shutil.rmtree(old, ignore_errors=True)
    if final.exists():
        final.rename(old)
    tmp.rename(final)
    shutil.rmtree(old, ignore_errors=True)
    return final


def checkpoint_state_path(run_dir: str | Path) -> Path:
    """Where a run's checkpoint keeps its ``state.pkl`` (written last, so it exists only once complete)."""
    return Path(run_dir) / CHECKPOINT_DIR / "state.pkl"


def finish_interrupted_swap(run_dir: str | Path) -> None:
    """
    Put back the previous checkpoint if the process was killed between the two renames of
    :meth:`RunCheckpoint.save`, which leaves no ``checkpoint/`` but a complete ``checkpoint.old/``.
    ``checkpoint.tmp/`` is not used: a kill while it is written leaves it incomplete.
    """
    run_dir = Path(run_dir)
    old = run_dir / CHECKPOINT_OLD_DIR
    if not checkpoint_state_path(run_dir).is_file() and (old / "state.pkl").is_file():
        shutil.rmtree(run_dir / CHECKPOINT_DIR, ignore_errors=True)
        old.rename(run_dir / CHECKPOINT_DIR)


def has_checkpoint(run_dir: str | Path) -> bool:
    """Whether the run in ``run_dir`` has a checkpoint to resume from."""
    finish_interrupted_swap(run_dir)
    return checkpoint_state_path(run_dir).is_file()


UNREADABLE = (EOFError, pickle.UnpicklingError, AttributeError, ImportError, IndexError, KeyError, ValueError, TypeError)
"""What unpickling a damaged checkpoint file raises."""


def load_checkpoint_state(run_dir: str | Path, trusted_modules: Iterable[str] = ()) -> dict[str, Any]:
    """
    The ``state.pkl`` of a run's checkpoint, read without running code from it (its ``"env"``, the
    training env cloudpickled, is unpickled too, the same way).

    :param run_dir: the run directory
    :param trusted_modules: modules outside sb3_vlog whose classes the file may name (``--trust-module``)
    :raises ValueError: naming ``state.pkl`` if it is damaged or names something that is refused
    """
    path = checkpoint_state_path(run_dir)
    state = read_checkpoint_state(run_dir, STATE_KEYS, trusted_modules, "only runs started with checkpoints can be resumed")
    if isinstance(state["env"], bytes | bytearray):
        try:
            state["env"] = safe_unpickle(bytes(state["env"]), trusted_modules, checkpoint=True)
        except RefusedGlobalError as err:
            raise ValueError(refused_message(f"{path} (its training env)", err)) from None
        except UNREADABLE as err:
            raise ValueError(damaged_checkpoint_message(path, f"its training env cannot be read: {err}")) from None
    return state


def read_checkpoint_state(
    run_dir: str | Path,
    keys: Iterable[str],
    trusted_modules: Iterable[str] = (),
    no_checkpoint_hint: str = "",
    lacks_hint: str = "",
) -> dict[str, Any]:
    """
    A checkpoint's ``state.pkl``, read without running code from it, with the entries ``keys``.

    :param run_dir: the run directory
    :param keys: the entries the state must have
    :param trusted_modules: modules outside sb3_vlog whose classes the file may name (``--trust-module``)
    :param no_checkpoint_hint: what the error says when there is no checkpoint
    :param lacks_hint: what the error adds when the state lacks an entry
    :raises FileNotFoundError: the run has no checkpoint
    :raises ValueError: naming ``state.pkl`` if it is damaged, lacks an entry or names something that is refused
    """
    path = checkpoint_state_path(run_dir)
    if not has_checkpoint(run_dir):
        raise FileNotFoundError(f"{run_dir} has no checkpoint ({path} is missing): {no_checkpoint_hint}.")
    try:
        state = safe_load_pickle(path, trusted_modules)
    except RefusedGlobalError as err:
        raise ValueError(refused_message(str(path), err)) from None
    except UNREADABLE as err:
        raise ValueError(damaged_checkpoint_message(path, err)) from None
    missing = [key for key in keys if not isinstance(state, dict) or key not in state]
    if missing:
        raise ValueError(damaged_checkpoint_message(path, f"it lacks {missing}{lacks_hint}"))
    return dict(state)


STATE_KEYS = ("rng", "env", "monitor", "monitor_rows", "evaluation", "next_checkpoint", "num_timesteps")
"""The entries of a checkpoint's ``state.pkl`` a resume needs."""


def damaged_checkpoint_message(path: Path, err: BaseException | str) -> str:
    """The one-line error for a checkpoint file that cannot be read."""
    what = f"{type(err).__name__}: {err}" if isinstance(err, BaseException) else err
    return (
        f"{path} is damaged ({what}); the run cannot continue from this checkpoint: restore the file, or start the "
        "run again with --overwrite. Nothing of the run was changed."
    )


def load_replay_buffer_safely(model: OffPolicyAlgorithm, path: Path, trusted_modules: Iterable[str] = ()) -> None:
    """
    SB3's ``model.load_replay_buffer(path)``, reading the pickle without running code from it
    (:func:`~sb3_vlog.common.safe_load.safe_load_pickle`).

    :param model: the model the buffer goes into
    :param path: the ``replay_buffer.pkl``
    :param trusted_modules: modules outside sb3_vlog whose classes the file may name (``--trust-module``)
    :raises ValueError: naming the file if it is damaged, is not a replay buffer, or names something that is refused
    """
    try:
        buffer = safe_load_pickle(path, trusted_modules)
    except RefusedGlobalError as err:
        raise ValueError(refused_message(str(path), err)) from None
    except UNREADABLE as err:
        raise ValueError(damaged_checkpoint_message(path, err)) from None
    if not isinstance(buffer, ReplayBuffer):
        raise ValueError(damaged_checkpoint_message(path, f"it holds a {type(buffer).__name__}, not a replay buffer"))
    model.replay_buffer = buffer  # (SB3's HerReplayBuffer, which would need more, is not among the allowed classes)
    buffer.device = model.device  # the current device, as SB3's load_replay_buffer sets it


def load_checkpoint_model(
    run_dir: Path, algo_class: type[BaseAlgorithm], env: Any, device: str, trusted_modules: Iterable[str] = ()
) -> BaseAlgorithm:
    """
    The model (and, for an off-policy method, the replay buffer) of a run's checkpoint, on ``env``,
    read without running code from the files.

    :param trusted_modules: modules outside sb3_vlog whose classes the files may name (``--trust-module``)
    :raises ValueError: naming the checkpoint file that cannot be read
    """
    trusted_modules = tuple(trusted_modules)
    model_path = run_dir / CHECKPOINT_DIR / "model.zip"
    try:
        # the pickled entries are read without running code from the file (sb3_vlog.common.safe_load)
        custom_objects = safe_custom_objects(model_path, trusted_modules)
        model = algo_class.load(model_path, env=env, device=device, force_reset=False, custom_objects=custom_objects)
    except (OSError, EOFError, KeyError, ValueError, zipfile.BadZipFile, pickle.UnpicklingError, RuntimeError) as err:
        if isinstance(err, FileNotFoundError) and not model_path.exists():
            raise FileNotFoundError(damaged_checkpoint_message(model_path, "it is missing")) from None
        raise ValueError(damaged_checkpoint_message(model_path, err)) from None
    if isinstance(model, OffPolicyAlgorithm):  # an on-policy method refills its rollout buffer
        buffer_path = run_dir / CHECKPOINT_DIR / "replay_buffer.pkl"
        if not buffer_path.is_file():
            raise FileNotFoundError(damaged_checkpoint_message(buffer_path, "it is missing"))
        load_replay_buffer_safely(model, buffer_path, trusted_modules)
    return model


def reopen_monitor_csv(monitor: Monitor, path: str | Path) -> None:
    """Let a resumed run's Monitor (made without a file) append its episodes to ``path`` again."""
    monitor.results_writer = ResultsWriter(
        str(path),
        header={"t_start": monitor.t_start, "env_id": str(getattr(monitor.env.spec, "id", None))},
        extra_keys=monitor.reset_keywords + monitor.info_keywords,
        override_existing=False,
    )


def earlier_training_time(run_dir: str | Path | None, checkpoint_state: dict[str, Any]) -> float:
    """
    Seconds a resumed run trained before, up to its checkpoint. A checkpoint written before
    sb3_vlog recorded it has none: then 0, with a warning that ``wall_time_s`` counts this session only.
    """
    if "wall_time_s" in checkpoint_state:
        return float(checkpoint_state["wall_time_s"])
    warnings.warn(
        f"{run_dir}: its checkpoint does not record how long the run trained (it was written by an older "
        "sb3_vlog), so the result's wall_time_s counts this session only.",
        UserWarning,
        stacklevel=3,
    )
    return 0.0


def restore_env_state(monitor: Monitor, state: dict[str, Any]) -> None:
    """Put the checkpointed env (mid-episode, unpickled by :func:`load_checkpoint_state`) and its Monitor
    counters back into ``monitor``."""
    monitor.env = state["env"]
    for name, value in state["monitor"].items():
        setattr(monitor, name, value)


def truncate_monitor_csv(path: str | Path, rows: int) -> None:
    """Keep the header and the first ``rows`` episodes of a ``monitor.csv`` (episodes after a checkpoint are replayed)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(damaged_checkpoint_message(path, "it is missing"))
    lines = path.read_text().splitlines(keepends=True)
    header = 2  # the JSON comment line and the column names
    if len(lines) < header + rows:
        raise ValueError(
            damaged_checkpoint_message(path, f"it has {max(0, len(lines) - header)} episodes, the checkpoint {rows}")
        )
    text = "".join(lines[: header + rows]).encode()

    def write(file: io.BufferedIOBase) -> None:
        file.write(text)

    replace_atomically(path, write)
