"""The splits as ranges of rows: the same rows as a full index array, across chunk boundaries, in any game order."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_vlog.mahjong import split_rows as split_rows_module
from sb3_vlog.mahjong.split_rows import SplitRows, game_runs, split_rows


@pytest.mark.parametrize("chunk", [3, 7, 1 << 20])
def test_ranges_give_the_rows_of_a_full_index(monkeypatch: pytest.MonkeyPatch, chunk: int) -> None:
    monkeypatch.setattr(split_rows_module, "GAME_CHUNK_ROWS", chunk)
    rng = np.random.default_rng(0)
    # games of random lengths, one of them split in two runs (not contiguous) to check the general case
    game = np.repeat(np.array([0, 1, 2, 1, 3, 4, 5]), rng.integers(1, 9, size=7)).astype(np.int32)
    in_val = np.array([False, True, False, True, True, False])
    starts, games = game_runs(game, n_games=6)
    assert len(starts) == 7 and games.tolist() == [0, 1, 2, 1, 3, 4, 5]
    for mask in (in_val, ~in_val):
        rows = split_rows(starts, games, game.shape[0], mask)
        expected = np.flatnonzero(mask[game])
        np.testing.assert_array_equal(np.asarray(rows), expected)
        assert len(rows) == rows.shape[0] == expected.shape[0]
        np.testing.assert_array_equal(rows[2:9], expected[2:9])
        assert rows[-1] == expected[-1] and rows[0] == expected[0]
        positions = rng.integers(len(rows), size=50)
        np.testing.assert_array_equal(rows.take(positions), expected[positions])
    # adjacent runs of one split merge: game 1's second run and games 3 and 4 follow each other, all in validation
    assert len(split_rows(starts, games, game.shape[0], in_val).starts) == 2


def test_errors_and_empty() -> None:
    with pytest.raises(ValueError, match=r"game indices in \[0, 3\] but metadata.json lists 3 games"):
        game_runs(np.array([0, 0, 3], dtype=np.int32), n_games=3)
    empty = split_rows(*game_runs(np.zeros(0, dtype=np.int32), 0), 0, np.zeros(0, dtype=bool))
    assert len(empty) == 0 and np.asarray(empty).shape == (0,)
    rows = SplitRows(np.array([2, 10]), np.array([4, 11]))
    assert np.asarray(rows).tolist() == [2, 3, 10]
    with pytest.raises(IndexError, match=r"\[0, 3\)"):
        rows.take(np.array([3]))
    with pytest.raises(ValueError, match="sorted and disjoint"):
        SplitRows(np.array([0, 2]), np.array([3, 4]))
