"""Held-out accuracy per decision type over several offline runs: mean ± SEM over model seeds, beside a random legal action.

Each run directory of :func:`~sb3_vlog.offline.run.run_offline` (``sb3-vlog mahjong train``)
holds in ``result.json`` its final model's accuracy on every validation record, overall and per
decision type, and, when it kept one, the best model's (``best.accuracy``). The runs are grouped
by method and objective (``"vlog cql"``); each group's row gives, per column, the mean over its
runs (one per seed) and the standard error of that mean (``std(ddof=1) / sqrt(n)``, 0 for one
run). The last row is the expected accuracy of a uniformly random legal action, ``mean 1/|legal|``
over the records of each type (the same records for every run, which is checked).

A best model chosen by validation accuracy is scored here on the records it was chosen on, so
its row is optimistic; the final models' rows are not, and the arena scores the best models on
games none of them has seen.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sb3_vlog.mahjong.actions import DECISION_TYPE_NAMES
from sb3_vlog.mahjong.arena_stats import mean_sem
from sb3_vlog.offline.accuracy import AccuracyReport

MODEL_CHOICES = ("final", "best")
"""Which model of each run a table scores: the final ``model.zip`` or ``best_model.zip``."""


@dataclass
class OfflineRun:
    """
    One offline run directory, read.

    :param path: the directory
    :param config: its ``config.json``
    :param result: its ``result.json``
    """

    path: Path
    config: dict[str, Any]
    result: dict[str, Any]

    @property
    def label(self) -> str:
        """The run's group: method and objective, e.g. ``"vlog cql"``."""
        return f"{self.config.get('algo')} {self.config.get('objective')}"

    @property
    def seed(self) -> Any:
        return self.config.get("seed")

    def report(self, model: str = "final") -> AccuracyReport | None:
        """The held-out accuracy of the run's final or best model (None when the run has none)."""
        if model not in MODEL_CHOICES:
            raise ValueError(f"model must be one of {MODEL_CHOICES}, got {model!r}.")
        data = self.result.get("accuracy") if model == "final" else (self.result.get("best") or {}).get("accuracy")
        return AccuracyReport.from_dict(data) if data else None


def find_offline_runs(paths: Iterable[str | os.PathLike[str]], skipped: list[str]) -> list[OfflineRun]:
    """
    Every offline run directory at or below ``paths`` (a ``config.json`` with an ``objective``).

    :param paths: run directories or folders holding them
    :param skipped: where each directory that looks like a run but cannot be used is listed, as
        ``"DIR: why"`` (no or unreadable ``result.json``: still running, or failed)
    :return: the runs, in path order
    :raises FileNotFoundError: for a path that does not exist
    """
    runs = []
    for root in paths:
        root = Path(root)
        if not root.exists():
            raise FileNotFoundError(f"{root} does not exist.")
        for config_path in sorted({root / "config.json", *root.rglob("config.json")}):
            if not config_path.is_file():
                continue
            try:
                config = json.loads(config_path.read_text())
            except (OSError, ValueError) as err:
                skipped.append(f"{config_path.parent}: config.json cannot be read ({err})")
                continue
            if not isinstance(config, dict) or "objective" not in config or "algo" not in config:
                continue  # not an offline run (e.g. an online run's config)
            result_path = config_path.parent / "result.json"
            try:
                result = json.loads(result_path.read_text())
            except FileNotFoundError:
                skipped.append(f"{config_path.parent}: no result.json (still running, or it failed)")
                continue
            except (OSError, ValueError) as err:
                skipped.append(f"{config_path.parent}: result.json cannot be read ({err})")
                continue
            runs.append(OfflineRun(config_path.parent, config, result))
    return runs


@dataclass
class AccuracyTable:
    """
    Per group of runs and column (``overall`` and each decision type with records): the mean and
    SEM of the accuracy over the group's runs.

    :param model: ``"final"`` or ``"best"``
    :param columns: ``"overall"`` then the decision types that have records
    :param records: validation records per column
    :param random_legal: per column, the expected accuracy of a uniformly random legal action
    :param rows: per group: ``label``, ``runs`` (directories), ``seeds``, and per column ``(mean, sem)``
    :param skipped: the runs left out, ``"DIR: why"``
    """

    model: str
    columns: list[str]
    records: dict[str, int]
    random_legal: dict[str, float]
    rows: list[dict[str, Any]] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)


def _columns(report: AccuracyReport) -> dict[str, tuple[int, float, float]]:
    """Per column: records, accuracy, random-legal accuracy."""
    out = {"overall": (report.records, report.accuracy, report.random_legal_accuracy)}
    for name in DECISION_TYPE_NAMES:
        row = report.per_type.get(name)
        if row and row["records"]:
            out[name] = (int(row["records"]), report.type_accuracy(name), row["random_legal"] / row["records"])
    return out


