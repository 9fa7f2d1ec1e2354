"""Arena: protocols, statistics, determinism across worker counts, player kinds and loaders."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from sb3_vlog.mahjong.actions import PASS_RESPONSE, RIICHI, RON, TSUMO
from sb3_vlog.mahjong.arena import (
    ArenaResult,
    MatchResult,
    RandomPlayer,
    mean_sem,
    play_match,
    run_arena,
    seatings,
    write_csv,
)


class PredictPlayer:
    """SB3-style: predict(obs, action_masks=..., deterministic=...) -> (action, state); always the first legal action."""

    def __init__(self) -> None:
        self.calls = 0

    def predict(self, obs, action_masks=None, deterministic=False):  # type: ignore[no-untyped-def]
        assert obs["observation"].shape == (93, 34) and obs["oracle"].shape == (18, 34) and deterministic
        self.calls += 1
        return np.array([int(np.flatnonzero(action_masks)[0])]), None


def never_win(obs, mask):  # type: ignore[no-untyped-def]
    legal = [a for a in np.flatnonzero(mask) if a not in (RON, TSUMO)]
    return int(np.random.choice(legal))


def greedy(obs, mask):  # type: ignore[no-untyped-def]
    """Wins and declares riichi when it can, never calls, discards the tile with the fewest neighbours."""
    for a in (RON, TSUMO, RIICHI):
        if mask[a]:
            return a
    if mask[PASS_RESPONSE]:
        return PASS_RESPONSE
    counts = obs["observation"][0:4].sum(axis=0).astype(float)  # planes 0-3: at least 1, 2, 3, 4 copies in hand
    legal = np.flatnonzero(mask[:37])
    if legal.size == 0:
        return int(np.flatnonzero(mask)[0])

    def connectivity(a: int) -> float:
        t = a if a < 34 else (4, 13, 22)[a - 34]
        s = 2 * counts[t]
        for d in (-2, -1, 1, 2):
            u = t + d
            if t < 27 and 0 <= u < 27 and u // 9 == t // 9:
                s += counts[u] * (1.0 if abs(d) == 1 else 0.5)
        return s

    return int(min(legal, key=connectivity))


def test_seatings() -> None:
    two = seatings(2)
    assert len(two) == 6 and all(sorted(s) == [0, 0, 1, 1] for s in two)
    # over a full rotation every seat holds each player equally often
    assert (np.array(two) == 0).sum(axis=0).tolist() == [3, 3, 3, 3]
    assert len(seatings(4)) == 24 and (np.array(seatings(4)) == 2).sum(axis=0).tolist() == [6, 6, 6, 6]
    with pytest.raises(ValueError):
        seatings(3)


def test_statistics_from_known_matches() -> None:
    pay = np.array([[1000.0, -1000.0, 0.0, 0.0], [0.0, 0.0, 2000.0, -2000.0]])
    wins = np.array([[True, False, False, False], [False, False, True, False]])
    deal = np.array([[False, True, False, False], [False, False, False, True]])
    m0 = MatchResult(0, (0, 1, 0, 1), pay, wins, deal)  # player 0 in seats 0 and 2
    m1 = MatchResult(1, (1, 0, 0, 1), -pay, ~wins, deal)
    r = ArenaResult(["A", "B"], "table1", 2, [m0, m1])
    per = r.per_match()
    np.testing.assert_allclose(per["payoff"][:, 0], [1500.0, -500.0])  # (1000 + 2000) / 2 hands, (0 - 1000) / 2
    np.testing.assert_allclose(per["payoff"].sum(axis=1), 0.0)
    assert per["match_win"][:, 0].tolist() == [1.0, 0.0]  # m0: seat 2 tops (+2000); m1: seat 3 tops (+2000), a B
    np.testing.assert_allclose(per["hand_win_rate"][:, 0], [0.5, 0.75])  # m1: ~wins in seats 1, 2
    np.testing.assert_allclose(per["deal_in_rate"][:, 1], [0.5, 0.25])
    rows = r.summary_rows()
    assert rows[0]["payoff"] == pytest.approx(500.0) and rows[0]["payoff_sem"] == pytest.approx(1000.0)
    assert rows[0]["match_win_pct"] + rows[1]["match_win_pct"] == pytest.approx(100.0)
    assert mean_sem(np.array([1.0, 2.0, 3.0, 4.0])) == pytest.approx((2.5, np.std([1, 2, 3, 4], ddof=1) / 2))
    # ties go to the lower seat
    tie = MatchResult(0, (0, 1, 2, 3), np.array([[0.0, 1000.0, 1000.0, -2000.0]]), wins[:1], deal[:1])
    assert tie.winner_seat == 1


def test_table1_with_random_players_and_csv(tmp_path: Path) -> None:
    r = run_arena(["random", "random"], n_matches=6, hands_per_match=2, workers=1, progress=False)
    assert r.protocol == "table1" and len(r.matches) == 6
    assert [m.seating for m in r.matches] == seatings(2)
    per = r.per_match()
    # two copies each: the match winner is one of the two players, and payoffs sum to minus the riichi sticks left
    np.testing.assert_array_equal(per["match_win"].sum(axis=1), 1.0)
    assert (per["payoff"].sum(axis=1) <= 0).all() and (per["payoff"].sum(axis=1) * 2 % 1000 == 0).all()
    summary, matches = write_csv(r, tmp_path / "arena.csv")
    rows = list(csv.DictReader(summary.read_text().splitlines()))
    assert [row["role"] for row in rows] == ["tested", "reference"]
    assert float(rows[0]["payoff"]) == pytest.approx(per["payoff"][:, 0].mean())
    assert len(list(csv.DictReader(matches.read_text().splitlines()))) == 12


def test_results_do_not_depend_on_workers() -> None:
    players = ["random", never_win, "random", PredictPlayer()]
    one = run_arena(players, n_matches=4, hands_per_match=2, workers=1, seed=7, progress=False)
    two = run_arena(players, n_matches=4, hands_per_match=2, workers=2, seed=7, progress=False)
    assert one.protocol == "table2"
    for a, b in zip(one.matches, two.matches, strict=True):
        assert a.seating == b.seating
        np.testing.assert_array_equal(a.payoffs, b.payoffs)
    other = run_arena(players, n_matches=4, hands_per_match=2, workers=1, seed=8, progress=False)
    assert any(not np.array_equal(a.payoffs, b.payoffs) for a, b in zip(one.matches, other.matches, strict=True))


def test_one_worker_plays_with_torch_threads_and_puts_them_back() -> None:
    """In this process (``workers=1``) the matches run with ``torch_threads`` (torch's default
    count beside busy cores made them 8 times slower), and the caller's count is restored."""
    import torch

    seen: list[int] = []

    def recording(obs, mask):  # type: ignore[no-untyped-def]
        seen.append(torch.get_num_threads())
        return never_win(obs, mask)

    before = torch.get_num_threads()
    try:
        torch.set_num_threads(3)
        run_arena([recording, "random"], n_matches=1, hands_per_match=1, workers=1, torch_threads=1, progress=False)
        assert seen and set(seen) == {1}
        assert torch.get_num_threads() == 3
        seen.clear()
        run_arena([recording, "random"], n_matches=1, hands_per_match=1, workers=1, torch_threads=None, progress=False)
        assert set(seen) == {3}
    finally:
        torch.set_num_threads(before)


