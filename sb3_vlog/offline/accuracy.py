"""Top-1 agreement of a model with the recorded (human) actions, overall and per decision type."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from tqdm import tqdm

from sb3_vlog.common.base import GuidedDQNBase
from sb3_vlog.mahjong.actions import DECISION_TYPE_NAMES
from sb3_vlog.mahjong.dataset import MahjongDataset


@dataclass
class AccuracyReport:
    """
    Agreement of greedy legal actions with the dataset's actions on a split.

    :param split: the split evaluated
    :param records: records evaluated
    :param correct: records where the model chose the recorded action
    :param random_legal: the expected agreement of a uniformly random legal action, ``sum 1/|legal|``
    :param per_type: per decision type name: ``records``, ``correct``, ``random_legal``
    """

    split: str
    records: int
    correct: int
    random_legal: float
    per_type: dict[str, dict[str, float]] = field(default_factory=dict)

    @property
    def accuracy(self) -> float:
        """Overall top-1 agreement (nan without records)."""
        return self.correct / self.records if self.records else float("nan")

    @property
    def random_legal_accuracy(self) -> float:
        """What a uniformly random legal action would agree on, in expectation."""
        return self.random_legal / self.records if self.records else float("nan")

    def type_accuracy(self, name: str) -> float:
        """Agreement on one decision type (nan when it has no record)."""
        row = self.per_type[name]
        return row["correct"] / row["records"] if row["records"] else float("nan")

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AccuracyReport:
        """The report of a :meth:`to_dict` (e.g. read back from a run's ``result.json``)."""
        per_type = {
            name: {key: row[key] for key in ("records", "correct", "random_legal")} for name, row in data["per_type"].items()
        }
        return cls(str(data["split"]), int(data["records"]), int(data["correct"]), float(data["random_legal"]), per_type)

    def to_dict(self) -> dict[str, Any]:
        """Everything as plain JSON-able values, with the accuracies."""
        out = asdict(self)
        out["accuracy"] = self.accuracy
        out["random_legal_accuracy"] = self.random_legal_accuracy
        for name, row in out["per_type"].items():
            row["accuracy"] = self.type_accuracy(name)
            row["random_legal_accuracy"] = row["random_legal"] / row["records"] if row["records"] else float("nan")
        return out


def acting_observation(model: GuidedDQNBase, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The keys the model acts on (executor keys; the Oracle method also gets the oracle keys)."""
    keys = getattr(model.policy, "acting_keys", None)
    return dict(observations) if keys is None else {k: observations[k] for k in keys}


def evaluate_accuracy(
    model: GuidedDQNBase,
    dataset: MahjongDataset,
    split: str = "validation",
    batch_size: int = 4096,
    max_records: int | None = None,
    progress: bool = False,
) -> AccuracyReport:
    """
    Greedy action over the legal actions (``model.predict(obs, action_masks=mask, deterministic=True)``)
    for every record of ``split``, compared with the recorded action. The model sees only the
    observation keys it acts on, so methods that act without the oracle never receive it.

    :param model: a trained model
    :param dataset: the dataset
    :param split: ``"validation"`` (held out by game) or ``"train"``
    :param batch_size: records per ``predict`` call
    :param max_records: evaluate only the first records of the split (``None``: all)
    :param progress: show a progress bar
    """
    n_types = len(DECISION_TYPE_NAMES)
    records = np.zeros(n_types, dtype=np.int64)
    correct = np.zeros(n_types, dtype=np.int64)
    random_legal = np.zeros(n_types, dtype=np.float64)
    total = dataset.n_records(split) if max_records is None else min(max_records, dataset.n_records(split))
    seen = 0
    bar = tqdm(total=total, desc=f"accuracy ({split})", unit="rec", disable=not progress)
    for batch in dataset.iterate(split, batch_size=batch_size, augment=False, device="cpu"):
        n = min(batch.actions.shape[0], total - seen)
        if n <= 0:
            break
        obs = {k: v[:n].numpy() for k, v in batch.observations.items()}
        masks = batch.action_masks[:n].numpy()
        actions, _ = model.predict(acting_observation(model, obs), action_masks=masks, deterministic=True)
        hit = np.asarray(actions).reshape(-1) == batch.actions[:n].numpy().reshape(-1)
        types = batch.decision_types[:n].numpy()
        records += np.bincount(types, minlength=n_types)
        correct += np.bincount(types, weights=hit, minlength=n_types).astype(np.int64)
        random_legal += np.bincount(types, weights=1.0 / masks.sum(axis=1), minlength=n_types)
        seen += n
        bar.update(n)
    bar.close()
    per_type = {
        name: {"records": int(records[i]), "correct": int(correct[i]), "random_legal": float(random_legal[i])}
        for i, name in enumerate(DECISION_TYPE_NAMES)
    }
    return AccuracyReport(split, int(records.sum()), int(correct.sum()), float(random_legal.sum()), per_type)


def format_accuracy(report: AccuracyReport) -> str:
    """A table: records, top-1 agreement and the random-legal baseline, per decision type and overall."""
    lines = [f"{'decision type':<14} {'records':>8} {'accuracy':>9} {'random legal':>13}"]

    def row(name: str, n: int, acc: float, rnd: float) -> str:
        return f"{name:<14} {n:>8d} {100 * acc:>8.2f}% {100 * rnd:>12.2f}%"

    for name, r in report.per_type.items():
        if r["records"]:
            lines.append(row(name, int(r["records"]), report.type_accuracy(name), r["random_legal"] / r["records"]))
        else:
            lines.append(f"{name:<14} {0:>8d} {'-':>9} {'-':>13}")
    lines.append(row("overall", report.records, report.accuracy, report.random_legal_accuracy))
    return "\n".join(lines)
