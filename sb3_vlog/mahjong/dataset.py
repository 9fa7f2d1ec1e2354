"""The on-disk offline Mahjong dataset: writer and memory-mapped loader.

A dataset is a directory:

- ``metadata.json``: format version, versions of sb3_vlog and pymahjong, counts, the games
  (source, SHA-1, hands, record range, split), skipped files with reasons, array shapes.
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

Records of a game are contiguous; the train / validation split is by game.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import TensorDict
from stable_baselines3.common.utils import get_device

from sb3_vlog.mahjong.actions import (
    DECISION_TYPE_NAMES,
    N_ACTIONS,
    N_EXECUTOR_PLANES,
    N_ORACLE_PLANES,
    N_TILE_TYPES,
)
from sb3_vlog.mahjong.augment import TileAugmenter
from sb3_vlog.mahjong.records import EXECUTOR_BITS, ORACLE_BITS, GameRecords, unpack_bits
from sb3_vlog.version import __version__

FORMAT_NAME = "sb3_vlog.mahjong.dataset"
FORMAT_VERSION = 1
EXECUTOR_KEY = "observation"
ORACLE_KEY = "oracle"
SPLITS = ("train", "validation")

ARRAYS: dict[str, tuple[str, tuple[int, ...]]] = {
    "executor": ("uint8", ((EXECUTOR_BITS + 7) // 8,)),
    "oracle": ("uint8", ((ORACLE_BITS + 7) // 8,)),
    "action_mask": ("uint8", ((N_ACTIONS + 7) // 8,)),
    "action": ("uint8", ()),
    "reward": ("float32", ()),
    "done": ("bool", ()),
    "next_index": ("int64", ()),
    "player": ("uint8", ()),
    "game": ("int32", ()),
    "hand": ("int32", ()),
    "decision_type": ("uint8", ()),
}
"""Every stored array: name -> (dtype, shape of one row)."""


def pymahjong_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("pymahjong")
    except PackageNotFoundError:
        return "unknown"


def _split_score(sha1: str) -> float:
    return int(hashlib.sha1(("split:" + sha1).encode()).hexdigest()[:12], 16) / float(16**12)


def assign_splits(sha1s: list[str], validation_fraction: float) -> list[str]:
    """
    Train / validation by game, from a hash of each game's SHA-1: stable when games are added
    or reordered. With two games or more and a positive fraction, both splits get at least one game.

    :param sha1s: one id per game
    :param validation_fraction: the expected share of games in validation
    """
    if not 0.0 <= validation_fraction < 1.0:
        raise ValueError(f"validation_fraction must be in [0, 1), got {validation_fraction}.")
    scores = np.asarray([_split_score(s) for s in sha1s])
    val = scores < validation_fraction
    if len(sha1s) >= 2 and validation_fraction > 0:
        if not val.any():
            val[np.argmin(scores)] = True
        if val.all():
            val[np.argmax(scores)] = False
    return ["validation" if v else "train" for v in val]


class DatasetWriter:
    """
    Streams games into a dataset directory; :meth:`close` turns the streams into ``.npy`` files
    and writes the metadata and report.

    :param out_dir: the dataset directory (created)
    :param source: what the games are (``"tenhou"``, ``"selfplay"``)
    :param overwrite: replace an existing dataset directory
    """

    def __init__(self, out_dir: str | os.PathLike[str], source: str, overwrite: bool = False) -> None:
        self.out_dir = Path(out_dir)
        if self.out_dir.exists() and any(self.out_dir.iterdir()):
            if not overwrite:
                raise FileExistsError(f"{self.out_dir} exists and is not empty; choose another OUT or pass overwrite=True.")
            if not (self.out_dir / "metadata.json").exists() and not any(self.out_dir.glob("*.npy.part")):
                raise FileExistsError(f"{self.out_dir} is not empty and holds no dataset; refusing to delete it.")
            shutil.rmtree(self.out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.source = source
        self._files = {name: open(self.out_dir / f"{name}.npy.part", "wb") for name in ARRAYS}  # noqa: SIM115
        self.games: list[dict[str, Any]] = []
        self.skipped: list[dict[str, str]] = []
        self.n_records = 0
        self.n_hands = 0
        self.missing_player_hands = 0
        self.decision_type_counts = np.zeros(len(DECISION_TYPE_NAMES), dtype=np.int64)
        self._started = time.time()

    def add_game(self, records: GameRecords, source: str, sha1: str, **extra: Any) -> None:
        """
        Append one game.

        :param records: its transitions
        :param source: where it came from (a file path, a self-play id)
        :param sha1: an id of the game's content (used for the split)
        :param extra: more fields for this game's entry in the metadata
        """
        start = self.n_records
        n = len(records)
        game_index = len(self.games)
        next_index = np.where(records.next_index >= 0, records.next_index + start, -1).astype(np.int64)
        columns = {
            "executor": records.executor,
            "oracle": records.oracle,
            "action_mask": records.action_mask,
            "action": records.action,
            "reward": records.reward,
            "done": records.done,
            "next_index": next_index,
            "player": records.player,
            "game": np.full(n, game_index, dtype=np.int32),
            "hand": records.hand,
            "decision_type": records.decision_type,
        }
        for name, (dtype, row_shape) in ARRAYS.items():
            column = np.ascontiguousarray(columns[name], dtype=dtype)
            if column.shape != (n, *row_shape):
                raise ValueError(f"{name} has shape {column.shape}, expected {(n, *row_shape)}.")
            self._files[name].write(column.tobytes())
        self.n_records += n
        self.n_hands += records.n_hands
        self.missing_player_hands += len(records.missing_player_hands)
        self.decision_type_counts += np.bincount(records.decision_type, minlength=len(DECISION_TYPE_NAMES))
        self.games.append(
            {"source": source, "sha1": sha1, "hands": records.n_hands, "start": start, "stop": start + n, **extra}
        )

    def add_skipped(self, file: str, reason: str, detail: str) -> None:
        """Record a source that was not used, and why."""
        self.skipped.append({"file": file, "reason": reason, "detail": detail})

    def close(self, validation_fraction: float = 0.1, counts: dict[str, int] | None = None, **extra: Any) -> dict[str, Any]:
        """
        Finish the dataset.

        :param validation_fraction: share of games for the validation split
        :param counts: more counts for the metadata's ``counts`` (e.g. decision points seen)
        :param extra: more top-level metadata entries
        :return: the metadata written
        """
        for f in self._files.values():
            f.close()
        arrays = {}
        for name, (dtype, row_shape) in ARRAYS.items():
            part = self.out_dir / f"{name}.npy.part"
            shape = (self.n_records, *row_shape)
            if self.n_records == 0:
                np.save(self.out_dir / f"{name}.npy", np.zeros(shape, dtype=dtype))
            else:
                target = np.lib.format.open_memmap(self.out_dir / f"{name}.npy", mode="w+", dtype=dtype, shape=shape)
                flat = target.reshape(-1).view(np.uint8)
                offset = 0
                with open(part, "rb") as reader:
                    while chunk := reader.read(64 << 20):
                        flat[offset : offset + len(chunk)] = np.frombuffer(chunk, dtype=np.uint8)
                        offset += len(chunk)
                if offset != flat.shape[0]:
                    raise RuntimeError(f"{part} holds {offset} bytes, expected {flat.shape[0]}.")
                target.flush()
                del target, flat
            part.unlink()
            arrays[name] = {"file": f"{name}.npy", "dtype": dtype, "shape": list(shape)}
        splits = assign_splits([g["sha1"] for g in self.games], validation_fraction)
        for game, split in zip(self.games, splits, strict=True):
            game["split"] = split
        split_counts = {
            s: {
                "games": sum(1 for g in self.games if g["split"] == s),
                "records": sum(g["stop"] - g["start"] for g in self.games if g["split"] == s),
            }
            for s in SPLITS
        }
        skipped_counts: dict[str, int] = {}
        for item in self.skipped:
            skipped_counts[item["reason"]] = skipped_counts.get(item["reason"], 0) + 1
        metadata: dict[str, Any] = {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "source": self.source,
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "sb3_vlog_version": __version__,
            "pymahjong_version": pymahjong_version(),
            "build_seconds": round(time.time() - self._started, 2),
            "counts": {
                "games": len(self.games),
                "hands": self.n_hands,
                "records": self.n_records,
                "player_hands_without_decision": self.missing_player_hands,
                **(counts or {}),
                "skipped_files": len(self.skipped),
                "skipped_by_reason": skipped_counts,
                "records_by_decision_type": dict(zip(DECISION_TYPE_NAMES, self.decision_type_counts.tolist(), strict=True)),
            },
            "splits": split_counts,
            "validation_fraction": validation_fraction,
            "reward": {"unit": "points", "meaning": "the player's point change over the hand, on its last decision"},
            "observation_shapes": {
                EXECUTOR_KEY: [N_EXECUTOR_PLANES, N_TILE_TYPES],
                ORACLE_KEY: [N_ORACLE_PLANES, N_TILE_TYPES],
            },
            "n_actions": N_ACTIONS,
            **extra,
            "arrays": arrays,
            "games": self.games,
            "skipped": self.skipped,
        }
        (self.out_dir / "metadata.json").write_text(json.dumps(metadata, indent=1))
        (self.out_dir / "report.txt").write_text(format_report(metadata))
        return metadata


def format_report(metadata: dict[str, Any]) -> str:
    """A human-readable summary of a dataset's metadata: counts, splits and every skipped file."""
    c = metadata["counts"]
    lines = [
        f"dataset: {metadata['source']}, format {metadata['format_version']}, sb3_vlog {metadata['sb3_vlog_version']}, "
        f"pymahjong {metadata['pymahjong_version']}",
        f"games: {c['games']}  hands: {c['hands']}  records (decisions with a choice): {c['records']}",
    ]
    for key in ("decision_points", "choice_points"):
        if key in c:
            lines.append(f"{key.replace('_', ' ')}: {c[key]}")
    lines.append(f"player-hands with no decision to record: {c['player_hands_without_decision']}")
    lines.append("records by decision type: " + ", ".join(f"{k} {v}" for k, v in c["records_by_decision_type"].items()))
    s = metadata["splits"]
    lines.append(
        f"split: train {s['train']['games']} games / {s['train']['records']} records, "
        f"validation {s['validation']['games']} games / {s['validation']['records']} records"
    )
    lines.append(f"build time: {metadata['build_seconds']} s")
    lines.append(f"skipped files: {c['skipped_files']}" + (f" {c['skipped_by_reason']}" if c["skipped_files"] else ""))
    lines.extend(f"  {item['file']}: {item['reason']}: {item['detail']}" for item in metadata["skipped"])
    return "\n".join(lines) + "\n"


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
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        device: th.device | str = "auto",
        reward_scale: float = 1.0,
        augmenter: TileAugmenter | None = None,
        seed: int | None = None,
    ) -> None:
        self.path = Path(path)
        meta_path = self.path / "metadata.json"
        if not meta_path.exists():
            raise FileNotFoundError(
                f"{self.path} has no metadata.json: it is not a Mahjong dataset. "
                "Build one with `sb3-vlog mahjong build-dataset LOG_DIR OUT`."
            )
        self.metadata: dict[str, Any] = json.loads(meta_path.read_text())
        if self.metadata.get("format") != FORMAT_NAME or self.metadata.get("format_version") != FORMAT_VERSION:
            raise ValueError(
                f"{self.path}: format {self.metadata.get('format')!r} version {self.metadata.get('format_version')!r}, "
                f"this sb3_vlog reads {FORMAT_NAME!r} version {FORMAT_VERSION}; rebuild the dataset."
            )
        n = int(self.metadata["counts"]["records"])
        self.arrays: dict[str, np.ndarray] = {}
        for name, (dtype, row_shape) in ARRAYS.items():
            file = self.path / f"{name}.npy"
            if not file.exists():
                raise FileNotFoundError(f"{file} is missing; the dataset is incomplete, rebuild it.")
            arr = np.load(file, mmap_mode="r") if n else np.zeros((0, *row_shape), dtype=dtype)
            if arr.shape != (n, *row_shape) or arr.dtype != np.dtype(dtype):
                raise ValueError(f"{file} holds {arr.dtype} {arr.shape}, the metadata says {dtype} {(n, *row_shape)}.")
            self.arrays[name] = arr
        self.device = get_device(device)
        self.reward_scale = float(reward_scale)
        self.augmenter = augmenter if augmenter is not None else TileAugmenter()
        self.rng = np.random.default_rng(seed)
        game_split = np.asarray([g["split"] == "validation" for g in self.metadata["games"]], dtype=bool)
        is_val = game_split[np.asarray(self.arrays["game"])] if n else np.zeros(0, dtype=bool)
        self.split_indices = {"train": np.flatnonzero(~is_val), "validation": np.flatnonzero(is_val)}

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
        return int(self._indices(split).shape[0])

    def _indices(self, split: str) -> np.ndarray:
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
        if indices.shape[0] == 0:
            raise ValueError(f"the {split!r} split of {self.path} is empty ({len(self.metadata['games'])} games in all).")
        rows = indices[self.rng.integers(indices.shape[0], size=batch_size)]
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
        for start in range(0, indices.shape[0], batch_size):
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
        a = self.arrays
        nxt = np.asarray(a["next_index"][rows])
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
