"""The rows of a dataset split as ranges, so that a split of any size costs memory per game, not per record.

A dataset stores a game's records contiguously, so the rows of a split are a few runs of
consecutive rows. :func:`game_runs` finds the runs of ``game.npy`` by reading it in chunks (no
copy of the whole column), and :class:`SplitRows` maps positions ``0 .. len - 1`` within a split
to dataset rows through those runs. At the paper's 23M records a materialised index array would
be 184 MB of int64 per process; the ranges are a few kilobytes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

GAME_CHUNK_ROWS = 1 << 20
"""Rows of ``game.npy`` read at a time by :func:`game_runs` (4 MiB of int32)."""


class SplitRows:
    """
    The rows of one split: sorted, disjoint ranges ``[start, stop)`` of dataset rows.

    Position ``i`` of the split is its ``i``-th row in dataset order. Indexing with an int gives
    one row, with a slice or an integer array the rows as an ``int64`` array (only those rows are
    built); ``np.asarray(split_rows)`` builds them all.

    :param starts: the first row of each range
    :param stops: one past the last row of each range
    :raises ValueError: for ranges that are empty, overlapping or out of order
    """

    def __init__(self, starts: np.ndarray, stops: np.ndarray) -> None:
        self.starts = np.asarray(starts, dtype=np.int64).reshape(-1)
        self.stops = np.asarray(stops, dtype=np.int64).reshape(-1)
        if self.starts.shape != self.stops.shape:
            raise ValueError(f"starts and stops differ in length: {self.starts.shape[0]} and {self.stops.shape[0]}.")
        if (self.stops <= self.starts).any() or (self.starts[1:] < self.stops[:-1]).any():
            raise ValueError("split ranges must be non-empty, sorted and disjoint.")
        self.offsets = np.concatenate([[0], np.cumsum(self.stops - self.starts)]).astype(np.int64)
        """Position in the split of each range's first row, and the split's length last."""

    def __len__(self) -> int:
        return int(self.offsets[-1])

    @property
    def shape(self) -> tuple[int]:
        """``(len,)``, as a 1-d index array's."""
        return (len(self),)

    def take(self, positions: np.ndarray) -> np.ndarray:
        """
        The dataset rows at positions of the split.

        :param positions: integers in ``[0, len)``
        :return: ``int64`` rows, the shape of ``positions``
        :raises IndexError: for a position outside the split
        """
        pos = np.asarray(positions, dtype=np.int64)
        n = len(self)
        if pos.size and (int(pos.min()) < 0 or int(pos.max()) >= n):
            raise IndexError(f"positions must be in [0, {n}), got positions in [{int(pos.min())}, {int(pos.max())}].")
        r = np.searchsorted(self.offsets, pos, side="right") - 1
        return self.starts[r] + (pos - self.offsets[r])

    def __getitem__(self, key: Any) -> Any:
        if isinstance(key, slice):
            return self.take(np.arange(*key.indices(len(self)), dtype=np.int64))
        if isinstance(key, int | np.integer):
            i = int(key) + len(self) if int(key) < 0 else int(key)
            return int(self.take(np.asarray([i]))[0])
        return self.take(np.asarray(key))

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        rows = self.take(np.arange(len(self), dtype=np.int64))
        return rows if dtype is None else rows.astype(dtype)

    def __repr__(self) -> str:
        return f"SplitRows({len(self)} rows in {self.starts.shape[0]} ranges)"


def game_runs(game: np.ndarray, n_games: int, file: str | Path = "game.npy") -> tuple[np.ndarray, np.ndarray]:
    """
    The runs of equal game index in a dataset's ``game`` column, read in chunks.

    :param game: the ``(N,)`` game column (memory-mapped)
    :param n_games: the games listed in the metadata
    :param file: the column's file, for the error message
    :return: ``(starts, games)``: the first row of each run and its game (a run ends where the next begins)
    :raises ValueError: for a game index outside ``[0, n_games)``
    """
    starts: list[np.ndarray] = []
    games: list[np.ndarray] = []
    previous: int | None = None
    for begin in range(0, game.shape[0], GAME_CHUNK_ROWS):
        chunk = np.asarray(game[begin : begin + GAME_CHUNK_ROWS])
        low, high = int(chunk.min()), int(chunk.max())
        if low < 0 or high >= n_games:
            raise ValueError(
                f"{file} holds game indices in [{low}, {high}] but metadata.json lists {n_games} games; the dataset is "
                "corrupt, rebuild it."
            )
        change = np.flatnonzero(chunk[1:] != chunk[:-1]) + 1
        if previous is None or int(chunk[0]) != previous:
            change = np.concatenate([[0], change])
        starts.append(change.astype(np.int64) + begin)
        games.append(chunk[change].astype(np.int64))
        previous = int(chunk[-1])
    if not starts:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return np.concatenate(starts), np.concatenate(games)


def split_rows(starts: np.ndarray, games: np.ndarray, n_rows: int, in_split: np.ndarray) -> SplitRows:
    """
    The rows of the runs whose game is in a split, adjacent runs merged.

    :param starts: the first row of each run (:func:`game_runs`)
    :param games: each run's game
    :param n_rows: rows of the dataset (the last run's end)
    :param in_split: per game of the metadata, whether it belongs to the split
    """
    stops = np.append(starts[1:], n_rows).astype(np.int64)
    keep = in_split[games] if games.size else np.zeros(0, dtype=bool)
    s, e = starts[keep], stops[keep]
    if s.size:
        joined = np.flatnonzero(s[1:] == e[:-1]) + 1  # a range that begins where the previous ends
        first = np.ones(s.shape[0], dtype=bool)
        first[joined] = False
        begins = np.flatnonzero(first)
        ends = np.append(begins[1:], s.shape[0]) - 1
        s, e = s[begins], e[ends]
    return SplitRows(s, e)