def test_hand_win_and_deal_in_bookkeeping() -> None:
    r = run_arena([greedy, never_win, never_win, never_win], n_matches=6, hands_per_match=8, workers=1, progress=False)
    per = r.per_match()
    assert (per["hand_win_rate"][:, 1:] == 0).all()  # players that never declare a win never win a hand
    assert per["hand_win_rate"][:, 0].mean() > 0.05
    assert (per["deal_in_rate"][:, 0] == 0).all()  # nobody else rons, so the winner never deals in
    assert per["deal_in_rate"][:, 1:].sum() > 0
    for m in r.matches:
        winners = np.flatnonzero(m.wins.any(axis=0))
        assert all(m.seating[s] == 0 for s in winners)


def test_table1_detects_a_stronger_player() -> None:
    r = run_arena([greedy, "random"], n_matches=6, hands_per_match=8, workers=2, progress=False)
    tested, reference = r.summary_rows()
    assert tested["payoff"] > 500 and tested["match_win_pct"] > 50 and tested["hand_win_rate_pct"] > 5
    assert reference["payoff"] < 0


def test_player_kinds_loaders_and_errors(tmp_path: Path) -> None:
    predict = PredictPlayer()
    payoffs, wins, deal_ins = play_match([predict, RandomPlayer(0), RandomPlayer(1), RandomPlayer(2)], seed=0, hands=1)
    assert predict.calls > 0 and payoffs.shape == wins.shape == deal_ins.shape == (1, 4)
    with pytest.raises(ValueError, match="not legal"):
        play_match([lambda obs, mask: 53 if not mask[53] else 0] * 4, seed=0, hands=1)
    model = tmp_path / "model.zip"
    model.write_bytes(b"x")
    with pytest.raises(ValueError, match="loader"):
        run_arena([str(model), "random"], n_matches=1, hands_per_match=1, workers=1, progress=False)
    with pytest.raises(FileNotFoundError, match="no such file"):
        run_arena([str(tmp_path / "missing.zip"), "random"], n_matches=1, workers=1, progress=False)
    loaded: list[str] = []

    def loader(path: str) -> PredictPlayer:
        loaded.append(path)
        return PredictPlayer()

    r = run_arena([str(model), "random"], n_matches=2, hands_per_match=1, workers=1, loader=loader, progress=False)
    assert loaded == [str(model)] and r.players == [str(model), "random"]
    with pytest.raises(ValueError, match="module:function"):
        run_arena([str(model), "random"], n_matches=1, workers=1, loader="nocolon", progress=False)
    with pytest.raises(ValueError, match="2 players"):
        run_arena(["random"] * 3, n_matches=1, progress=False)
