"""Duplicate deals, ranks, the paired tests, and the Table 1 / Table 2 protocols over model seeds (tiny scripted players)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from sb3_vlog.commands import main
from sb3_vlog.mahjong.arena import ArenaResult, MatchResult, run_arena
from sb3_vlog.mahjong.arena_protocol import format_table1, run_table1, run_table2, write_table1, write_table2
from sb3_vlog.mahjong.arena_stats import format_summary, paired_test

from .test_mahjong_arena import greedy, never_win


def first_legal(obs, mask):  # type: ignore[no-untyped-def]
    """Deterministic: the same action in the same state, whoever plays it."""
    return int(np.flatnonzero(mask)[0])


def test_duplicate_matches_share_the_deal_in_every_seating() -> None:
    r = run_arena([first_legal, first_legal], n_matches=12, hands_per_match=2, workers=1, progress=False, duplicate=True)
    assert r.duplicate and r.deals().tolist() == [0] * 6 + [1] * 6
    assert [m.seating for m in r.matches[:6]] == [m.seating for m in r.matches[6:]]
    # the same player in every seat: every seating of a deal is the same game
    for deal in (0, 1):
        games = [m.payoffs for m in r.matches if m.deal == deal]
        assert all(np.array_equal(games[0], g) for g in games[1:])
    assert not np.array_equal(r.matches[0].payoffs, r.matches[6].payoffs)
    # without duplicate each match has its own deal (as before)
    single = run_arena([first_legal, first_legal], n_matches=2, hands_per_match=2, workers=1, progress=False)
    assert single.deals().tolist() == [0, 1] and not np.array_equal(single.matches[0].payoffs, single.matches[1].payoffs)
    with pytest.raises(ValueError, match="multiple of 6"):
        run_arena(["random", "random"], n_matches=7, workers=1, progress=False, duplicate=True)


def test_ranks_and_per_deal_differences_from_known_matches() -> None:
    pay = np.array([[1000.0, -1000.0, 0.0, 0.0], [0.0, 0.0, 2000.0, -2000.0]])  # totals 1000, -1000, 2000, -2000
    none = np.zeros((2, 4), dtype=bool)
    m0 = MatchResult(0, (0, 1, 0, 1), pay, none, none, deal=0)
    m1 = MatchResult(1, (1, 0, 0, 1), pay, none, none, deal=0)
    m2 = MatchResult(2, (0, 0, 1, 1), -pay, none, none, deal=1)
    assert m0.seat_ranks.tolist() == [1, 2, 0, 3]
    tie = MatchResult(0, (0, 1, 2, 3), np.array([[0.0, 1000.0, 1000.0, -2000.0]]), none[:1], none[:1])
    assert tie.seat_ranks.tolist() == [2, 0, 1, 3] and tie.winner_seat == 1  # ties go to the lower seat
    r = ArenaResult(["A", "B"], "table1", 2, [m0, m1, m2], duplicate=True)
    per = r.per_match()
    # A's best seat: m0 seat 2 and m1 seat 2 first (2000); m2 seat 1 second (1000, behind B's seat 3)
    assert per["rank"][:, 0].tolist() == [0, 0, 1]
    # payoff per hand of A: m0 (1000 + 2000) / 2, m1 (-1000 + 2000) / 2, m2 (-1000 + 1000) / 2; B the opposite
    deals, values = r.per_deal("payoff")
    assert deals.tolist() == [0, 1] and values[:, 0].tolist() == [1000.0, 0.0]
    np.testing.assert_allclose(r.paired_differences("payoff"), [2000.0, 0.0])
    np.testing.assert_allclose(r.paired_differences("match_win"), [1.0, -1.0])  # deal 0: A won both; deal 1: B won


def test_paired_test_matches_scipy() -> None:
    d = np.array([1.0, 2.0, -0.5, 3.0, 0.0, 1.5])
    test = paired_test(d)
    assert test.n == 6 and test.mean == pytest.approx(d.mean()) and test.sem == pytest.approx(stats.sem(d))
    assert test.p_t == pytest.approx(stats.ttest_1samp(d, 0).pvalue) and test.t == pytest.approx(d.mean() / stats.sem(d))
    assert test.p_wilcoxon == pytest.approx(stats.wilcoxon(d).pvalue)
    assert np.isnan(paired_test(np.zeros(5)).p_t) and np.isnan(paired_test(np.ones(1)).p_wilcoxon)


def test_table1_over_model_seeds(tmp_path: Path) -> None:
    result = run_table1(
        [greedy, greedy], ["random", never_win], n_deals=2, hands_per_match=2, pairing="matched", workers=1,
        tested_name="greedy", reference_name="weak", progress=False,
    )  # fmt: skip
    assert [(i, j) for i, j, _ in result.pairings] == [(0, 0), (1, 1)] and result.n_deals == 2
    # every pairing plays the same deals
    walls = [[m.deal for m in r.matches] for _, _, r in result.pairings]
    assert walls[0] == walls[1] == [0] * 6 + [1] * 6
    s = result.summary()
    assert s["matches"] == 24 and s["payoff"]["seeds"]["n"] == 2 and s["payoff"]["matches"]["n"] == 24
    assert s["payoff"]["seeds"]["mean"] == pytest.approx(result.pooled("payoff").mean())  # equal matches per seed
    assert s["payoff"]["deals"]["n"] == 2 and s["payoff"]["deals"]["mean"] > 0  # the greedy player is stronger
    win = result.deal_differences("match_win")
    np.testing.assert_allclose(win, 2 * np.mean([r.per_deal("match_win")[1][:, 0] for _, _, r in result.pairings], axis=0) - 1)
    text = format_table1(result)
    assert "| greedy (n=2 seeds) |" in text and "paired t-test p = " in text and "Wilcoxon signed-rank p = " in text
    md, seeds, matches = write_table1(result, tmp_path / "t1")
    assert md.read_text() == text
    rows = list(csv.DictReader(seeds.read_text().splitlines()))
    assert [row["row"] for row in rows] == ["seed", "seed", "method (over seeds)", "method (over matches)"]
    assert len(list(csv.DictReader(matches.read_text().splitlines()))) == 24
    all_pairs = run_table1(["random"], ["random", "random"], n_deals=1, hands_per_match=1, workers=1, progress=False)
    assert [(i, j) for i, j, _ in all_pairs.pairings] == [(0, 0), (0, 1)]
    with pytest.raises(ValueError, match="as many tested as reference"):
        run_table1(["random"], ["random", "random"], n_deals=1, pairing="matched", progress=False)


def test_table2_over_model_seeds(tmp_path: Path) -> None:
    methods = [("greedy", [greedy]), ("random", ["random"]), ("never win", [never_win]), ("first", [first_legal])]
    result = run_table2(methods, n_deals=1, hands_per_match=2, workers=1, progress=False)
    assert len(result.tables) == 1 and len(result.tables[0].matches) == 24
    rows = {row["method"]: row for row in result.summary_rows()}
    assert sum(row["match_win"] for row in rows.values()) == pytest.approx(100.0)
    for row in rows.values():
        assert sum(row[f"rank{k}_pct"] for k in range(1, 5)) == pytest.approx(100.0)
        assert 1.0 <= row["mean_rank"] <= 4.0 and row["rank1_pct"] == pytest.approx(row["match_win"])
    assert rows["never win"]["hand_win_rate"] == 0.0
    assert len(result.pair_tests()) == 6
    summary = format_summary(result.tables[0])
    assert "1st/2nd/3rd/4th %" in summary
    md, _, matches = write_table2(result, tmp_path / "t2")
    assert "| greedy |" in md.read_text() and "greedy - random" in md.read_text()
    assert len(list(csv.DictReader(matches.read_text().splitlines()))) == 24 * 4
    with pytest.raises(ValueError, match="same number of models"):
        run_table2([("a", ["random"]), ("b", ["random", "random"]), ("c", ["random"]), ("d", ["random"])], n_deals=1)
    with pytest.raises(ValueError, match="four methods"):
        run_table2(methods[:3], n_deals=1)


def test_table_commands(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["mahjong", "table1", "--tested", "random", "random", "--reference", "random", "--deals", "1", "--hands", "1"]
    assert main([*args, "--jobs", "1", "--out", str(tmp_path / "t1"), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "Table 1 protocol: tested (2 seats) against reference" in out and (tmp_path / "t1" / "table1.md").is_file()
    args = ["mahjong", "table2", "--deals", "1", "--hands", "1", "--jobs", "1", "--out", str(tmp_path / "t2"), "--no-progress"]
    for name in ("a", "b", "c", "d"):
        args += ["--method", name, "random"]
    assert main(args) == 0
    assert "Table 2 protocol: a, b, c, d" in capsys.readouterr().out
    assert main(["mahjong", "table2", "--method", "a", "random", "--deals", "1", "--out", str(tmp_path / "x")]) == 2
    assert "four methods" in capsys.readouterr().err
    args = ["mahjong", "arena", "random", "random", "--matches", "12", "--hands", "1", "--jobs", "1", "--duplicate"]
    assert main(args) == 0
    assert "paired t-test p = " in capsys.readouterr().out
    assert main([*args[:4], "--matches", "7", "--duplicate"]) == 2
    assert "multiple of 6" in capsys.readouterr().err
