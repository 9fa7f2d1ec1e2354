"""Training an sb3_vlog algorithm from a fixed dataset (d3rlpy-style: the same model object as online).

One gradient step::

    progress          model._current_progress_remaining = 1 - step / n_steps   (lr schedule, Suphx's gates)
    batch             dataset.sample(batch_size, "train", augment)
    loss, terms       objective(model, batch)            # from model.value_terms(...), in model.autocast()
    step              model._gradient_step(loss); model._after_gradient_step(terms)   # VLOG: beta step
    target            polyak update with model.tau every target_update_interval gradient steps
                      (tau = 1, the paper's default, is a hard copy)

A run directory holds::

    config.json        what was run (method, objective, steps, dataset, hyperparameters)
    tb/<name>_<i>/     TensorBoard logs (train/*, eval/*) and progress.csv, the same scalars as CSV
    checkpoints/       model_<step>_steps.zip every checkpoint_freq steps
    model.zip          the final model (loads with e.g. VLOGDQN.load, or sb3_vlog.offline.load_model)
    result.json        the summary (final losses, held-out accuracy per decision type, wall time)
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, cast

import torch as th
from stable_baselines3.common.logger import HumanOutputFormat, Logger, configure
from stable_baselines3.common.utils import polyak_update
from tqdm import tqdm

from sb3_vlog.common.base import GuidedDQNBase
from sb3_vlog.common.buffers import OracleReplayBufferSamples
from sb3_vlog.common.guards import check_finite_logs
from sb3_vlog.common.subnormals import flush_subnormals
from sb3_vlog.mahjong.dataset import MahjongDataset
from sb3_vlog.offline.accuracy import AccuracyReport, evaluate_accuracy
from sb3_vlog.offline.objectives import OfflineObjective, make_objective


@dataclass
class OfflineTrainResult:
    """
    The summary of an offline run.

    :param steps: gradient steps done
    :param wall_time_s: seconds of training (evaluations included)
    :param final_stats: the means of the logged training scalars over the last ``log_interval`` steps
    :param evaluations: ``(step, validation accuracy)`` of each periodic evaluation
    :param accuracy: the final held-out accuracy report as a dict (None when not evaluated)
    :param out_dir: where the run was written (None: nothing written)
    """

    steps: int
    wall_time_s: float
    final_stats: dict[str, float]
    evaluations: list[tuple[int, float]] = field(default_factory=list)
    accuracy: dict[str, Any] | None = None
    out_dir: str | None = None


class OfflineTrainer:
    """
    Trains ``model`` on ``dataset`` with an offline objective.

    :param model: an sb3_vlog value method (see :func:`~sb3_vlog.offline.make_offline_model`);
        its ``batch_size`` is the minibatch size and its ``target_update_interval`` counts gradient
        steps here; its learning-rate schedule follows the gradient steps
    :param dataset: the offline dataset (its device should be the model's)
    :param objective: ``"cql"``, ``"bc"`` or an :class:`~sb3_vlog.offline.objectives.OfflineObjective`
    :param augment: tile-symmetry augmentation of each training sample (paper App. F.3)
    :param log_interval: gradient steps between log lines (means over the interval)
    :param eval_freq: gradient steps between validation-accuracy evaluations (0: none during training)
    :param eval_max_records: the periodic evaluations use the first records of the validation split
        only (``None``: all); the final evaluation uses all
    :param checkpoint_freq: gradient steps between checkpoints in ``out_dir/checkpoints`` (0: none)
    :param out_dir: the run directory (``None``: nothing written, logs to stdout only when ``verbose``)
    :param tb_log_name: name of the TensorBoard run under ``out_dir/tb``
    :param progress_bar: show a tqdm progress bar
    :param verbose: 1 prints the logged scalars every ``log_interval`` steps
    """

    def __init__(
        self,
        model: GuidedDQNBase,
        dataset: MahjongDataset,
        objective: str | OfflineObjective = "cql",
        augment: bool = True,
        log_interval: int = 100,
        eval_freq: int = 0,
        eval_max_records: int | None = None,
        checkpoint_freq: int = 0,
        out_dir: str | os.PathLike[str] | None = None,
        tb_log_name: str = "offline",
        progress_bar: bool = True,
        verbose: int = 0,
    ) -> None:
        if not isinstance(model, GuidedDQNBase):
            raise ValueError(f"offline training needs an sb3_vlog value method (GuidedDQNBase), got {type(model).__name__}.")
        if model.observation_space != dataset.observation_space or model.action_space != dataset.action_space:
            raise ValueError(
                f"the model's spaces ({model.observation_space}, {model.action_space}) differ from the dataset's "
                f"({dataset.observation_space}, {dataset.action_space}); build it with make_offline_model(algo, "
                "dataset.observation_space, dataset.action_space)."
            )
        for name, value in (("log_interval", log_interval), ("target_update_interval", model.target_update_interval)):
            if value < 1:
                raise ValueError(f"{name} must be >= 1, got {value}.")
        if eval_freq < 0 or checkpoint_freq < 0:
            raise ValueError(f"eval_freq and checkpoint_freq must be >= 0, got {eval_freq} and {checkpoint_freq}.")
        self.model = model
        self.dataset = dataset
        self.objective = make_objective(objective) if isinstance(objective, str) else objective
        self.objective.check_model(model)
        self.augment = augment
        self.log_interval = log_interval
        self.eval_freq = eval_freq
        self.eval_max_records = eval_max_records
        self.checkpoint_freq = checkpoint_freq
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.progress_bar = progress_bar
        self.verbose = verbose
        self.n_steps = 0
        """Gradient steps done by this trainer."""
        self.evaluations: list[tuple[int, float]] = []
        if self.out_dir is not None:
            formats = (["stdout"] if verbose else []) + ["tensorboard", "csv"]
            self.logger: Logger = configure(str(self._next_tb_dir(tb_log_name)), formats)
        else:  # nothing written (SB3's configure would make a temporary folder)
            self.logger = Logger(folder=None, output_formats=[HumanOutputFormat(sys.stdout)] if verbose else [])
        model.set_logger(self.logger)

    def _next_tb_dir(self, name: str) -> Path:
        assert self.out_dir is not None
        i = 1
        while (self.out_dir / "tb" / f"{name}_{i}").exists():
            i += 1
        return self.out_dir / "tb" / f"{name}_{i}"

    # ------------------------------------------------------------------ one step
    def gradient_step(self, progress_remaining: float = 1.0) -> dict[str, th.Tensor]:
        """
        One gradient step on a fresh training minibatch.

        :param progress_remaining: 1 - t / T, for the learning-rate schedule and progress-dependent
            methods (Suphx-style oracle dropout)
        :return: the step's logged scalars (tensors, not synchronised)
        """
        model = self.model
        model._current_progress_remaining = progress_remaining
        model._update_learning_rate(model._optimizers())
        model.policy.set_training_mode(True)
        data = self.dataset.sample(model.batch_size, split="train", augment=self.augment, device=model.device)
        # its first six fields are OracleReplayBufferSamples'; the objectives also read its action_masks
        with model.autocast():  # precision="bf16": the networks in bf16, their outputs and the losses in fp32
            out = self.objective(model, cast(OracleReplayBufferSamples, data))
        model._gradient_step(out.loss)
        model._after_gradient_step(out.terms)  # VLOG, Eq. 3: the beta step on the same batch
        model._n_updates += 1
        self.n_steps += 1
        if model._n_updates % model.target_update_interval == 0:  # polyak with tau (1: the paper's hard copy)
            polyak_update(model.q_net.parameters(), model.q_net_target.parameters(), model.tau)
            polyak_update(model.batch_norm_stats, model.batch_norm_stats_target, 1.0)
        keep = getattr(model, "keep_probability", None)  # Suphx-style: the oracle's keep probability
        extra = {"oracle_keep_probability": th.tensor(float(keep))} if keep is not None else {}
        return {"loss": out.loss.detach(), **{k: v.detach() for k, v in out.logs.items()}, **extra}

    # ------------------------------------------------------------------ the loop
    def train(self, n_steps: int) -> OfflineTrainResult:
        """
        ``n_steps`` gradient steps, with logging, periodic evaluation and checkpoints; writes the
        final model and summary when the trainer has an ``out_dir``.

        :param n_steps: gradient steps (the paper: 2M)
        :raises FloatingPointError: when a logged term (loss, KL, beta, ...) is NaN or infinite; it is
            checked on the means of each ``log_interval``, with no extra device synchronisation
        """
        if n_steps < 1:
            raise ValueError(f"n_steps must be >= 1, got {n_steps}.")
        with flush_subnormals(self.model.flush_denormal):  # as the model's learn() (see sb3_vlog.common.subnormals)
            return self._train(n_steps)

    def _train(self, n_steps: int) -> OfflineTrainResult:
        start = time.perf_counter()
        model = self.model
        logs: dict[str, list[th.Tensor]] = {}
        stats: dict[str, float] = {}
        bar = tqdm(
            total=n_steps, desc=f"{type(model).__name__} {self.objective.name}", unit="step", disable=not self.progress_bar
        )
        for step in range(n_steps):
            for name, value in self.gradient_step(1.0 - step / n_steps).items():
                logs.setdefault(name, []).append(value)
            done = step + 1
            if done % self.log_interval == 0 or done == n_steps:
                stats = self._dump(logs, bar)
                logs = {}
            if self.eval_freq and done % self.eval_freq == 0 and done != n_steps:
                self.evaluate(max_records=self.eval_max_records, dump=True)
            if self.checkpoint_freq and done % self.checkpoint_freq == 0 and self.out_dir is not None:
                (self.out_dir / "checkpoints").mkdir(parents=True, exist_ok=True)
                model.save(self.out_dir / "checkpoints" / f"model_{model._n_updates}_steps.zip")
            bar.update(1)
        bar.close()
        model._current_progress_remaining = 0.0
        report = self.evaluate(dump=True) if self.eval_freq or self.out_dir is not None else None
        result = OfflineTrainResult(
            steps=n_steps,
            wall_time_s=time.perf_counter() - start,
            final_stats=stats,
            evaluations=list(self.evaluations),
            accuracy=report.to_dict() if report is not None else None,
            out_dir=str(self.out_dir) if self.out_dir is not None else None,
        )
        if self.out_dir is not None:
            model.save(self.out_dir / "model.zip")
            (self.out_dir / "result.json").write_text(json.dumps(asdict(result), indent=2))
        return result

    def _dump(self, logs: dict[str, list[th.Tensor]], bar: tqdm) -> dict[str, float]:
        names = list(logs)
        means = th.stack([th.stack(logs[n]).float().mean() for n in names]).cpu().numpy()
        # a NaN/inf loss, KL or beta (e.g. NaN rewards in the dataset) stops the run, naming the step and the term
        check_finite_logs(logs, means, type(self.model).__name__, self.model._n_updates)
        stats = {name: float(m) for name, m in zip(names, means, strict=True)}
        for name, value in stats.items():
            self.logger.record(f"train/{name}", value)
        self.logger.record("train/n_updates", self.model._n_updates)
        self.logger.dump(self.model._n_updates)
        self.model.last_train_stats = stats
        bar.set_postfix({k: f"{stats[k]:.4g}" for k in ("loss", "train_accuracy", "kl") if k in stats}, refresh=False)
        return stats

    def evaluate(self, max_records: int | None = None, dump: bool = False) -> AccuracyReport | None:
        """
        Validation accuracy (top-1 agreement with the recorded actions), logged under ``eval/``.

        :param max_records: use the first records of the validation split only (``None``: all)
        :param dump: write the log line now
        :return: the report, or None when the dataset has no validation records
        """
        if self.dataset.n_records("validation") == 0:
            return None
        report = evaluate_accuracy(self.model, self.dataset, "validation", max_records=max_records)
        self.evaluations.append((self.model._n_updates, report.accuracy))
        self.logger.record("eval/accuracy", report.accuracy)
        for name in report.per_type:
            if report.per_type[name]["records"]:
                self.logger.record(f"eval/accuracy_{name.replace('/', '_')}", report.type_accuracy(name))
        if dump:
            self.logger.dump(self.model._n_updates)
        return report


def train_offline(
    model: GuidedDQNBase,
    dataset: MahjongDataset,
    n_steps: int,
    objective: str | OfflineObjective = "cql",
    **kwargs: Any,
) -> OfflineTrainResult:
    """
    ``OfflineTrainer(model, dataset, objective, **kwargs).train(n_steps)``.

    :param model: the model (see :func:`~sb3_vlog.offline.make_offline_model`)
    :param dataset: the dataset
    :param n_steps: gradient steps
    :param objective: ``"cql"``, ``"bc"`` or an objective object
    :param kwargs: the other :class:`OfflineTrainer` arguments
    """
    return OfflineTrainer(model, dataset, objective, **kwargs).train(n_steps)
