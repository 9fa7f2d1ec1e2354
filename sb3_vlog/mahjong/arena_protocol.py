"""The paper's Mahjong comparisons over model seeds: Table 1 (a method against the Baseline), Table 2 (four at one table).

Both play duplicate matches (:func:`~sb3_vlog.mahjong.arena.run_arena` with ``duplicate=True``):
every deal (the walls of its 8 hands) is played in every seating, and every pairing or table
plays the same deals, so the luck of the deal falls on every model alike and matches pair by deal.

**Table 1** (:func:`run_table1`): each tested model (a seed of the tested method) plays each
reference model (a seed of the Baseline), or only the reference of the same index
(``pairing="matched"``), two copies against two, in the 6 seatings of every deal. The tested
method's payoff (its two seats summed, points per hand) and match win rate (one of its copies
ranks first; 50% for equal strength) are given

- over model seeds: per tested seed the mean over its pairings' matches, then the mean ± SEM of
  those over the tested seeds (``n`` = tested seeds), and the one-sample t-test of the per-seed
  figures against 0 (payoff) and 50% (win rate);
- over matches: the mean ± SEM of all matches pooled, as the paper's table;
- paired by deal: per deal, tested minus reference (payoff, and match win: +1 for a tested win,
  -1 otherwise), averaged over its seatings and pairings; the paired t-test and the Wilcoxon
  signed-rank test of these differences against 0 (two-sided). This test holds the trained models
  fixed: it says whether these models differ, the seed-level test whether the methods do.

**Table 2** (:func:`run_table2`): table ``k`` seats seed ``k`` of each of the four methods, in the
24 seatings of every deal. Per method the payoff, match win rate, hand win rate, deal-in rate, the
share of matches finished 1st, 2nd, 3rd and 4th and the mean rank, each as the mean ± SEM over the
tables (seed sets) and over all matches pooled; and per pair of methods the paired tests of their
payoff difference by deal.
"""

from __future__ import annotations

import csv
import itertools
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sb3_vlog.mahjong.arena import run_arena
from sb3_vlog.mahjong.arena_stats import RANK_COLUMNS, ArenaResult, PairedTest, mean_sem, paired_test
from sb3_vlog.mahjong.match import seatings
from sb3_vlog.mahjong.players import PlayerLoader, player_name

PAIRINGS = ("all", "matched")
"""Table 1 pairings: every tested model with every reference model, or tested ``i`` with reference ``i``."""


def _pairs(n_tested: int, n_reference: int, pairing: str) -> list[tuple[int, int]]:
    if pairing not in PAIRINGS:
        raise ValueError(f"pairing must be one of {PAIRINGS}, got {pairing!r}.")
    if pairing == "matched":
        if n_tested != n_reference:
            raise ValueError(f"matched pairing needs as many tested as reference models, got {n_tested} and {n_reference}.")
        return [(i, i) for i in range(n_tested)]
    return list(itertools.product(range(n_tested), range(n_reference)))


def _check_models(models: Sequence[Any], what: str) -> None:
    if len(models) < 1:
        raise ValueError(f"give at least one {what} model.")


def _seed_test(values: np.ndarray, null: float) -> dict[str, float]:
    """Mean ± SEM over seeds and the one-sample t-test against ``null`` (nan below 2 seeds)."""
    mean, sem = mean_sem(values)
    test = paired_test(np.asarray(values, dtype=np.float64) - null)
    return {"mean": mean, "sem": sem, "n": int(np.size(values)), "t": test.t, "p_t": test.p_t}


