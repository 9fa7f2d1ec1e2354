"""Keeping the best model by a validation metric, and early stopping when it stops improving.

The metric is one of the curve's (:mod:`sb3_vlog.offline.curves`):

- ``"accuracy"`` (the default of the trainer and of ``sb3-vlog mahjong train``): top-1 agreement
  of the greedy legal action with the recorded action on the validation records, higher is
  better. It means the same for every method and both objectives, and does not depend on the
  reward scale, on the target network or on VLOG's adaptive beta.
- ``"loss"``: the training objective on the validation records, lower is better. For behaviour
  cloning it is the held-out cross-entropy (plus the KL term of VLOG), the usual overfitting
  signal. For CQL it moves with the target network (copied every ``target_update_interval``
  steps) and, for VLOG, with beta, which is why it is not the default.

Early stopping ends training after ``patience`` evaluations in a row without an improvement of
more than ``min_delta``; ``patience=0`` never stops.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

SELECTION_METRICS: dict[str, str] = {"accuracy": "max", "loss": "min"}
"""The metrics a best model can be kept by, and whether higher (``max``) or lower (``min``) is better."""


@dataclass
class ModelSelection:
    """
    The best evaluation so far and how many evaluations since it improved.

    :param metric: ``"accuracy"`` or ``"loss"`` (:data:`SELECTION_METRICS`)
    :param patience: evaluations without improvement before :attr:`should_stop` (0: never)
    :param min_delta: how much better than the best a value must be to count as an improvement
    """

    metric: str = "accuracy"
    patience: int = 0
    min_delta: float = 0.0
    best_value: float = math.nan
    best_step: int = -1
    since_best: int = 0

    def __post_init__(self) -> None:
        if self.metric not in SELECTION_METRICS:
            raise ValueError(f"the best-model metric must be one of {sorted(SELECTION_METRICS)}, got {self.metric!r}.")
        if isinstance(self.patience, bool) or not isinstance(self.patience, int) or self.patience < 0:
            raise ValueError(f"early-stopping patience must be an integer >= 0, got {self.patience!r}.")
        if not (math.isfinite(self.min_delta) and self.min_delta >= 0):
            raise ValueError(f"early-stopping min_delta must be finite and >= 0, got {self.min_delta!r}.")

    @property
    def higher_is_better(self) -> bool:
        return SELECTION_METRICS[self.metric] == "max"

    def update(self, step: int, value: float) -> bool:
        """
        Count one evaluation.

        :param step: its gradient step
        :param value: its metric (a nan never improves)
        :return: whether it is the new best
        """
        if math.isnan(value):
            improved = False
        elif math.isnan(self.best_value):
            improved = True
        else:
            gain = value - self.best_value if self.higher_is_better else self.best_value - value
            improved = gain > self.min_delta
        if improved:
            self.best_value, self.best_step, self.since_best = float(value), int(step), 0
        else:
            self.since_best += 1
        return improved

    @property
    def should_stop(self) -> bool:
        """Whether ``patience`` evaluations in a row have not improved (never with ``patience=0``)."""
        return self.patience > 0 and self.since_best >= self.patience


def make_selection(
    best_metric: str | None, eval_freq: int, patience: int = 0, min_delta: float = 0.0
) -> ModelSelection | None:
    """
    The model selection of a run, checked.

    :param best_metric: ``"accuracy"``, ``"loss"`` or ``None`` (no best model, no early stopping)
    :param eval_freq: gradient steps between evaluations (early stopping needs them)
    :param patience: early-stopping patience in evaluations (0: never stop)
    :param min_delta: the improvement that resets the patience
    :raises ValueError: for a bad setting, or early stopping without evaluations or a metric
    """
    if patience and (best_metric is None or not eval_freq):
        raise ValueError(
            "early stopping needs periodic evaluations and a metric: set eval_freq > 0 (--eval-freq) and best_metric "
            f"(--best-metric), got eval_freq={eval_freq}, best_metric={best_metric!r}."
        )
    selection = ModelSelection(best_metric or "accuracy", patience, min_delta)  # checks the settings in any case
    return selection if best_metric is not None else None