def accuracy_table(runs: Iterable[OfflineRun], model: str = "final", skipped: list[str] | None = None) -> AccuracyTable:
    """
    The per-type accuracy of groups of runs, mean ± SEM over each group's runs (seeds).

    :param runs: the runs (:func:`find_offline_runs`)
    :param model: score each run's ``"final"`` or ``"best"`` model
    :param skipped: runs already left out, reported with the table; runs without a report of
        ``model`` are added to it
    :raises ValueError: when no run has a report, when two runs were scored on different records
        (another dataset, or ``--max-records``), or when a group has two runs of one seed
    """
    skipped = list(skipped or [])
    reports: list[tuple[OfflineRun, dict[str, tuple[int, float, float]]]] = []
    for run in runs:
        report = run.report(model)
        if report is None or report.records == 0:
            why = "no best model (trained without --eval-freq or --best-metric)" if model == "best" else "no accuracy report"
            skipped.append(f"{run.path}: {why}")
            continue
        reports.append((run, _columns(report)))
    if not reports:
        raise ValueError(f"no run has a {model} model's accuracy report" + (f" ({len(skipped)} skipped)" if skipped else ""))
    first_run, first = reports[0]
    for run, cols in reports[1:]:
        if {k: (v[0], round(v[2], 12)) for k, v in cols.items()} != {k: (v[0], round(v[2], 12)) for k, v in first.items()}:
            raise ValueError(
                f"{run.path} and {first_run.path} were scored on different validation records (other datasets, or "
                "--max-records); a table compares runs on the same records."
            )
    table = AccuracyTable(
        model=model,
        columns=list(first),
        records={k: v[0] for k, v in first.items()},
        random_legal={k: v[2] for k, v in first.items()},
        skipped=skipped,
    )
    groups: dict[str, list[tuple[OfflineRun, dict[str, tuple[int, float, float]]]]] = {}
    for run, cols in reports:
        groups.setdefault(run.label, []).append((run, cols))
    for label, members in groups.items():
        seeds = [run.seed for run, _ in members]
        duplicate = next((s for s in seeds if seeds.count(s) > 1), None)
        if duplicate is not None:
            paths = [str(run.path) for run, _ in members if run.seed == duplicate]
            raise ValueError(f"{label}: two runs of seed {duplicate} ({', '.join(paths)}); give one run per seed.")
        row: dict[str, Any] = {"label": label, "runs": [str(run.path) for run, _ in members], "seeds": seeds}
        for column in table.columns:
            row[column] = mean_sem(np.asarray([cols[column][1] for _, cols in members]))
        row["n"] = len(members)
        table.rows.append(row)
    return table


def _cell(value: tuple[float, float], n: int) -> str:
    mean, sem = value
    if math.isnan(mean):
        return "-"
    return f"{100 * mean:.1f} ± {100 * sem:.1f}" if n > 1 else f"{100 * mean:.1f}"


def format_accuracy_table(table: AccuracyTable) -> str:
    """The table as aligned text, accuracies in percent, ``mean ± SEM`` over the seeds (n)."""
    head = [f"{'model':<24}", f"{'n':>3}", *(f"{c:>15}" for c in table.columns)]
    lines = [" ".join(head)]
    for row in table.rows:
        lines.append(
            " ".join([f"{row['label']:<24}", f"{row['n']:>3}", *(f"{_cell(row[c], row['n']):>15}" for c in table.columns)])
        )
    lines.append(
        " ".join(
            [f"{'random legal action':<24}", f"{'':>3}", *(f"{100 * table.random_legal[c]:>15.1f}" for c in table.columns)]
        )
    )
    lines.append(" ".join([f"{'records':<24}", f"{'':>3}", *(f"{table.records[c]:>15,d}" for c in table.columns)]))
    return "\n".join(lines)


def accuracy_table_markdown(table: AccuracyTable) -> str:
    """The table in Markdown: top-1 accuracy in %, ``mean ± SEM`` over n seeds."""
    lines = [
        "| model | n | " + " | ".join(table.columns) + " |",
        "|---|---|" + "---|" * len(table.columns),
    ]
    for row in table.rows:
        lines.append(f"| {row['label']} | {row['n']} | " + " | ".join(_cell(row[c], row["n"]) for c in table.columns) + " |")
    lines.append("| random legal action | | " + " | ".join(f"{100 * table.random_legal[c]:.1f}" for c in table.columns) + " |")
    lines.append("| records | | " + " | ".join(f"{table.records[c]:,d}" for c in table.columns) + " |")
    return "\n".join(lines) + "\n"


def write_accuracy_table(table: AccuracyTable, path: str | os.PathLike[str]) -> Path:
    """
    The table as CSV: per group ``model``, ``n``, ``seeds`` and ``<column>_mean``, ``<column>_sem``
    (fractions, not percent); then the random-legal row and the records row.
    """
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["model", "n", "seeds", *(f"{c}_{k}" for c in table.columns for k in ("mean", "sem"))])
        for row in table.rows:
            writer.writerow(
                [row["label"], row["n"], " ".join(map(str, row["seeds"])), *(v for c in table.columns for v in row[c])]
            )
        writer.writerow(["random legal action", "", "", *(v for c in table.columns for v in (table.random_legal[c], ""))])
        writer.writerow(["records", "", "", *(v for c in table.columns for v in (table.records[c], ""))])
    return out