@dataclass
class Table1Result:
    """
    Table 1 over model seeds.

    :param tested: the tested method's models (one per seed)
    :param reference: the reference (Baseline) models
    :param tested_name: the tested method's name
    :param reference_name: the reference method's name
    :param pairings: ``(tested index, reference index, arena result)`` per pairing
    """

    tested: list[str]
    reference: list[str]
    tested_name: str
    reference_name: str
    pairings: list[tuple[int, int, ArenaResult]] = field(default_factory=list)

    @property
    def hands_per_match(self) -> int:
        return self.pairings[0][2].hands_per_match

    @property
    def n_deals(self) -> int:
        return len(self.pairings[0][2].matches) // len(seatings(2))

    def per_seed(self, metric: str) -> np.ndarray:
        """Per tested model, the mean of ``metric`` (``payoff`` or ``match_win``) over its pairings' matches."""
        out = []
        for i in range(len(self.tested)):
            values = [r.per_match()[metric][:, 0] for t, _, r in self.pairings if t == i]
            out.append(float(np.mean(np.concatenate(values))))
        return np.asarray(out)

    def pooled(self, metric: str) -> np.ndarray:
        """``metric`` of the tested side in every match of every pairing."""
        return np.concatenate([r.per_match()[metric][:, 0] for _, _, r in self.pairings])

    def deal_differences(self, metric: str) -> np.ndarray:
        """Per deal, tested minus reference, averaged over its seatings and all pairings."""
        return np.mean([r.paired_differences(metric) for _, _, r in self.pairings], axis=0)

    def summary(self) -> dict[str, Any]:
        """
        The figures of the table: per metric (``payoff``; ``match_win_pct`` in percent) ``seeds``
        (mean, SEM, n, t, p_t over tested seeds), ``matches`` (mean, SEM, n pooled) and ``deals``
        (the paired tests of tested minus reference, :class:`~sb3_vlog.mahjong.arena_stats.PairedTest`).
        """
        out: dict[str, Any] = {
            "tested": self.tested_name,
            "reference": self.reference_name,
            "tested_models": len(self.tested),
            "reference_models": len(self.reference),
            "pairings": len(self.pairings),
            "deals": self.n_deals,
            "matches": sum(len(r.matches) for _, _, r in self.pairings),
            "hands_per_match": self.hands_per_match,
            "test": PairedTest.NAME,
        }
        for metric, name, scale, null in (("payoff", "payoff", 1.0, 0.0), ("match_win", "match_win_pct", 100.0, 50.0)):
            pooled = self.pooled(metric) * scale
            mean, sem = mean_sem(pooled)
            out[name] = {
                "seeds": _seed_test(self.per_seed(metric) * scale, null),
                "matches": {"mean": mean, "sem": sem, "n": int(pooled.size)},
                "deals": paired_test(self.deal_differences(metric)).to_dict(),
            }
        return out


def run_table1(
    tested: Sequence[Any],
    reference: Sequence[Any],
    n_deals: int,
    hands_per_match: int = 8,
    pairing: str = "all",
    seed: int = 0,
    workers: int | None = None,
    loader: str | PlayerLoader | None = None,
    tested_name: str = "tested",
    reference_name: str = "reference",
    progress: bool = True,
) -> Table1Result:
    """
    Table 1 over model seeds (see the module doc): every pairing plays ``n_deals`` deals in their
    6 seatings, ``6 n_deals`` matches.

    :param tested: the tested method's models (paths, ``"random"``, players)
    :param reference: the reference models
    :param n_deals: deals per pairing
    :param hands_per_match: hands per match (8)
    :param pairing: ``"all"`` or ``"matched"`` (:data:`PAIRINGS`)
    :param seed: seed of the deals, the same for every pairing
    :param workers: processes per pairing (``None``: every core)
    :param loader: how model paths are loaded (as :func:`~sb3_vlog.mahjong.arena.run_arena`)
    :param tested_name: the tested method's name in the tables
    :param reference_name: the reference method's name
    :param progress: progress bars
    """
    _check_models(tested, "tested")
    _check_models(reference, "reference")
    if n_deals < 1:
        raise ValueError(f"n_deals must be at least 1, got {n_deals}.")
    pairs = _pairs(len(tested), len(reference), pairing)
    result = Table1Result([player_name(p) for p in tested], [player_name(p) for p in reference], tested_name, reference_name)
    for i, j in pairs:
        arena = run_arena(
            [tested[i], reference[j]],
            n_matches=len(seatings(2)) * n_deals,
            hands_per_match=hands_per_match,
            workers=workers,
            seed=seed,
            loader=loader,
            progress=progress,
            duplicate=True,
        )
        result.pairings.append((i, j, arena))
    return result


