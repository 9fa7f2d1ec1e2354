"""The on-disk offline Mahjong dataset: its format and the memory-mapped loader, :class:`MahjongDataset`.

A dataset is a directory:

- ``metadata.json``: format version, versions of sb3_vlog and pymahjong, counts, the games
  (source, SHA-1 of the file, game identity, hands, record range, split), skipped files with
  reasons, and each array's shape, size in bytes and SHA-256.
- ``report.txt``: the same counts and skipped files, for people.
- One ``.npy`` per field, one row per record (a decision with more than one legal action), read
  with ``numpy.load(..., mmap_mode="r")`` so the data need not fit in memory:

  ===================  ==========  ==================================================================
  file                 dtype       content
  ===================  ==========  ==================================================================
  executor.npy         uint8       (N, 396): the 93x34 executor observation, ``numpy.packbits`` of the
                                   row-major flattening (big-endian bit order, 6 padding bits)
  oracle.npy           uint8       (N, 77): the 18x34 oracle observation (opponents' hands), packed
  action_mask.npy      uint8       (N, 7): the 54 legal actions, packed
  action.npy           uint8       (N,): the action taken, 54-action layout
  reward.npy           float32     (N,): the player's point change over the hand (in points, e.g.
                                   -8000.0) on its last decision of the hand, 0 elsewhere
  done.npy             bool        (N,): the player's last decision of the hand
  next_index.npy       int64       (N,): row of the same player's next decision in the hand, -1 if none
  player.npy           uint8       (N,): seat 0-3
  game.npy             int32       (N,): index into ``metadata["games"]``
  hand.npy             int32       (N,): hand number within the game
  decision_type.npy    uint8       (N,): :class:`~sb3_vlog.mahjong.actions.DecisionType`
  ===================  ==========  ==================================================================

Records of a game are contiguous; the train / validation split is by game identity.

Memory: the arrays stay on disk, memory-mapped; a minibatch or an evaluation batch reads only
its rows (and their next rows). The splits are held as ranges of rows
(:class:`~sb3_vlog.mahjong.split_rows.SplitRows`), read from ``game.npy`` in chunks when the
dataset is opened, so the process's own memory does not grow with the number of records. Only
:meth:`MahjongDataset.verify` reads every array whole, through the memory maps, as pages of the
page cache (not as copies).

A dataset is built in a temporary folder beside its directory (``.NAME.building-*``) and moved in
only once it is complete, so a failed or killed build leaves the previous dataset as it was (a
killed build may leave its temporary folder behind; delete it). Replacing a dataset
(``overwrite=True``) replaces only the dataset's own files (:data:`DATASET_FILES`), never other
files in the directory. Loading checks every array's shape and size against ``metadata.json``;
``verify=True`` (``--verify``) also checks their SHA-256 and the record links.

The format's constants and metadata reading are in :mod:`sb3_vlog.mahjong.dataset_format`, the
writer in :mod:`sb3_vlog.mahjong.dataset_writer` and the report in
:mod:`sb3_vlog.mahjong.dataset_report`; this module gives all their names too.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import TensorDict
from stable_baselines3.common.utils import get_device

from sb3_vlog.mahjong.actions import N_ACTIONS, N_EXECUTOR_PLANES, N_ORACLE_PLANES, N_TILE_TYPES
from sb3_vlog.mahjong.augment import TileAugmenter
from sb3_vlog.mahjong.dataset_format import (
    ARRAYS,
    DATASET_FILES,
    EXECUTOR_KEY,
    FORMAT_NAME,
    FORMAT_VERSION,
    ORACLE_KEY,
    READABLE_VERSIONS,
    SPLITS,
    file_sha256,
    is_dataset_dir,
    read_metadata,
)
from sb3_vlog.mahjong.dataset_report import format_report
from sb3_vlog.mahjong.dataset_writer import (
    DatasetWriter,
    assign_splits,
    check_output_dir,
    check_validation_fraction,
    pymahjong_version,
)
from sb3_vlog.mahjong.records import unpack_bits
from sb3_vlog.mahjong.split_rows import SplitRows, game_runs, split_rows

__all__ = [
    "ARRAYS",
    "DATASET_FILES",
    "EXECUTOR_KEY",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "ORACLE_KEY",
    "READABLE_VERSIONS",
    "SPLITS",
    "DatasetWriter",
    "MahjongDataset",
    "OfflineReplayBufferSamples",
    "assign_splits",
    "check_output_dir",
    "check_validation_fraction",
    "file_sha256",
    "format_report",
    "is_dataset_dir",
    "pymahjong_version",
    "read_metadata",
]


class OfflineReplayBufferSamples(NamedTuple):
    """
    A minibatch from a :class:`MahjongDataset`.

    The first six fields are those of :class:`~sb3_vlog.common.buffers.OracleReplayBufferSamples`
    in the same order, so code written for that works on this.

    :param observations: ``{"observation": (batch, 93, 34), "oracle": (batch, 18, 34)}`` float32
    :param actions: ``(batch, 1)`` long
    :param next_observations: the same player's next decision; zeros where ``dones`` is 1
    :param dones: ``(batch, 1)`` float32, 1 on the player's last decision of the hand
    :param rewards: ``(batch, 1)`` float32, the hand's point change times the dataset's ``reward_scale``
    :param next_action_masks: ``(batch, 54)`` bool legal actions of the next decision (all True where done)
    :param action_masks: ``(batch, 54)`` bool legal actions of this decision
    :param decision_types: ``(batch,)`` long :class:`~sb3_vlog.mahjong.actions.DecisionType`
    :param indices: ``(batch,)`` long rows in the dataset
    """

    observations: TensorDict
    actions: th.Tensor
    next_observations: TensorDict
    dones: th.Tensor
    rewards: th.Tensor
    next_action_masks: th.Tensor
    action_masks: th.Tensor
    decision_types: th.Tensor
    indices: th.Tensor


class MahjongDataset:
    """
    A memory-mapped offline Mahjong dataset (see the module doc for the format).

    :param path: the dataset directory
    :param device: torch device of the samples
    :param reward_scale: rewards are multiplied by this (they are stored in points)
    :param augmenter: the tile permutations used when ``augment=True``; default: suits, winds and dragons
    :param seed: seed of the sampling and augmentation generator
    :param verify: also check each array's SHA-256 against ``metadata.json`` and the record links
        (reads every file once; see :meth:`verify`)
    :raises FileNotFoundError: for a directory without ``metadata.json`` or a missing array
    :raises ValueError: naming the file, for an unreadable, truncated or inconsistent file
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        device: th.device | str = "auto",
        reward_scale: float = 1.0,
        augmenter: TileAugmenter | None = None,
        seed: int | None = None,
        verify: bool = False,
    ) -> None:
        self.path = Path(path)
        if not (isinstance(reward_scale, int | float) and np.isfinite(reward_scale) and reward_scale > 0):
            raise ValueError(f"reward_scale must be finite and > 0, got {reward_scale!r}.")
        meta_path = self.path / "metadata.json"
        self.metadata: dict[str, Any] = read_metadata(self.path)
        if self.metadata.get("format") != FORMAT_NAME or self.metadata.get("format_version") not in READABLE_VERSIONS:
            raise ValueError(
                f"{meta_path}: format {self.metadata.get('format')!r} version {self.metadata.get('format_version')!r}, "
                f"this sb3_vlog reads {FORMAT_NAME!r} versions {list(READABLE_VERSIONS)}; rebuild the dataset."
            )
        try:
            n = int(self.metadata["counts"]["records"])
            games = list(self.metadata["games"])
            game_split = np.asarray([g["split"] == "validation" for g in games], dtype=bool)
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(
                f"{meta_path} lacks or garbles an entry ({type(err).__name__}: {err}); rebuild the dataset."
            ) from None
        stored = self.metadata.get("arrays", {})
        self.arrays: dict[str, np.ndarray] = {}
        for name, (dtype, row_shape) in ARRAYS.items():
            self.arrays[name] = self._open_array(name, dtype, (n, *row_shape), stored.get(name, {}))
        self.device = get_device(device)
        self.reward_scale = float(reward_scale)
        self.augmenter = augmenter if augmenter is not None else TileAugmenter()
        self.rng = np.random.default_rng(seed)
        # the splits as ranges of rows (a game's records are contiguous): memory per game, not per record
        starts, run_games = game_runs(self.arrays["game"], len(games), self.path / "game.npy")
        self.split_indices: dict[str, SplitRows] = {
            "train": split_rows(starts, run_games, n, ~game_split),
            "validation": split_rows(starts, run_games, n, game_split),
        }
        """The rows of each split (:class:`~sb3_vlog.mahjong.split_rows.SplitRows`; ``np.asarray`` gives them all)."""
        if verify:
            self.verify()

    def _open_array(self, name: str, dtype: str, shape: tuple[int, ...], stored: dict[str, Any]) -> np.ndarray:
        """One memory-mapped array, checked against its shape, dtype and (format 2) size in bytes."""
        file = self.path / f"{name}.npy"
        if not file.is_file():
            raise FileNotFoundError(f"{file} is missing; the dataset is incomplete, rebuild it.")
        expected_bytes = stored.get("bytes")
        if expected_bytes is not None and file.stat().st_size != int(expected_bytes):
            raise ValueError(
                f"{file} has {file.stat().st_size:,} bytes, metadata.json says {int(expected_bytes):,}: the file is "
                "truncated or was replaced; rebuild the dataset."
            )
        if shape[0] == 0:
            return np.zeros(shape, dtype=dtype)
        try:
            arr = np.load(file, mmap_mode="r", allow_pickle=False)
        except (OSError, ValueError, EOFError) as err:
            raise ValueError(f"{file} cannot be read as a .npy array ({err}); the dataset is corrupt, rebuild it.") from None
        if arr.shape != shape or arr.dtype != np.dtype(dtype):
            raise ValueError(f"{file} holds {arr.dtype} {arr.shape}, metadata.json says {dtype} {shape}; rebuild the dataset.")
        return arr

    def verify(self) -> dict[str, str]:
        """
        Check the dataset's files against ``metadata.json``: every array's SHA-256 and the record
        links (``next_index`` within the dataset, actions within the 54-action layout).

        :return: file name -> its SHA-256
        :raises ValueError: naming the first file that does not match, or for a dataset of format 1
            (built before checksums were stored)
        """
        if self.metadata.get("format_version", 1) < 2:
            raise ValueError(
                f"{self.path / 'metadata.json'}: format version {self.metadata.get('format_version')} stores no "
                "checksums, so the dataset cannot be verified; rebuild it with this sb3_vlog."
            )
        digests = {}
        for name in ARRAYS:
            file = self.path / f"{name}.npy"
            expected = self.metadata["arrays"][name].get("sha256")
            digest = file_sha256(file)
            if digest != expected:
                raise ValueError(
                    f"{file}: SHA-256 {digest} differs from {expected} in metadata.json: the file was changed or damaged; "
                    "rebuild the dataset."
                )
            digests[file.name] = digest
        n = len(self)
        if n:
            nxt = np.asarray(self.arrays["next_index"])
            if int(nxt.max()) >= n or int(nxt.min()) < -1:
                raise ValueError(f"{self.path / 'next_index.npy'} holds rows outside [-1, {n}); rebuild the dataset.")
            if int(np.asarray(self.arrays["action"]).max()) >= N_ACTIONS:
                raise ValueError(f"{self.path / 'action.npy'} holds actions >= {N_ACTIONS}; rebuild the dataset.")
        return digests

    @property
    def observation_space(self) -> spaces.Dict:
        """The Dict observation space of the samples (as pymahjong's boxes)."""
        return spaces.Dict(
            {
                EXECUTOR_KEY: spaces.Box(0, 1, (N_EXECUTOR_PLANES, N_TILE_TYPES), dtype=bool),
                ORACLE_KEY: spaces.Box(0, 1, (N_ORACLE_PLANES, N_TILE_TYPES), dtype=bool),
            }
        )

    @property
    def action_space(self) -> spaces.Discrete:
        return spaces.Discrete(N_ACTIONS)

    def __len__(self) -> int:
        return int(self.arrays["action"].shape[0])

    def n_records(self, split: str = "train") -> int:
        """Number of records in a split."""
        return len(self._indices(split))

    def _indices(self, split: str) -> SplitRows:
        if split not in self.split_indices:
            raise ValueError(f"split must be one of {SPLITS}, got {split!r}.")
        return self.split_indices[split]

    def sample(
        self, batch_size: int, split: str = "train", augment: bool = True, device: th.device | str | None = None
    ) -> OfflineReplayBufferSamples:
        """
        Uniformly random records of a split (with replacement).

        :param batch_size: number of records
        :param split: ``"train"`` or ``"validation"``
        :param augment: apply a random tile permutation per record (the same one to its next state)
        :param device: overrides the dataset's device
        """
        indices = self._indices(split)
        if len(indices) == 0:
            raise ValueError(f"the {split!r} split of {self.path} is empty ({len(self.metadata['games'])} games in all).")
        rows = indices.take(self.rng.integers(len(indices), size=batch_size))
        return self.get(rows, augment=augment, device=device)

    def iterate(
        self,
        split: str = "validation",
        batch_size: int = 4096,
        augment: bool = False,
        device: th.device | str | None = None,
    ) -> Iterator[OfflineReplayBufferSamples]:
        """
        Every record of a split exactly once, in order, in batches (the last one may be smaller).

        :param split: ``"train"`` or ``"validation"``
        :param batch_size: records per batch
        :param augment: apply random tile permutations
        :param device: overrides the dataset's device
        """
        indices = self._indices(split)
        for start in range(0, len(indices), batch_size):
            yield self.get(indices[start : start + batch_size], augment=augment, device=device)

    def numpy_batch(self, rows: np.ndarray, augment: bool = False) -> dict[str, np.ndarray]:
        """
        Records as numpy arrays (booleans unpacked), optionally augmented.

        :param rows: row indices
        :param augment: apply a random tile permutation per record
        :return: dict with ``observation``, ``oracle``, ``action``, ``action_mask``, ``reward``,
            ``done``, ``next_observation``, ``next_oracle``, ``next_action_mask``, ``decision_type``, ``index``
        """
        rows = np.asarray(rows, dtype=np.int64)
        n = len(self)
        if rows.size and (int(rows.min()) < 0 or int(rows.max()) >= n):
            raise IndexError(f"rows of {self.path} must be in [0, {n}), got rows in [{int(rows.min())}, {int(rows.max())}].")
        a = self.arrays
        nxt = np.asarray(a["next_index"][rows])
        if nxt.size and int(nxt.max()) >= n:
            raise ValueError(f"{self.path / 'next_index.npy'} links to row {int(nxt.max())} of {n}; rebuild the dataset.")
        has_next = nxt >= 0
        safe_next = np.where(has_next, nxt, rows)
        out = {
            EXECUTOR_KEY: unpack_bits(a["executor"][rows], (N_EXECUTOR_PLANES, N_TILE_TYPES)),
            ORACLE_KEY: unpack_bits(a["oracle"][rows], (N_ORACLE_PLANES, N_TILE_TYPES)),
            "action_mask": unpack_bits(a["action_mask"][rows], (N_ACTIONS,)),
            "action": np.asarray(a["action"][rows], dtype=np.int64),
            "reward": np.asarray(a["reward"][rows], dtype=np.float32),
            "done": np.asarray(a["done"][rows], dtype=bool),
            "next_" + EXECUTOR_KEY: unpack_bits(a["executor"][safe_next], (N_EXECUTOR_PLANES, N_TILE_TYPES)),
            "next_" + ORACLE_KEY: unpack_bits(a["oracle"][safe_next], (N_ORACLE_PLANES, N_TILE_TYPES)),
            "next_action_mask": unpack_bits(a["action_mask"][safe_next], (N_ACTIONS,)),
            "decision_type": np.asarray(a["decision_type"][rows], dtype=np.int64),
            "index": rows,
        }
        out["next_" + EXECUTOR_KEY][~has_next] = False
        out["next_" + ORACLE_KEY][~has_next] = False
        out["next_action_mask"][~has_next] = True
        if augment:
            aug = self.augmenter
            k = aug.draw(rows.shape[0], self.rng)
            for key in (EXECUTOR_KEY, ORACLE_KEY, "next_" + EXECUTOR_KEY, "next_" + ORACLE_KEY):
                out[key] = aug.observations(out[key], k)
            out["action"] = aug.actions(out["action"], k)
            out["action_mask"] = aug.masks(out["action_mask"], k)
            out["next_action_mask"] = aug.masks(out["next_action_mask"], k)
        return out

    def get(
        self, rows: np.ndarray, augment: bool = False, device: th.device | str | None = None
    ) -> OfflineReplayBufferSamples:
        """
        Records as a torch minibatch.

        :param rows: row indices
        :param augment: apply a random tile permutation per record
        :param device: overrides the dataset's device
        """
        b = self.numpy_batch(rows, augment=augment)
        dev = self.device if device is None else get_device(device)

        def obs(x: np.ndarray) -> th.Tensor:
            return th.from_numpy(x.astype(np.float32)).to(dev)

        return OfflineReplayBufferSamples(
            observations={EXECUTOR_KEY: obs(b[EXECUTOR_KEY]), ORACLE_KEY: obs(b[ORACLE_KEY])},
            actions=th.from_numpy(b["action"]).reshape(-1, 1).to(dev),
            next_observations={EXECUTOR_KEY: obs(b["next_" + EXECUTOR_KEY]), ORACLE_KEY: obs(b["next_" + ORACLE_KEY])},
            dones=th.from_numpy(b["done"].astype(np.float32)).reshape(-1, 1).to(dev),
            rewards=th.from_numpy(b["reward"] * np.float32(self.reward_scale)).reshape(-1, 1).to(dev),
            next_action_masks=th.from_numpy(np.ascontiguousarray(b["next_action_mask"])).to(dev),
            action_masks=th.from_numpy(np.ascontiguousarray(b["action_mask"])).to(dev),
            decision_types=th.from_numpy(b["decision_type"]).to(dev),
            indices=th.from_numpy(b["index"]).to(dev),
        )
