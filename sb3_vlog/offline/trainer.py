"""Training an sb3_vlog algorithm from a fixed dataset (d3rlpy-style: the same model object as online).

One gradient step::

    progress          model._current_progress_remaining = 1 - step / n_steps   (lr schedule, Suphx's gates)
    batch             dataset.sample(batch_size, "train", augment)
    loss, terms       objective(model, batch)            # from model.value_terms(...), in model.autocast()
    step              model._gradient_step(loss); model._after_gradient_step(terms)   # VLOG: beta step
    target            polyak update with model.tau every target_update_interval gradient steps
                      (tau = 1, the paper's default, is a hard copy)

Every ``eval_freq`` steps, and after the last one, an evaluation on the first ``eval_max_records``
validation records gives the validation loss (the training objective, :mod:`sb3_vlog.offline.validation`)
and the top-1 accuracy per decision type (:mod:`sb3_vlog.offline.accuracy`); the best model by
``best_metric`` is kept, and training stops early after ``early_stop_patience`` evaluations
without improvement (:mod:`sb3_vlog.offline.selection`).

A run directory holds::

    config.json        what was run (method, objective, steps, dataset, hyperparameters)
    tb/<name>_<i>/     TensorBoard logs (train/*, eval/*) and progress.csv, the same scalars as CSV
    checkpoints/       model_<step>_steps.zip every checkpoint_freq steps
    checkpoint/        the latest of them with the random states, the selection and the curve, to
                       resume from (sb3_vlog.offline.checkpoint)
    evaluations.csv    one row per evaluation: step, records, loss and its terms, accuracy per type
    evaluations.png    the validation loss and accuracy curves (needs matplotlib)
    best_model.zip     the model of the best evaluation by best_metric (with eval_freq > 0)
    model.zip          the final model (loads with e.g. VLOGDQN.load, or sb3_vlog.offline.load_model)
    result.json        the summary (final losses, held-out accuracy per decision type, the curve,
                       the best model and its held-out accuracy, whether it stopped early, wall time)
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
import warnings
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
from sb3_vlog.experiments.checkpoint import rng_state, set_rng_state, write_checkpoint_dir
from sb3_vlog.mahjong.dataset import MahjongDataset
from sb3_vlog.offline.accuracy import AccuracyReport, evaluate_accuracy
from sb3_vlog.offline.checkpoint import CHECKPOINT_MODEL, checkpoint_dir
from sb3_vlog.offline.curves import CURVE_FILE, FIGURE_FILE, EvalPoint, plot_curves, write_curve
from sb3_vlog.offline.objectives import OfflineObjective, make_objective
from sb3_vlog.offline.selection import make_selection
from sb3_vlog.offline.validation import forked_rng, validation_loss

BEST_MODEL_FILE = "best_model.zip"
"""The best model's file in a run directory."""


