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

RANK_COLUMNS = ("rank1_pct", "rank2_pct", "rank3_pct", "rank4_pct")
"""The summary columns of the share of matches finished in each rank (Table 2)."""


def mean_sem(values: np.ndarray) -> tuple[float, float]:
    """Mean and standard error of the mean (0 for a single value)."""
    values = np.asarray(values, dtype=np.float64)
    if values.size == 0:
        return float("nan"), float("nan")
    sem = float(values.std(ddof=1) / np.sqrt(values.size)) if values.size > 1 else 0.0
    return float(values.mean()), sem


@dataclass
class PairedTest:
    """
    Tests of paired differences (one per deal) against zero, both two-sided.

    :param n: differences (deals)
    :param mean: their mean
    :param sem: its standard error
    :param t: the paired t-test's statistic (``mean / sem``, ``n - 1`` degrees of freedom)
    :param p_t: its p-value
    :param p_wilcoxon: the p-value of the Wilcoxon signed-rank test (zero differences dropped;
        nan when all are zero)
    """

    n: int
    mean: float
    sem: float
    t: float
    p_t: float
    p_wilcoxon: float

    NAME = "paired t-test and Wilcoxon signed-rank test over deals, two-sided"

    def to_dict(self) -> dict[str, float]:
        return {"n": self.n, "mean": self.mean, "sem": self.sem, "t": self.t, "p_t": self.p_t, "p_wilcoxon": self.p_wilcoxon}


def paired_test(differences: np.ndarray) -> PairedTest:
    """
    The paired t-test and the Wilcoxon signed-rank test of per-deal differences against 0
    (``scipy.stats.ttest_1samp`` and ``scipy.stats.wilcoxon``, both two-sided).

    :param differences: one difference per deal (e.g. tested minus reference payoff, each averaged
        over the deal's seatings)
    :return: the tests (nan statistics below 2 differences, or when all differences are equal)
    :raises ImportError: without scipy (``pip install 'sb3-vlog[envs]'`` installs it)
    """
    from scipy import stats

    d = np.asarray(differences, dtype=np.float64).reshape(-1)
    mean, sem = mean_sem(d)
    nan = float("nan")
    if d.size < 2 or not np.ptp(d) > 0:
        return PairedTest(int(d.size), mean, sem, nan, nan, nan)
    test = stats.ttest_1samp(d, 0.0)
    p_w = float(stats.wilcoxon(d, zero_method="wilcox").pvalue) if np.any(d != 0) else nan
    return PairedTest(int(d.size), mean, sem, float(test.statistic), float(test.pvalue), p_w)


@dataclass
class ArenaResult:
    """
    All matches of an arena run.

    :param players: display names, by player index
    :param protocol: ``"table1"`` (2 players) or ``"table2"`` (4 players)
    :param hands_per_match: hands per match
    :param matches: the matches, in order
    :param duplicate: whether every deal was played in every seating
    """

    players: list[str]
    protocol: str
    hands_per_match: int
    matches: list[MatchResult] = field(default_factory=list)
    duplicate: bool = False

    def per_match(self) -> dict[str, np.ndarray]:
        """
        Per match and player: ``payoff`` (summed over the player's seats, per hand), ``match_win``,
        ``hand_win_rate`` and ``deal_in_rate`` (averaged over its seats and the hands), and ``rank``
        (0 = first, the best of its seats); ``(matches, players)``.
        """
        n = len(self.players)
        names = ("payoff", "match_win", "hand_win_rate", "deal_in_rate", "rank")
        out = {k: np.zeros((len(self.matches), n)) for k in names}
        for m, r in enumerate(self.matches):
            seating = np.asarray(r.seating)
            ranks = r.seat_ranks
            for i in range(n):
                seats = seating == i
                out["payoff"][m, i] = r.payoffs[:, seats].sum() / self.hands_per_match
                out["match_win"][m, i] = float(seating[r.winner_seat] == i)
                out["hand_win_rate"][m, i] = r.wins[:, seats].mean()
                out["deal_in_rate"][m, i] = r.deal_ins[:, seats].mean()
                out["rank"][m, i] = ranks[seats].min()
        return out

    def deals(self) -> np.ndarray:
        """The deal of each match (its own number unless the matches are duplicate)."""
        return np.asarray([r.deal_index for r in self.matches], dtype=np.int64)

    def per_deal(self, metric: str = "payoff") -> tuple[np.ndarray, np.ndarray]:
        """
        A :meth:`per_match` figure averaged over the matches (seatings) of each deal.

        :return: ``(deals, values)``: the deals in order and ``(deals, players)`` means
        """
        per = self.per_match()[metric]
        deals = self.deals()
        unique, inverse = np.unique(deals, return_inverse=True)
        sums = np.zeros((unique.shape[0], per.shape[1]))
        np.add.at(sums, inverse, per)
        return unique, sums / np.bincount(inverse)[:, None]

    def paired_differences(self, metric: str = "payoff", first: int = 0, second: int = 1) -> np.ndarray:
        """
        Per deal, player ``first``'s figure minus player ``second``'s, each averaged over the deal's
        seatings: with duplicate matches both played the deal from the same seats, so the luck of
        the deal cancels. For Table 1 with ``match_win``, ``first`` wins exactly when ``second`` does not.
        """
        _, values = self.per_deal(metric)
        return values[:, first] - values[:, second]

    def rank_distribution(self) -> np.ndarray:
        """``(players, 4)``: the share of matches each player finished in each rank (its best seat)."""
        ranks = self.per_match()["rank"].astype(np.int64)
        return np.stack(
            [np.bincount(ranks[:, i], minlength=4)[:4] / max(len(self.matches), 1) for i in range(len(self.players))]
        )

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
            if self.protocol == "table2":
                row["mean_rank"], row["mean_rank_sem"] = mean_sem(per["rank"][:, i] + 1)
                for rank, name in enumerate(RANK_COLUMNS):
                    row[name], row[name + "_sem"] = mean_sem(100.0 * (per["rank"][:, i] == rank))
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
    if result.protocol == "table2":
        lines[1] += f" {'1st/2nd/3rd/4th %':>24}"
    for row in result.summary_rows():
        line = (
            f"{row['player'][-30:]:<30} {row['role']:<9} {row['payoff']:>9.1f} ± {row['payoff_sem']:<5.1f}"
            f" {row['match_win_pct']:>6.1f} ± {row['match_win_pct_sem']:<5.1f}"
            f" {row['hand_win_rate_pct']:>6.2f} ± {row['hand_win_rate_pct_sem']:<5.2f}"
            f" {row['deal_in_rate_pct']:>6.2f} ± {row['deal_in_rate_pct_sem']:<5.2f}"
        )
        if result.protocol == "table2":
            shares = "/".join(f"{row[name]:.1f}" for name in RANK_COLUMNS)
            line += f" {shares:>24}"
        lines.append(line)
    if result.protocol == "table1" and result.duplicate and len(result.matches) > 6:
        for metric, unit in (("payoff", "points per hand"), ("match_win", "match wins")):
            test = paired_test(result.paired_differences(metric))
            lines.append(
                f"tested - reference {metric}, per deal over its 6 seatings: {test.mean:+.4g} ± {test.sem:.3g} {unit} "
                f"({test.n} deals); paired t-test p = {test.p_t:.3g}, Wilcoxon signed-rank p = {test.p_wilcoxon:.3g}"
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