def _pm(entry: dict[str, float], digits: int = 1) -> str:
    """``mean ± SEM``, or the mean alone for a single value (a SEM of one seed is no SEM)."""
    if entry.get("n") == 1:
        return f"{entry['mean']:.{digits}f}"
    return f"{entry['mean']:.{digits}f} ± {entry['sem']:.{digits}f}"


def _p(value: float) -> str:
    return "-" if value != value else f"{value:.3g}"  # nan


def format_table1(result: Table1Result) -> str:
    """Table 1 as Markdown: the tested method's payoff and match win rate, the tests below it."""
    s = result.summary()
    pay, win = s["payoff"], s["match_win_pct"]
    lines = [
        f"Table 1 protocol: {s['tested']} (2 seats) against {s['reference']} (2 seats); {s['tested_models']} x "
        f"{s['reference_models']} models in {s['pairings']} pairings, {s['deals']} deals each played in the 6 seatings, "
        f"{s['matches']} matches of {s['hands_per_match']} hands. Payoff: points per hand of the two tested seats summed; "
        "match win: one tested copy ranks first (50% = equal strength).",
        "",
        "| model | payoff (seeds) | match win % (seeds) | payoff (matches) | match win % (matches) |",
        "|---|---|---|---|---|",
        f"| {s['tested']} (n={pay['seeds']['n']} seeds) | {_pm(pay['seeds'])} | {_pm(win['seeds'])} | "
        f"{_pm(pay['matches'])} | {_pm(win['matches'])} |",
        "",
        f"Per tested seed ({s['reference']} seeds averaged): "
        + ", ".join(
            f"{name}: {p:.1f} / {100 * w:.1f}%"
            for name, p, w in zip(result.tested, result.per_seed("payoff"), result.per_seed("match_win"), strict=True)
        ),
        f"Seed-level one-sample t-test (payoff vs 0, win vs 50%): p = {_p(pay['seeds']['p_t'])}, {_p(win['seeds']['p_t'])}.",
    ]
    for name, key, unit in (("payoff", "payoff", "points per hand"), ("match win", "match_win_pct", "(+1 win, -1 loss)")):
        d = s[key]["deals"]
        lines.append(
            f"Tested - reference {name} per deal {unit}: {d['mean']:+.4g} ± {d['sem']:.3g} over {d['n']} deals; "
            f"paired t-test p = {_p(d['p_t'])}, Wilcoxon signed-rank p = {_p(d['p_wilcoxon'])} (two-sided)."
        )
    return "\n".join(lines) + "\n"


def write_table1(result: Table1Result, out_dir: str | os.PathLike[str]) -> list[Path]:
    """
    ``table1.md`` (:func:`format_table1`), ``table1_seeds.csv`` (per tested seed and the method
    row) and ``table1_matches.csv`` (every match: pairing, deal, seating, the tested side's figures).

    :return: the written files
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md = out / "table1.md"
    md.write_text(format_table1(result))
    s = result.summary()
    seeds = out / "table1_seeds.csv"
    with open(seeds, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["row", "model", "payoff", "payoff_sem", "match_win_pct", "match_win_pct_sem", "n"])
        for name, p, w in zip(result.tested, result.per_seed("payoff"), result.per_seed("match_win"), strict=True):
            writer.writerow(["seed", name, p, "", 100 * w, "", 1])
        pay, win = s["payoff"]["seeds"], s["match_win_pct"]["seeds"]
        writer.writerow(["method (over seeds)", s["tested"], pay["mean"], pay["sem"], win["mean"], win["sem"], pay["n"]])
        pay, win = s["payoff"]["matches"], s["match_win_pct"]["matches"]
        writer.writerow(["method (over matches)", s["tested"], pay["mean"], pay["sem"], win["mean"], win["sem"], pay["n"]])
    matches = out / "table1_matches.csv"
    with open(matches, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(
            ["tested", "reference", "match", "deal", "seating", "payoff", "match_win", "hand_win_rate", "deal_in_rate"]
        )
        for i, j, r in result.pairings:
            per = r.per_match()
            for m, match in enumerate(r.matches):
                writer.writerow(
                    [
                        result.tested[i],
                        result.reference[j],
                        match.match,
                        match.deal_index,
                        "".join(map(str, match.seating)),
                        *(per[k][m, 0] for k in ("payoff", "match_win", "hand_win_rate", "deal_in_rate")),
                    ]
                )
    return [md, seeds, matches]


TABLE2_METRICS: tuple[tuple[str, float], ...] = (
    ("payoff", 1.0),
    ("match_win", 100.0),
    ("hand_win_rate", 100.0),
    ("deal_in_rate", 100.0),
    ("mean_rank", 1.0),
    *((name, 100.0) for name in RANK_COLUMNS),
)
"""Table 2's figures and their scale (percent for rates)."""