@dataclass
class OfflineTrainResult:
    """
    The summary of an offline run.

    :param steps: gradient steps done (fewer than asked when it stopped early)
    :param wall_time_s: seconds of training (evaluations included)
    :param final_stats: the means of the logged training scalars over the last ``log_interval`` steps
    :param evaluations: ``(step, validation accuracy)`` of each evaluation of the curve
    :param accuracy: the final model's held-out accuracy on every validation record, as a dict
        (None when not evaluated)
    :param out_dir: where the run was written (None: nothing written)
    :param curve: the rows of ``evaluations.csv``: per evaluation the step, the records, the
        validation loss and its terms, the accuracy overall and per decision type
    :param best: the best evaluation by the selection metric: ``metric``, ``value``, ``step``,
        ``records``, ``path`` (``best_model.zip``, None without ``out_dir``) and ``accuracy``, the best
        model's report on every validation record (None when it cannot be evaluated); None without
        periodic evaluations or a metric
    :param stopped_early: whether early stopping ended the run
    :param requested_steps: the gradient steps asked for
    """

    steps: int
    wall_time_s: float
    final_stats: dict[str, float]
    evaluations: list[tuple[int, float]] = field(default_factory=list)
    accuracy: dict[str, Any] | None = None
    out_dir: str | None = None
    curve: list[dict[str, float | int]] = field(default_factory=list)
    best: dict[str, Any] | None = None
    stopped_early: bool = False
    requested_steps: int = 0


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
    :param eval_freq: gradient steps between validation evaluations (loss and accuracy); with
        ``eval_freq > 0`` the last step is evaluated too (0: only the final report, no curve)
    :param eval_max_records: the periodic evaluations use the first records of the validation split
        only (``None``: all, so that every evaluation is on the same records as the final report);
        the final report uses all
    :param eval_batch_size: records per forward pass of the evaluations
    :param best_metric: keep the model of the best periodic evaluation by ``"accuracy"`` (higher is
        better) or ``"loss"`` (the validation objective, lower is better) as ``out_dir/best_model.zip``;
        ``None``: none (see :mod:`sb3_vlog.offline.selection` for the choice)
    :param early_stop_patience: stop after this many periodic evaluations in a row without an
        improvement of ``best_metric`` (0: never; needs ``eval_freq > 0`` and a ``best_metric``)
    :param early_stop_min_delta: the improvement that resets the patience
    :param checkpoint_freq: gradient steps between checkpoints (0: none): the model as
        ``out_dir/checkpoints/model_<step>_steps.zip``, and ``out_dir/checkpoint/`` to resume from
        (:meth:`restore`, :func:`~sb3_vlog.offline.run.resume_offline`)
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
        eval_batch_size: int = 4096,
        best_metric: str | None = "accuracy",
        early_stop_patience: int = 0,
        early_stop_min_delta: float = 0.0,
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
        if eval_max_records is not None and eval_max_records < 1:
            raise ValueError(f"eval_max_records must be >= 1 or None (all records), got {eval_max_records}.")
        if eval_batch_size < 1:
            raise ValueError(f"eval_batch_size must be >= 1, got {eval_batch_size}.")
        self.selection = make_selection(best_metric, eval_freq, early_stop_patience, early_stop_min_delta)
        """The best evaluation so far and the early-stopping count (None without ``best_metric``)."""
        self.model = model
        self.dataset = dataset
        self.objective = make_objective(objective) if isinstance(objective, str) else objective
        self.objective.check_model(model)
        self.augment = augment
        self.log_interval = log_interval
        self.eval_freq = eval_freq
        self.eval_max_records = eval_max_records
        self.eval_batch_size = eval_batch_size
        self.checkpoint_freq = checkpoint_freq
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.progress_bar = progress_bar
        self.verbose = verbose
        self.n_steps = 0
        """Gradient steps done by this trainer (after :meth:`restore`, counted from the checkpoint's step)."""
        self.earlier_wall_s = 0.0
        """Seconds the run trained before the checkpoint it resumed from (0 for a fresh run)."""
        self._session_start = time.perf_counter()
        self._resumed_step: int | None = None
        """Set by :meth:`restore`: the next :meth:`train` goes on from this step of its run."""
        self.evaluations: list[tuple[int, float]] = []
        self.curve: list[EvalPoint] = []
        """The evaluations of the validation curve, in order."""
        self._last_report: AccuracyReport | None = None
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
        done = 0  # of this call's n_steps; after restore(), the steps its run did before the checkpoint
        if self._resumed_step is not None:
            done, self._resumed_step = self._resumed_step, None
            if done >= n_steps:
                raise ValueError(f"the run has done {done} gradient steps already, not fewer than the {n_steps} asked for.")
        else:
            self.earlier_wall_s = 0.0
        self._session_start = time.perf_counter()
        model = self.model
        logs: dict[str, list[th.Tensor]] = {}
        stats: dict[str, float] = {}
        stopped_early = False
        bar = tqdm(
            total=n_steps,
            initial=done,
            desc=f"{type(model).__name__} {self.objective.name}",
            unit="step",
            disable=not self.progress_bar,
        )
        for step in range(done, n_steps):
            for name, value in self.gradient_step(1.0 - step / n_steps).items():
                logs.setdefault(name, []).append(value)
            done = step + 1
            if done % self.log_interval == 0 or done == n_steps:
                stats = self._dump(logs, bar)
                logs = {}
            if self.eval_freq and (done % self.eval_freq == 0 or done == n_steps):
                stopped_early = self._periodic_evaluation() and done < n_steps
            if self.checkpoint_freq and done % self.checkpoint_freq == 0 and self.out_dir is not None:
                snapshot = self.out_dir / "checkpoints" / f"model_{model._n_updates}_steps.zip"
                snapshot.parent.mkdir(parents=True, exist_ok=True)
                model.save(snapshot)
                if done < n_steps and not stopped_early:
                    self.save_checkpoint(done, n_steps, saved_model=snapshot)
            bar.update(1)
            if stopped_early:
                if logs:
                    stats = self._dump(logs, bar)
                break
        bar.close()
        if stopped_early and self.verbose:
            print(self._early_stop_message())
        model._current_progress_remaining = 1.0 - done / n_steps
        report = self._final_report() if self.eval_freq or self.out_dir is not None else None
        best = self._best_summary(report)
        result = OfflineTrainResult(
            steps=done,
            wall_time_s=self.wall_time_s(),
            final_stats=stats,
            evaluations=list(self.evaluations),
            accuracy=report.to_dict() if report is not None else None,
            out_dir=str(self.out_dir) if self.out_dir is not None else None,
            curve=[p.row() for p in self.curve],
            best=best,
            stopped_early=stopped_early,
            requested_steps=n_steps,
        )
        if self.out_dir is not None:
            model.save(self.out_dir / "model.zip")
            self._write_figure()
            (self.out_dir / "result.json").write_text(json.dumps(asdict(result), indent=2))
        return result

    # ------------------------------------------------------------------ checkpoints
    def wall_time_s(self) -> float:
        """Seconds the run has trained: before the checkpoint it resumed from, and in this session so far."""
        return self.earlier_wall_s + time.perf_counter() - self._session_start

    def state(self, step: int, requested_steps: int) -> dict[str, Any]:
        """
        Everything the rest of the run depends on besides the model (a checkpoint's ``state.pkl``).

        :param step: the gradient steps the run has done
        :param requested_steps: the gradient steps the run was asked for (its learning-rate schedule's horizon)
        """
        sel = self.selection
        return {
            "step": step,
            "requested_steps": requested_steps,
            "rng": rng_state(self.model),
            "dataset_rng": self.dataset.rng.bit_generator.state,
            "selection": None
            if sel is None
            else {"best_value": sel.best_value, "best_step": sel.best_step, "since_best": sel.since_best},
            "curve": [asdict(p) for p in self.curve],
            "wall_time_s": self.wall_time_s(),
        }

    def save_checkpoint(self, step: int, requested_steps: int, saved_model: Path | None = None) -> Path:
        """
        Write ``out_dir/checkpoint/`` (the model, the best model so far and :meth:`state`); the
        previous one is replaced only once the new one is complete.

        :param step: the gradient steps the run has done
        :param requested_steps: the gradient steps the run was asked for
        :param saved_model: the model as just saved (``model.save``) at this step, copied instead of saved again
        :return: the checkpoint directory
        """
        if self.out_dir is None:
            raise ValueError("a checkpoint needs the trainer's out_dir.")
        out_dir = self.out_dir

        def write(tmp: Path) -> dict[str, Any]:
            if saved_model is not None:
                shutil.copy2(saved_model, tmp / CHECKPOINT_MODEL)
            else:
                self.model.save(tmp / CHECKPOINT_MODEL)
            if (out_dir / BEST_MODEL_FILE).is_file():
                shutil.copy2(out_dir / BEST_MODEL_FILE, tmp / BEST_MODEL_FILE)
            return self.state(step, requested_steps)

        return write_checkpoint_dir(out_dir, write)

    def restore(self, state: dict[str, Any]) -> None:
        """
        Continue a run from its checkpoint: the step, the random states, the selection and the
        curve of ``state`` (:func:`~sb3_vlog.offline.checkpoint.load_offline_checkpoint_state`); the
        model must be the checkpoint's. The best model and ``evaluations.csv`` in ``out_dir`` are
        put back as they were at the checkpoint.

        :raises ValueError: when the model's update count is not the checkpoint's step, or the
            checkpoint has a selection and this trainer none (or the other way round)
        """
        step = int(state["step"])
        if self.model._n_updates != step:
            raise ValueError(
                f"the model has done {self.model._n_updates} gradient steps, the checkpoint {step}: resume with the "
                "checkpoint's own model.zip."
            )
        if (state["selection"] is None) != (self.selection is None):
            raise ValueError("the checkpoint's model selection (best_metric) differs from this trainer's.")
        self.n_steps = self._resumed_step = step
        set_rng_state(self.model, state["rng"])
        self.dataset.rng.bit_generator.state = state["dataset_rng"]
        if self.selection is not None:
            for name, value in state["selection"].items():
                setattr(self.selection, name, value)
        self.curve = [EvalPoint(**point) for point in state["curve"]]
        self.evaluations = [(p.step, p.accuracy) for p in self.curve]
        self.earlier_wall_s = float(state["wall_time_s"])
        if self.out_dir is not None:
            saved_best = checkpoint_dir(self.out_dir) / BEST_MODEL_FILE
            if saved_best.is_file():
                shutil.copy2(saved_best, self.out_dir / BEST_MODEL_FILE)
            else:
                (self.out_dir / BEST_MODEL_FILE).unlink(missing_ok=True)
            if self.curve:
                write_curve(self.curve, self.out_dir / CURVE_FILE)
            else:
                (self.out_dir / CURVE_FILE).unlink(missing_ok=True)

    def _periodic_evaluation(self) -> bool:
        """
        One evaluation of the curve; a new best model is saved.

        :return: whether early stopping ends the run now
        """
        report = self.evaluate(max_records=self.eval_max_records)
        sel = self.selection
        if report is not None and sel is not None:
            point = self.curve[-1]
            if sel.update(point.step, point.value(sel.metric)) and self.out_dir is not None:
                self.model.save(self.out_dir / BEST_MODEL_FILE)
            self.logger.record(f"eval/best_{sel.metric}", sel.best_value)
        self.logger.dump(self.model._n_updates)
        return report is not None and sel is not None and sel.should_stop

    def _early_stop_message(self) -> str:
        sel = self.selection
        assert sel is not None
        return (
            f"early stop at gradient step {self.model._n_updates}: no better validation {sel.metric} in "
            f"{sel.since_best} evaluations (best {sel.best_value:.6g} at step {sel.best_step})"
        )

    def _final_report(self) -> AccuracyReport | None:
        """The final model on every validation record: the last evaluation's when it used them all."""
        n_val = self.dataset.n_records("validation")
        if n_val == 0:
            return None
        if self.curve and self.curve[-1].step == self.model._n_updates and self.curve[-1].records == n_val:
            return self._last_report
        if not self.curve:  # no periodic evaluation: the final one is the curve's only point
            return self.evaluate(dump=True)
        with forked_rng(self.model.device):
            report = evaluate_accuracy(self.model, self.dataset, "validation", batch_size=self.eval_batch_size)
        self.logger.record("final/accuracy", report.accuracy)
        self.logger.dump(self.model._n_updates)
        return report

    def _best_summary(self, final: AccuracyReport | None) -> dict[str, Any] | None:
        """The best evaluation and the best model's report on every validation record."""
        sel = self.selection
        if sel is None or sel.best_step < 0:
            return None
        records = next(p.records for p in self.curve if p.step == sel.best_step)
        path = self.out_dir / BEST_MODEL_FILE if self.out_dir is not None else None
        if sel.best_step == self.model._n_updates:
            report = final
        elif path is not None:
            from sb3_vlog.offline.models import load_model

            best = load_model(path, device=str(self.model.device))
            with forked_rng(self.model.device):
                report = evaluate_accuracy(best, self.dataset, "validation", batch_size=self.eval_batch_size)
        else:
            report = None
        return {
            "metric": sel.metric,
            "value": sel.best_value,
            "step": sel.best_step,
            "records": records,
            "path": str(path) if path is not None else None,
            "accuracy": report.to_dict() if report is not None else None,
        }

    def _write_figure(self) -> None:
        """``evaluations.png`` from ``evaluations.csv``, when matplotlib is installed."""
        assert self.out_dir is not None
        if not self.curve:
            return
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            warnings.warn(
                f"matplotlib is not installed, so {self.out_dir / FIGURE_FILE} is not drawn ({CURVE_FILE} has the "
                "figures); pip install 'sb3-vlog[extra]'.",
                stacklevel=3,
            )
            return
        best = {"run": [self.selection.best_step]} if self.selection is not None and self.selection.best_step >= 0 else None
        plot_curves({"run": [self.out_dir]}, self.out_dir / FIGURE_FILE, best_steps=best)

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
        One evaluation of the validation curve: the validation loss (the training objective on the
        validation records, no augmentation) and the top-1 agreement with the recorded actions,
        overall and per decision type, logged under ``eval/`` and added to ``self.curve`` (and to
        ``out_dir/evaluations.csv``). Its random numbers come from a fork of torch's generator,
        so it does not change the training that follows.

        :param max_records: use the first records of the validation split only (``None``: all)
        :param dump: write the log line now
        :return: the accuracy report, or None when the dataset has no validation records
        """
        if self.dataset.n_records("validation") == 0:
            return None
        with forked_rng(self.model.device):
            report = evaluate_accuracy(
                self.model, self.dataset, "validation", batch_size=self.eval_batch_size, max_records=max_records
            )
        loss = validation_loss(
            self.model, self.objective, self.dataset, "validation", batch_size=self.eval_batch_size, max_records=max_records
        )
        point = EvalPoint.from_reports(self.model._n_updates, report, loss)
        self.curve.append(point)
        self._last_report = report
        self.evaluations.append((point.step, report.accuracy))
        self.logger.record("eval/accuracy", report.accuracy)
        for name in report.per_type:
            if report.per_type[name]["records"]:
                self.logger.record(f"eval/accuracy_{name.replace('/', '_')}", report.type_accuracy(name))
        self.logger.record("eval/loss", loss.loss)
        for name, value in loss.terms.items():
            self.logger.record(f"eval/{name}", value)
        if self.out_dir is not None:
            write_curve(self.curve, self.out_dir / CURVE_FILE)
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
