"""The figures of an arena run: per-match and summary statistics (mean and SEM), the printed table and the CSV files.

:mod:`sb3_vlog.mahjong.arena` re-exports every name of this module.
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sb3_vlog.mahjong.match import MatchResult


def mean_sem(values: np.ndarray) -> tuple[float, float]:
    """Mean and standard error of the mean (0 for a single value)."""
    values = np.asarray(values, dtype=np.float64)
    if values.size == 0:
        return float("nan"), float("nan")
    sem = float(values.std(ddof=1) / np.sqrt(values.size)) if values.size > 1 else 0.0
    return float(values.mean()), sem


@dataclass
class ArenaResult:
    """
    All matches of an arena run.

    :param players: display names, by player index
    :param protocol: ``"table1"`` (2 players) or ``"table2"`` (4 players)
    :param hands_per_match: hands per match
    :param matches: the matches, in order
    """

    players: list[str]
    protocol: str
    hands_per_match: int
    matches: list[MatchResult] = field(default_factory=list)

    def per_match(self) -> dict[str, np.ndarray]:
        """
        Per match and player: ``payoff`` (summed over the player's seats, per hand), ``match_win``,
        ``hand_win_rate`` and ``deal_in_rate`` (averaged over its seats and the hands); ``(matches, players)``.
        """
        n = len(self.players)
        out = {k: np.zeros((len(self.matches), n)) for k in ("payoff", "match_win", "hand_win_rate", "deal_in_rate")}
        for m, r in enumerate(self.matches):
            seating = np.asarray(r.seating)
            for i in range(n):
                seats = seating == i
                out["payoff"][m, i] = r.payoffs[:, seats].sum() / self.hands_per_match
                out["match_win"][m, i] = float(seating[r.winner_seat] == i)
                out["hand_win_rate"][m, i] = r.wins[:, seats].mean()
                out["deal_in_rate"][m, i] = r.deal_ins[:, seats].mean()
        return out

    def summary_rows(self) -> list[dict[str, Any]]:
        """One row per player: every figure as mean and SEM over matches (rates in percent)."""
        per = self.per_match()
        rows = []
        for i, name in enumerate(self.players):
            role = ("tested", "reference")[i] if self.protocol == "table1" else "player"
            row: dict[str, Any] = {"player": name, "role": role, "seats": 2 if self.protocol == "table1" else 1}
            for key, scale in (("payoff", 1.0), ("match_win", 100.0), ("hand_win_rate", 100.0), ("deal_in_rate", 100.0)):
                mean, sem = mean_sem(per[key][:, i] * scale)
                name_out = key + "_pct" if scale != 1.0 else key
                row[name_out] = mean
                row[name_out + "_sem"] = sem
            row["matches"] = len(self.matches)
            rows.append(row)
        return rows


def format_summary(result: ArenaResult) -> str:
    """A table of the summary, ``mean ± SEM``."""
    head = (
        f"protocol {result.protocol} ({'2 tested + 2 reference seats' if result.protocol == 'table1' else '4 players'}), "
        f"{len(result.matches)} matches of {result.hands_per_match} hands; payoff = points per hand"
        + (" (the two seats summed)" if result.protocol == "table1" else "")
    )
    lines = [head, f"{'player':<30} {'role':<9} {'payoff':>16} {'match win %':>14} {'hand win %':>14} {'deal-in %':>14}"]
    for row in result.summary_rows():
        lines.append(
            f"{row['player'][-30:]:<30} {row['role']:<9} {row['payoff']:>9.1f} ± {row['payoff_sem']:<5.1f}"
            f" {row['match_win_pct']:>6.1f} ± {row['match_win_pct_sem']:<5.1f}"
            f" {row['hand_win_rate_pct']:>6.2f} ± {row['hand_win_rate_pct_sem']:<5.2f}"
            f" {row['deal_in_rate_pct']:>6.2f} ± {row['deal_in_rate_pct_sem']:<5.2f}"
        )
    return "\n".join(lines)


def write_csv(result: ArenaResult, path: str | os.PathLike[str]) -> list[Path]:
    """
    Write the summary to ``path`` and the per-match figures to ``<stem>_matches.csv`` beside it.

    :return: the two paths
    """
    summary_path = Path(path)
    summary_path.parent.mkdir(parents=True, exist_ok=True)
    rows = result.summary_rows()
    with open(summary_path, "w", newline="") as f:
        dict_writer = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        dict_writer.writeheader()
        dict_writer.writerows(rows)
    matches_path = summary_path.with_name(summary_path.stem + "_matches.csv")
    per = result.per_match()
    with open(matches_path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["match", "seating", "player", *per.keys()])
        for m, r in enumerate(result.matches):
            for i, name in enumerate(result.players):
                writer.writerow([r.match, "".join(map(str, r.seating)), name, *(per[k][m, i] for k in per)])
    return [summary_path, matches_path]