@dataclass
class Table2Result:
    """
    Table 2 over model seeds.

    :param methods: the four methods' names
    :param models: per method, its models (one per seed); table ``k`` seats model ``k`` of each
    :param tables: the arena result of each table
    """

    methods: list[str]
    models: list[list[str]]
    tables: list[ArenaResult] = field(default_factory=list)

    def per_match(self, table: ArenaResult) -> dict[str, np.ndarray]:
        """A table's per-match figures, with ``mean_rank`` (1-4) and the ``rank<k>_pct`` indicators."""
        per = dict(table.per_match())
        per["mean_rank"] = per["rank"] + 1
        for rank, name in enumerate(RANK_COLUMNS):
            per[name] = (per["rank"] == rank).astype(np.float64)
        return per

    def summary_rows(self) -> list[dict[str, Any]]:
        """
        Per method: each of :data:`TABLE2_METRICS` as mean ± SEM over the tables (``<name>``,
        ``<name>_sem``) and over the matches pooled (``<name>_matches``, ``<name>_matches_sem``).
        """
        pers = [self.per_match(t) for t in self.tables]
        rows = []
        for i, method in enumerate(self.methods):
            row: dict[str, Any] = {
                "method": method,
                "tables": len(self.tables),
                "matches": sum(len(t.matches) for t in self.tables),
            }
            for metric, scale in TABLE2_METRICS:
                per_table = np.asarray([per[metric][:, i].mean() for per in pers]) * scale
                pooled = np.concatenate([per[metric][:, i] for per in pers]) * scale
                row[metric], row[metric + "_sem"] = mean_sem(per_table)
                row[metric + "_matches"], row[metric + "_matches_sem"] = mean_sem(pooled)
            rows.append(row)
        return rows

    def pair_tests(self) -> list[tuple[str, str, PairedTest]]:
        """Per pair of methods, the paired tests of their payoff difference by deal (tables averaged)."""
        out = []
        for a, b in itertools.combinations(range(len(self.methods)), 2):
            d = np.mean([t.paired_differences("payoff", a, b) for t in self.tables], axis=0)
            out.append((self.methods[a], self.methods[b], paired_test(d)))
        return out


def run_table2(
    methods: Sequence[tuple[str, Sequence[Any]]],
    n_deals: int,
    hands_per_match: int = 8,
    seed: int = 0,
    workers: int | None = None,
    loader: str | PlayerLoader | None = None,
    progress: bool = True,
) -> Table2Result:
    """
    Table 2 over model seeds (see the module doc): table ``k`` seats model ``k`` of each method and
    plays ``n_deals`` deals in their 24 seatings, ``24 n_deals`` matches.

    :param methods: four ``(name, models)``, each method with the same number of models (seeds)
    :param n_deals: deals per table
    :param hands_per_match: hands per match (8)
    :param seed: seed of the deals, the same for every table
    :param workers: processes per table (``None``: every core)
    :param loader: how model paths are loaded
    :param progress: progress bars
    """
    if len(methods) != 4:
        raise ValueError(f"Table 2 seats four methods, got {len(methods)}.")
    counts = {name: len(models) for name, models in methods}
    if len(set(counts.values())) != 1 or 0 in counts.values():
        raise ValueError(f"every method needs the same number of models (one per seed; table k seats seed k), got {counts}.")
    if len({name for name, _ in methods}) != 4:
        raise ValueError(f"the four methods need distinct names, got {[name for name, _ in methods]}.")
    if n_deals < 1:
        raise ValueError(f"n_deals must be at least 1, got {n_deals}.")
    result = Table2Result([name for name, _ in methods], [[player_name(m) for m in models] for _, models in methods])
    for k in range(next(iter(counts.values()))):
        result.tables.append(
            run_arena(
                [models[k] for _, models in methods],
                n_matches=len(seatings(4)) * n_deals,
                hands_per_match=hands_per_match,
                workers=workers,
                seed=seed,
                loader=loader,
                progress=progress,
                duplicate=True,
            )
        )
    return result


