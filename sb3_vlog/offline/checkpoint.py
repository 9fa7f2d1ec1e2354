"""Checkpoints of an offline run, so that an interrupted run continues where it stopped
(``sb3-vlog mahjong train --resume --out DIR``, :func:`~sb3_vlog.offline.run.resume_offline`).

With ``checkpoint_freq > 0`` the trainer keeps ``checkpoint/`` in the run directory, rewritten every
``checkpoint_freq`` gradient steps (after that step's evaluation):

- ``model.zip``: the model with its optimizers, beta and its optimizer and the update counter
  (SB3's ``save``; the target network is part of the policy);
- ``best_model.zip``: the best model so far, when there is one, so that a resumed run's best model
  is the one its restored selection names;
- ``state.pkl``: the gradient step and the steps asked for, the random states (Python, NumPy,
  torch, the dataset's sampling and augmentation generator), the model selection (best value, its
  step, evaluations since), the validation curve so far and the seconds trained.

A resumed run draws the same minibatches, augmentations and latent noise as one run in one go,
so its parameters, curve and best model are the same (pinned by the tests on the CPU). Its
TensorBoard scalars go to a new ``tb/<name>_<i>`` folder, as SB3's do when ``learn`` is called again.

A new checkpoint is written beside the old one and swapped in only once complete (by
``write_checkpoint_dir`` of ``sb3_vlog.experiments.checkpoint``, as the online runs' checkpoints
are); a resume reads ``state.pkl`` and the models without running code from them
(:mod:`sb3_vlog.common.safe_load`).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

from sb3_vlog.common.safe_load import RefusedGlobalError, refused_message, safe_load_pickle
from sb3_vlog.experiments.checkpoint import (
    CHECKPOINT_DIR,
    UNREADABLE,
    checkpoint_state_path,
    damaged_checkpoint_message,
    has_checkpoint,
)

OFFLINE_STATE_KEYS = ("step", "requested_steps", "rng", "dataset_rng", "selection", "curve", "wall_time_s")
"""The entries of an offline checkpoint's ``state.pkl``."""

CHECKPOINT_MODEL = "model.zip"
"""The model's file in ``checkpoint/``."""


def checkpoint_dir(run_dir: str | Path) -> Path:
    """Where an offline run keeps its resumable checkpoint."""
    return Path(run_dir) / CHECKPOINT_DIR


def load_offline_checkpoint_state(run_dir: str | Path, trusted_modules: Iterable[str] = ()) -> dict[str, Any]:
    """
    The ``state.pkl`` of an offline run's checkpoint, read without running code from it.

    :param run_dir: the run directory
    :param trusted_modules: modules outside sb3_vlog whose classes the file may name
    :raises FileNotFoundError: the run has no checkpoint (it was started without ``checkpoint_freq``)
    :raises ValueError: naming ``state.pkl`` when it is damaged or is not an offline run's
    """
    path = checkpoint_state_path(run_dir)
    if not has_checkpoint(run_dir):
        raise FileNotFoundError(
            f"{run_dir} has no checkpoint ({path} is missing): only runs started with --checkpoint-freq "
            "(checkpoint_freq > 0) can be resumed, from their last checkpoint."
        )
    try:
        state = safe_load_pickle(path, trusted_modules)
    except RefusedGlobalError as err:
        raise ValueError(refused_message(str(path), err)) from None
    except UNREADABLE as err:
        raise ValueError(damaged_checkpoint_message(path, err)) from None
    missing = [key for key in OFFLINE_STATE_KEYS if not isinstance(state, dict) or key not in state]
    if missing:
        raise ValueError(
            damaged_checkpoint_message(path, f"it lacks {missing} (is it an online run's? resume it with sb3-vlog train)")
        )
    return dict(state)
