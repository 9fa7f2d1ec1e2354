"""``train_stats.csv``: the training terms (loss, Q loss, KL, beta) and epsilon over a run, as they go."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback


class TrainStatsLog(BaseCallback):
    """
    Appends one row every ``every`` env steps to a CSV file: the env step, epsilon and the mean of
    each term of :attr:`last_train_stats` over the gradient steps since the last row (sampled after
    each rollout's gradient steps, so it costs no device sync of its own).

    :param path: the CSV file (appended to, so a resumed run continues it)
    :param every: env steps between rows
    """

    def __init__(self, path: str | Path, every: int = 10_000) -> None:
        super().__init__()
        self.path = Path(path)
        self.every = every
        self.next_row = every
        self._sums: dict[str, float] = {}
        self._count = 0
        self._columns: list[str] | None = None

    def resume_at(self, num_timesteps: int) -> None:
        """Continue a resumed run: drop rows written after ``num_timesteps`` and schedule the next one."""
        if self.path.is_file():
            with open(self.path, newline="") as f:
                rows = list(csv.reader(f))
            kept = [rows[0], *(r for r in rows[1:] if int(r[0]) <= num_timesteps)] if rows else []
            with open(self.path, "w", newline="") as f:
                csv.writer(f).writerows(kept)
            if kept:
                self._columns = kept[0][2:]
        self.next_row = (num_timesteps // self.every + 1) * self.every

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        stats = getattr(self.model, "last_train_stats", {})
        if stats and self.model.num_timesteps > getattr(self.model, "learning_starts", 0):
            for name, value in stats.items():
                self._sums[name] = self._sums.get(name, 0.0) + value
            self._count += 1
        if self.num_timesteps >= self.next_row:
            self._write_row()
            while self.next_row <= self.num_timesteps:
                self.next_row += self.every

    def _on_training_end(self) -> None:
        if self._count:
            self._write_row()

    def _write_row(self) -> None:
        if self._columns is None:
            if not self._sums:
                return  # nothing trained yet: the header waits for the first terms
            self._columns = sorted(self._sums)
            new_file = not self.path.is_file() or self.path.stat().st_size == 0
            if new_file:
                with open(self.path, "w", newline="") as f:
                    csv.writer(f).writerow(["timesteps", "exploration_rate", *self._columns])
        means = [self._sums.get(c, np.nan) / max(self._count, 1) for c in self._columns]
        with open(self.path, "a", newline="") as f:
            csv.writer(f).writerow([self.num_timesteps, getattr(self.model, "exploration_rate", np.nan), *means])
        self._sums = {}
        self._count = 0