def format_table2(result: Table2Result) -> str:
    """Table 2 as Markdown (mean ± SEM over tables, n = tables) and the pairwise tests."""
    rows = result.summary_rows()
    n_tables, n_matches = rows[0]["tables"], rows[0]["matches"]
    lines = [
        f"Table 2 protocol: {', '.join(result.methods)} at one table; {n_tables} table(s) (table k seats seed k of each "
        f"method), each playing the same deals in the 24 seatings: {n_matches} matches of {result.tables[0].hands_per_match} "
        f"hands. Mean ± SEM over the {n_tables} tables (in brackets: SEM over the matches).",
        "",
        "| method | payoff | match win % | hand win % | deal-in % | 1st / 2nd / 3rd / 4th % | mean rank |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in rows:

        def cell(metric: str, digits: int = 1, r: dict[str, Any] = row) -> str:
            return f"{r[metric]:.{digits}f} ± {r[metric + '_sem']:.{digits}f} ({r[metric + '_matches_sem']:.{digits}f})"

        shares = " / ".join(f"{row[name]:.1f}" for name in RANK_COLUMNS)
        lines.append(
            f"| {row['method']} | {cell('payoff')} | {cell('match_win')} | {cell('hand_win_rate', 2)} | "
            f"{cell('deal_in_rate', 2)} | {shares} | {cell('mean_rank', 2)} |"
        )
    lines.append("")
    lines.append(f"Payoff differences by deal ({PairedTest.NAME}):")
    for a, b, test in result.pair_tests():
        lines.append(
            f"- {a} - {b}: {test.mean:+.4g} ± {test.sem:.3g} points per hand over {test.n} deals; "
            f"t-test p = {_p(test.p_t)}, Wilcoxon p = {_p(test.p_wilcoxon)}"
        )
    return "\n".join(lines) + "\n"


def write_table2(result: Table2Result, out_dir: str | os.PathLike[str]) -> list[Path]:
    """``table2.md`` (:func:`format_table2`), ``table2.csv`` (:meth:`Table2Result.summary_rows`) and ``table2_matches.csv``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md = out / "table2.md"
    md.write_text(format_table2(result))
    rows = result.summary_rows()
    summary = out / "table2.csv"
    with open(summary, "w", newline="") as f:
        dict_writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        dict_writer.writeheader()
        dict_writer.writerows(rows)
    matches = out / "table2_matches.csv"
    with open(matches, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(
            [
                "table",
                "match",
                "deal",
                "seating",
                "method",
                "model",
                "payoff",
                "match_win",
                "rank",
                "hand_win_rate",
                "deal_in_rate",
            ]
        )
        for k, table in enumerate(result.tables):
            per = table.per_match()
            for m, match in enumerate(table.matches):
                for i, method in enumerate(result.methods):
                    writer.writerow(
                        [
                            k,
                            match.match,
                            match.deal_index,
                            "".join(map(str, match.seating)),
                            method,
                            result.models[i][k],
                            *(per[key][m, i] for key in ("payoff", "match_win", "rank", "hand_win_rate", "deal_in_rate")),
                        ]
                    )
    return [md, summary, matches]
