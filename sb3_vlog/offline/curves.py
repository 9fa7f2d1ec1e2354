"""Validation curves of offline runs: one row per periodic evaluation, written as CSV and drawn as PNG.

A run directory's ``evaluations.csv`` has one row per evaluation of the trainer (see
:class:`~sb3_vlog.offline.trainer.OfflineTrainer`): the gradient step, the validation records
used, the validation loss and its terms (``loss_<term>``: ``q_loss``, ``cql_term``, ``bc_loss``,
``kl``, ...), the top-1 accuracy overall and per decision type (``accuracy_<type>``, the type's
name with ``/`` as ``_``) and the random-legal-action baseline. :func:`plot_curves` draws the mean
± SEM over the runs of each group (e.g. the seeds of one method and objective).
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sb3_vlog.offline.accuracy import AccuracyReport
from sb3_vlog.offline.validation import LossReport

CURVE_FILE = "evaluations.csv"
"""The curve's file in a run directory."""
FIGURE_FILE = "evaluations.png"
"""The figure of a run's curve, beside it."""
CURVE_METRICS: dict[str, str] = {"loss": "validation loss (the training objective)", "accuracy": "validation top-1 accuracy"}
"""The metrics a figure draws by default, with their axis labels."""


def column_name(decision_type: str) -> str:
    """The curve column of a decision type's accuracy (``chi/pon/kan`` -> ``accuracy_chi_pon_kan``)."""
    return "accuracy_" + decision_type.replace("/", "_")


@dataclass
class EvalPoint:
    """
    One evaluation on the validation split.

    :param step: gradient steps done
    :param records: validation records evaluated
    :param loss: the training objective on them
    :param accuracy: top-1 agreement with the recorded actions
    :param random_legal_accuracy: what a uniformly random legal action agrees on, in expectation
    :param type_accuracy: per decision type name, its accuracy (nan without records)
    :param terms: the loss's logged terms
    """

    step: int
    records: int
    loss: float
    accuracy: float
    random_legal_accuracy: float
    type_accuracy: dict[str, float] = field(default_factory=dict)
    terms: dict[str, float] = field(default_factory=dict)

    @classmethod
    def from_reports(cls, step: int, accuracy: AccuracyReport, loss: LossReport) -> EvalPoint:
        """The point of an accuracy report and a loss report of the same records."""
        return cls(
            step=step,
            records=accuracy.records,
            loss=loss.loss,
            accuracy=accuracy.accuracy,
            random_legal_accuracy=accuracy.random_legal_accuracy,
            type_accuracy={name: accuracy.type_accuracy(name) for name in accuracy.per_type},
            terms=dict(loss.terms),
        )

    def value(self, metric: str) -> float:
        """A metric by its curve column name (``loss``, ``accuracy``, ``accuracy_discard``, ``loss_kl``, ...)."""
        return float(self.row()[metric])

    def row(self) -> dict[str, float | int]:
        """The point as one flat CSV row."""
        out: dict[str, float | int] = {
            "step": self.step,
            "records": self.records,
            "loss": self.loss,
            "accuracy": self.accuracy,
            "random_legal_accuracy": self.random_legal_accuracy,
        }
        out.update({column_name(name): value for name, value in self.type_accuracy.items()})
        out.update({f"loss_{name}": value for name, value in self.terms.items()})
        return out


def write_curve(points: Sequence[EvalPoint], path: str | os.PathLike[str]) -> Path:
    """Write the points as CSV (the columns of every point, in first-seen order)."""
    rows = [p.row() for p in points]
    names: dict[str, None] = {}
    for row in rows:
        names.update(dict.fromkeys(row))
    out = Path(path)
    with open(out, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(names), restval="")
        writer.writeheader()
        writer.writerows(rows)
    return out


def read_curve(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """
    A curve file's columns as float arrays (empty cells as nan).

    :raises ValueError: naming the file when it is empty or has no ``step`` column
    """
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows or "step" not in rows[0]:
        raise ValueError(f"{path} holds no evaluation (no rows, or no 'step' column).")
    return {name: np.asarray([float(r[name]) if r.get(name) else math.nan for r in rows]) for name in rows[0]}


def group_curve(
    curves: Sequence[Mapping[str, np.ndarray]], metric: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """
    Mean and SEM of ``metric`` over runs, at every step some run evaluated.

    Runs of different lengths (early stopping) are averaged over those that reached the step.

    :return: ``(steps, mean, sem, runs)``: ``runs`` is how many runs had each step (SEM 0 for one)
    """
    steps = np.unique(np.concatenate([c["step"] for c in curves])) if curves else np.zeros(0)
    mean, sem, count = (np.full(steps.shape, math.nan) for _ in range(3))
    for i, step in enumerate(steps):
        values = [float(c[metric][c["step"] == step][0]) for c in curves if metric in c and (c["step"] == step).any()]
        values = [v for v in values if not math.isnan(v)]
        count[i] = len(values)
        if values:
            mean[i] = float(np.mean(values))
            sem[i] = float(np.std(values, ddof=1) / math.sqrt(len(values))) if len(values) > 1 else 0.0
    return steps, mean, sem, count


def plot_curves(
    groups: Mapping[str, Sequence[str | os.PathLike[str]]],
    path: str | os.PathLike[str],
    metrics: Sequence[str] = tuple(CURVE_METRICS),
    best_steps: Mapping[str, Sequence[int]] | None = None,
) -> Path:
    """
    One PNG, one panel per metric: per group the mean ± SEM over its runs' curves.

    :param groups: label -> run directories (or curve files) of the group
    :param path: the PNG to write
    :param metrics: curve columns to draw (``loss``, ``accuracy``, ``accuracy_discard``, ...)
    :param best_steps: label -> the steps of the saved best models, marked on every panel
    :return: the written file
    :raises ValueError: when a metric is in none of the curves
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves = {label: [read_curve(_curve_file(p)) for p in paths] for label, paths in groups.items()}
    columns = sorted({name for runs in curves.values() for c in runs for name in c})
    for metric in metrics:
        if metric not in columns:
            raise ValueError(f"no curve has the column {metric!r}; columns: {columns}.")
    fig, axes = plt.subplots(1, len(metrics), figsize=(5.5 * len(metrics), 3.8), squeeze=False)
    for ax, metric in zip(axes[0], metrics, strict=True):
        for label, runs in sorted(curves.items()):
            steps, mean, sem, _ = group_curve(runs, metric)
            (line,) = ax.plot(steps, mean, marker=".", label=f"{label} (n={len(runs)})")
            ax.fill_between(steps, mean - sem, mean + sem, alpha=0.25, color=line.get_color())
            for step in (best_steps or {}).get(label, ()):
                ax.axvline(step, color=line.get_color(), ls=":", lw=1)
        ax.set(xlabel="gradient steps", ylabel=CURVE_METRICS.get(metric, metric))
        ax.grid(alpha=0.3)
    axes[0][-1].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _curve_file(path: str | os.PathLike[str]) -> Path:
    p = Path(path)
    return p / CURVE_FILE if p.is_dir() else p
