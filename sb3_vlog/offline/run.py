"""One offline run: a method, an objective and a dataset, written to a run directory (see ``trainer``)."""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path
from typing import Any

from stable_baselines3.common.utils import get_device

from sb3_vlog.common.save_util import write_json
from sb3_vlog.common.settings import to_json_value
from sb3_vlog.mahjong.dataset import MahjongDataset
from sb3_vlog.offline.models import OFFLINE_CONFIG_KEY, make_offline_model, offline_hyperparams
from sb3_vlog.offline.objectives import OBJECTIVE_KEYS, make_objective
from sb3_vlog.offline.selection import make_selection
from sb3_vlog.offline.trainer import OfflineTrainer, OfflineTrainResult
from sb3_vlog.version import __version__

DEFAULT_REWARD_SCALE = 1e-3
"""Rewards (the hand's point change) in thousands of points: a mangan is -8 or +8."""

RUN_ENTRIES = (
    "config.json",
    "result.json",
    "model.zip",
    "best_model.zip",
    "evaluations.csv",
    "evaluations.png",
    "tb",
    "checkpoints",
    "checkpoint",
    "checkpoint.tmp",
    "checkpoint.old",
)
"""What an offline run writes into its directory; ``overwrite=True`` removes these, and only these."""


def check_run_dir(out_dir: str | os.PathLike[str], overwrite: bool = False) -> list[str]:
    """
    Check, before any work, that a run may be written to ``out_dir``.

    :param out_dir: the run directory
    :param overwrite: replace a run already there
    :return: the entries of a previous run found there (:data:`RUN_ENTRIES`)
    :raises FileExistsError: ``out_dir`` is a file, or holds a run and ``overwrite`` is False
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"--out {out} exists and is not a directory; choose another --out.")
    found = [name for name in RUN_ENTRIES if (out / name).exists()] if out.is_dir() else []
    if found and not overwrite:
        raise FileExistsError(
            f"--out {out} already holds a run ({', '.join(found)}); choose another --out, or pass --overwrite "
            "(overwrite=True) to replace it."
        )
    return found


def remove_run(out_dir: str | os.PathLike[str]) -> None:
    """Remove a previous run's entries (:data:`RUN_ENTRIES`) from ``out_dir``, and nothing else."""
    for name in RUN_ENTRIES:
        entry = Path(out_dir) / name
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
        elif entry.exists() or entry.is_symlink():
            entry.unlink()


