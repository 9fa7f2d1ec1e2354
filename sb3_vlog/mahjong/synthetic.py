"""A dataset of random records in the on-disk format, of any size, fast: for memory and speed checks at scale.

The observations are random bits, the legal actions a random set that holds the action taken, and
the records form hands of four players taking turns (each record links to its player's next one,
the last of each player's hand is ``done`` with a random point change as reward). Nothing in it is
Mahjong: it has the shapes, the dtypes and the links of a real dataset, and is written through the
same ``DatasetWriter`` as real data (metadata, checksums, split by game), so
:class:`~sb3_vlog.mahjong.dataset.MahjongDataset` and the trainer read it as any other.
"""

from __future__ import annotations

import hashlib
import os
from typing import Any

import numpy as np
from tqdm import tqdm

from sb3_vlog.mahjong.actions import N_ACTIONS, decision_types
from sb3_vlog.mahjong.dataset_format import ARRAYS
from sb3_vlog.mahjong.dataset_writer import DatasetWriter, check_validation_fraction
from sb3_vlog.mahjong.records import GameRecords

RECORD_BYTES: int = sum(int(np.dtype(dtype).itemsize * np.prod(shape, dtype=np.int64)) for dtype, shape in ARRAYS.values())
"""Bytes of one record on disk, over all arrays (504)."""


def synthetic_game(n_records: int, rng: np.random.Generator, hand_records: int = 60) -> GameRecords:
    """
    One game of random records.

    :param n_records: its records
    :param rng: the generator
    :param hand_records: records per hand (the last hand may be shorter); the four seats take turns
    :return: the game's records
    """
    if n_records < 1 or hand_records < 1:
        raise ValueError(f"n_records and hand_records must be at least 1, got {n_records} and {hand_records}.")
    widths = {name: shape[0] for name, (_, shape) in ARRAYS.items() if shape}
    i = np.arange(n_records)
    hand = (i // hand_records).astype(np.int32)
    player = (i % 4).astype(np.uint8)
    nxt = i + 4
    has_next = (nxt < n_records) & (nxt // hand_records == hand)
    next_index = np.where(has_next, nxt, -1).astype(np.int64)
    done = ~has_next
    action = rng.integers(N_ACTIONS, size=n_records).astype(np.uint8)
    # random legal actions, packed as the dataset stores them (big-endian bits), the taken one set
    mask = rng.integers(0, 256, size=(n_records, widths["action_mask"]), dtype=np.uint8)
    mask[:, -1] &= np.uint8((0xFF << (8 * widths["action_mask"] - N_ACTIONS)) & 0xFF)  # padding bits 0
    mask[i, action // 8] |= (np.uint8(0x80) >> (action % 8)).astype(np.uint8)
    n_hands = int(hand[-1]) + 1
    reward = np.where(done, rng.integers(-80, 81, size=n_records) * 100.0, 0.0).astype(np.float32)
    return GameRecords(
        executor=rng.integers(0, 256, size=(n_records, widths["executor"]), dtype=np.uint8),
        oracle=rng.integers(0, 256, size=(n_records, widths["oracle"]), dtype=np.uint8),
        action_mask=mask,
        action=action,
        reward=reward,
        done=done,
        next_index=next_index,
        player=player,
        hand=hand,
        decision_type=decision_types(action).astype(np.uint8),
        n_hands=n_hands,
        hand_point_changes=np.zeros((n_hands, 4)),
    )


def generate_synthetic_dataset(
    out: str | os.PathLike[str],
    n_records: int,
    records_per_game: int = 4096,
    seed: int = 0,
    validation_fraction: float = 0.1,
    overwrite: bool = False,
    progress: bool = False,
) -> dict[str, Any]:
    """
    Write a dataset of ``n_records`` random records (:data:`RECORD_BYTES` bytes each on disk).

    Writing goes through temporary files beside ``out`` (about twice the dataset's size on disk
    for a moment) and reads the arrays once more for their checksums.

    :param out: the dataset directory to create
    :param n_records: records in all
    :param records_per_game: records per game (the split is by game; the last game may be shorter)
    :param seed: seed of the records
    :param validation_fraction: share of games in the validation split
    :param overwrite: replace an existing dataset at ``out`` (only its files)
    :param progress: show a progress bar
    :return: the dataset's metadata
    """
    if n_records < 1 or records_per_game < 1:
        raise ValueError(f"n_records and records_per_game must be at least 1, got {n_records} and {records_per_game}.")
    check_validation_fraction(validation_fraction)
    rng = np.random.default_rng(seed)
    sizes = [records_per_game] * (n_records // records_per_game)
    if n_records % records_per_game:
        sizes.append(n_records % records_per_game)
    with DatasetWriter(out, source="synthetic", overwrite=overwrite) as writer:
        for g, size in enumerate(tqdm(sizes, desc="synthetic", unit="game", disable=not progress)):
            name = f"synthetic:seed={seed}:game={g}"
            writer.add_game(synthetic_game(size, rng), source=name, sha1=hashlib.sha1(name.encode()).hexdigest())
        return writer.close(validation_fraction=validation_fraction, synthetic={"seed": seed})
