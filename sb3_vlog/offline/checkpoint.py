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

from sb3_vlog.experiments.checkpoint import CHECKPOINT_DIR, read_checkpoint_state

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
    return read_checkpoint_state(
        run_dir,
        OFFLINE_STATE_KEYS,
        trusted_modules,
        "only runs started with --checkpoint-freq (checkpoint_freq > 0) can be resumed, from their last checkpoint",
        " (is it an online run's? resume it with sb3-vlog train)",
    )