def split_hyperparams(objective: str, hyperparams: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """
    Separate the objective's settings (``cql_alpha``, ``cql_logsumexp_over``, ``bc_logits_over``)
    from the algorithm's arguments.

    :raises ValueError: for a setting of the other objective
    """
    algo_hp, objective_hp = {}, {}
    for key, value in hyperparams.items():
        owner = next((name for name, keys in OBJECTIVE_KEYS.items() if key in keys), None)
        if owner is None:
            algo_hp[key] = value
        elif owner != objective:
            raise ValueError(f"{key} is a setting of the {owner!r} objective, but this run uses {objective!r}.")
        else:
            objective_hp[key] = value
    return algo_hp, objective_hp


def run_offline(
    dataset: str | os.PathLike[str] | MahjongDataset,
    algo: str,
    objective: str = "cql",
    steps: int = 2_000_000,
    out_dir: str | os.PathLike[str] | None = None,
    hyperparams: dict[str, Any] | None = None,
    teacher: str | os.PathLike[str] | None = None,
    seed: int = 0,
    device: str = "auto",
    reward_scale: float = DEFAULT_REWARD_SCALE,
    augment: bool = True,
    log_interval: int = 100,
    eval_freq: int = 0,
    eval_max_records: int | None = 4096,
    eval_batch_size: int = 4096,
    best_metric: str | None = "accuracy",
    early_stop_patience: int = 0,
    early_stop_min_delta: float = 0.0,
    checkpoint_freq: int = 0,
    progress_bar: bool = True,
    verbose: int = 0,
    overwrite: bool = False,
    verify: bool = False,
) -> OfflineTrainResult:
    """
    Train method ``algo`` on a Mahjong dataset with an offline objective.

    :param dataset: a dataset directory or a :class:`~sb3_vlog.mahjong.dataset.MahjongDataset`
        (whose own reward scale, device and seed are then used)
    :param algo: ``vlog``, ``vlog-no-oracle``, ``baseline``, ``oracle``, ``suphx`` or ``opd``
    :param objective: ``"cql"`` or ``"bc"`` (not for ``opd``)
    :param steps: gradient steps (the paper: 2M)
    :param out_dir: the run directory (``None``: nothing written)
    :param hyperparams: overrides of the algorithm's offline defaults
        (:func:`~sb3_vlog.offline.models.offline_hyperparams`; ``policy_kwargs.hidden_size=256``, ...)
        and the objective's settings (``cql_alpha``, ``cql_logsumexp_over``, ``bc_logits_over``)
    :param teacher: path of a trained OracleDQN (``opd`` only)
    :param seed: seed of the model and of the sampling
    :param device: torch device
    :param reward_scale: factor on the stored rewards (points); the CQL term's weight relative to
        the TD loss depends on it
    :param augment: tile-symmetry augmentation of the training samples
    :param log_interval: gradient steps between log lines
    :param eval_freq: gradient steps between validation evaluations (loss and accuracy; 0: only the
        final report, no curve and no best model)
    :param eval_max_records: validation records used by the periodic evaluations, the first ones
        (``None``: all; the final report uses all)
    :param eval_batch_size: records per forward pass of the evaluations
    :param best_metric: ``"accuracy"`` or ``"loss"``: keep the best periodic evaluation's model as
        ``best_model.zip``; ``None``: none (see :mod:`sb3_vlog.offline.selection`)
    :param early_stop_patience: stop after this many evaluations without improvement (0: never)
    :param early_stop_min_delta: the improvement of ``best_metric`` that resets the patience
    :param checkpoint_freq: gradient steps between checkpoints (0: none); a run with checkpoints
        can be continued after an interruption with :func:`resume_offline`
    :param progress_bar: show a progress bar
    :param verbose: 1 prints the logged scalars
    :param overwrite: replace a run already in ``out_dir`` (only its files); without it such a run is refused
    :param verify: check the dataset's checksums before training (``MahjongDataset(verify=True)``)
    :raises FileExistsError: ``out_dir`` holds a run and not ``overwrite``
    :raises ValueError: a bad argument (checked before the dataset is read)
    :raises FloatingPointError: the training diverged (a NaN/inf loss, KL or beta)
    """
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ValueError(f"steps must be an integer >= 1, got {steps!r}.")
    if not (isinstance(reward_scale, int | float) and math.isfinite(reward_scale) and reward_scale > 0):
        raise ValueError(f"reward_scale must be finite and > 0, got {reward_scale!r}.")
    algo_hp, objective_hp = split_hyperparams(objective, dict(hyperparams or {}))
    objective_obj = make_objective(objective, **objective_hp)
    out = Path(out_dir) if out_dir is not None else None
    make_selection(best_metric, eval_freq, early_stop_patience, early_stop_min_delta)  # checked before any work
    if out is not None:
        check_run_dir(out, overwrite)  # before any work
    if isinstance(dataset, MahjongDataset):
        ds = dataset
        if verify:
            ds.verify()
    else:
        ds = MahjongDataset(dataset, device=get_device(device), reward_scale=reward_scale, seed=seed, verify=verify)
    model = make_offline_model(algo, ds.observation_space, ds.action_space, algo_hp, teacher, seed, device, verbose)
    objective_obj.check_model(model)
    cls = type(model)
    config = {
        "algo": algo,
        "algo_class": f"{cls.__module__}:{cls.__qualname__}",
        "objective": objective_obj.name,
        **objective_obj.params(),
        "steps": steps,
        "dataset": str(Path(ds.path).resolve()),
        "dataset_records": {"train": ds.n_records("train"), "validation": ds.n_records("validation")},
        "reward_scale": ds.reward_scale,
        "augment": augment,
        "log_interval": log_interval,
        "eval_freq": eval_freq,
        "eval_max_records": eval_max_records,
        "eval_batch_size": eval_batch_size,
        "best_metric": best_metric,
        "early_stop_patience": early_stop_patience,
        "early_stop_min_delta": early_stop_min_delta,
        "checkpoint_freq": checkpoint_freq,
        "seed": seed,
        "teacher": None if teacher is None else str(teacher),
        "sb3_vlog_version": __version__,
    }
    recorded = to_json_value(config, qualified_types=True)
    setattr(model, OFFLINE_CONFIG_KEY, recorded)  # saved with the model: how it was trained
    if out is not None:
        remove_run(out)  # a previous run (overwrite=True), once the new one is ready to start
        out.mkdir(parents=True, exist_ok=True)
        hyperparams = to_json_value(offline_hyperparams(algo, algo_hp), qualified_types=True)
        write_json(out / "config.json", {**recorded, "hyperparams": hyperparams})
    return _trainer_of(config, model, ds, objective_obj, out, progress_bar, verbose).train(steps)


TRAINER_SETTINGS = (
    "augment",
    "log_interval",
    "eval_freq",
    "eval_max_records",
    "eval_batch_size",
    "best_metric",
    "early_stop_patience",
    "early_stop_min_delta",
    "checkpoint_freq",
)
"""The :class:`~sb3_vlog.offline.trainer.OfflineTrainer` settings a run's ``config.json`` holds."""


def _trainer_of(
    config: dict[str, Any],
    model: Any,
    dataset: MahjongDataset,
    objective: Any,
    out: Path | None,
    progress_bar: bool,
    verbose: int,
) -> OfflineTrainer:
    """The trainer of a run, with the settings of its config (a new run's, or a resumed run's ``config.json``)."""
    return OfflineTrainer(
        model,
        dataset,
        objective,
        **{key: config[key] for key in TRAINER_SETTINGS},
        out_dir=out,
        tb_log_name=f"{config['algo']}_{objective.name}",
        progress_bar=progress_bar,
        verbose=verbose,
    )


RESUME_CONFIG_KEYS = ("algo", "objective", "dataset", "reward_scale", "seed", "teacher", *TRAINER_SETTINGS)
"""The entries of an offline run's ``config.json`` that :func:`resume_offline` rebuilds the run from."""


def resume_offline(
    out_dir: str | os.PathLike[str],
    dataset: str | os.PathLike[str] | None = None,
    device: str = "auto",
    progress_bar: bool = True,
    verbose: int = 0,
    verify: bool = False,
    trusted_modules: tuple[str, ...] = (),
) -> OfflineTrainResult:
    """
    Continue an offline run from its last checkpoint (a run started with ``checkpoint_freq > 0``)
    to the gradient steps it was asked for, with the settings of its ``config.json``.

    The resumed run draws the same minibatches, augmentations and latent noise as the run would
    have drawn in one go (:mod:`sb3_vlog.offline.checkpoint`): the steps after the checkpoint are
    done again, and the curve, the best model and the checkpoints after it are rewritten.

    :param out_dir: the run directory
    :param dataset: the dataset directory, when it has moved since the run started (default: the
        one in ``config.json``); it must hold the same records
    :param device: torch device
    :param progress_bar: show a progress bar
    :param verbose: 1 prints the logged scalars
    :param verify: check the dataset's checksums first
    :param trusted_modules: modules outside sb3_vlog whose classes the checkpoint may name
    :raises FileNotFoundError: no ``config.json`` or no checkpoint in ``out_dir``
    :raises FileExistsError: the run has finished (its ``result.json`` is written)
    :raises ValueError: a damaged checkpoint, a config without what a resume needs, or a dataset
        whose record counts differ from the run's
    """
    from sb3_vlog.offline.checkpoint import CHECKPOINT_MODEL, checkpoint_dir, load_offline_checkpoint_state
    from sb3_vlog.offline.models import load_model

    out = Path(out_dir)
    config_path = out / "config.json"
    if not config_path.is_file():
        raise FileNotFoundError(f"{out} holds no offline run ({config_path} is missing); start it with run_offline.")
    if (out / "result.json").is_file():
        raise FileExistsError(f"the run in {out} has finished (result.json is written); there is nothing to resume.")
    config = json.loads(config_path.read_text())
    missing = [key for key in (*RESUME_CONFIG_KEYS, "steps") if key not in config]
    if missing:
        raise ValueError(f"{config_path} lacks {missing}: it was written by an sb3_vlog without offline resume.")
    state = load_offline_checkpoint_state(out, trusted_modules)
    ds = MahjongDataset(
        dataset if dataset is not None else config["dataset"],
        device=get_device(device),
        reward_scale=config["reward_scale"],
        seed=config["seed"],
        verify=verify,
    )
    records = {"train": ds.n_records("train"), "validation": ds.n_records("validation")}
    if "dataset_records" in config and records != config["dataset_records"]:
        raise ValueError(
            f"the dataset {ds.path} has {records} records, the run was trained on {config['dataset_records']}: "
            "pass the run's own dataset (dataset=..., --dataset)."
        )
    model = load_model(checkpoint_dir(out) / CHECKPOINT_MODEL, device=device, trusted_modules=trusted_modules, safe=True)
    if config["teacher"] is not None:
        model.set_teacher(config["teacher"])  # type: ignore[attr-defined]
    objective_obj = make_objective(
        config["objective"], **{key: config[key] for key in OBJECTIVE_KEYS[config["objective"]] if key in config}
    )
    trainer = _trainer_of(config, model, ds, objective_obj, out, progress_bar, verbose)
    trainer.restore(state)
    return trainer.train(int(state["requested_steps"]))
