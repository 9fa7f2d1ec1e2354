"""The on-disk offline Mahjong dataset: writer and memory-mapped loader.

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

A dataset is built in a temporary folder beside its directory (``.NAME.building-*``) and moved in
only once it is complete, so a failed or killed build leaves the previous dataset as it was (a
killed build may leave its temporary folder behind; delete it). Replacing a dataset
(``overwrite=True``) replaces only the dataset's own files (:data:`DATASET_FILES`), never other
files in the directory. Loading checks every array's shape and size against ``metadata.json``;
``verify=True`` (``--verify``) also checks their SHA-256 and the record links.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import tempfile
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
FORMAT_VERSION = 2
"""Version 2 adds each array's size and SHA-256, and each game's identity (``game_id``)."""
READABLE_VERSIONS = (1, 2)
"""Format versions this sb3_vlog reads (version 1 has no checksums)."""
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

DATASET_FILES: tuple[str, ...] = (
    "metadata.json",
    "report.txt",
    *(f"{name}.npy" for name in ARRAYS),
    *(f"{name}.npy.part" for name in ARRAYS),
)
"""The files a dataset consists of: the only ones that replacing a dataset removes or overwrites."""


def file_sha256(path: str | os.PathLike[str], chunk_size: int = 16 << 20) -> str:
    """The SHA-256 of a file, read in chunks."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(chunk_size):
            digest.update(chunk)
    return digest.hexdigest()


def read_metadata(path: str | os.PathLike[str]) -> dict[str, Any]:
    """
    The ``metadata.json`` of a dataset directory.

    :raises FileNotFoundError: when there is none
    :raises ValueError: naming the file when it is not a JSON object of a dataset
    """
    meta_path = Path(path) / "metadata.json"
    if not meta_path.is_file():
        raise FileNotFoundError(
            f"{Path(path)} has no metadata.json: it is not a Mahjong dataset. "
            "Build one with `sb3-vlog mahjong build-dataset LOG_DIR OUT`."
        )
    try:
        metadata = json.loads(meta_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f"{meta_path} cannot be read ({err}); rebuild the dataset.") from None
    if not isinstance(metadata, dict):
        raise ValueError(f"{meta_path} is not a JSON object; rebuild the dataset.")
    return metadata


def is_dataset_dir(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` holds an sb3_vlog Mahjong dataset (a ``metadata.json`` of its format)."""
    try:
        return read_metadata(path).get("format") == FORMAT_NAME
    except (FileNotFoundError, ValueError):
        return False


def check_output_dir(out_dir: str | os.PathLike[str], overwrite: bool = False) -> Path:
    """
    Check, before any work, that a dataset may be written to ``out_dir``.

    :param out_dir: the dataset directory
    :param overwrite: allow replacing an existing dataset there
    :return: the directory as a path
    :raises FileExistsError: ``out_dir`` is a file; it is not empty and ``overwrite`` is False;
        or it is not empty and holds no dataset (nothing is ever removed from such a directory)
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"OUT {out} exists and is not a directory; choose another OUT.")
    if out.is_dir() and any(out.iterdir()):
        if not is_dataset_dir(out):
            raise FileExistsError(
                f"OUT {out} is not empty and holds no sb3_vlog dataset (no metadata.json of format {FORMAT_NAME!r}); "
                "refusing to write into it: choose another OUT."
            )
        if not overwrite:
            raise FileExistsError(
                f"OUT {out} already holds a dataset; choose another OUT or pass --overwrite (overwrite=True)."
            )
    return out


def pymahjong_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("pymahjong")
    except PackageNotFoundError:
        return "unknown"


def _split_score(sha1: str) -> float:
    return int(hashlib.sha1(("split:" + sha1).encode()).hexdigest()[:12], 16) / float(16**12)


def check_validation_fraction(validation_fraction: float) -> float:
    """:raises ValueError: unless ``validation_fraction`` is a number in [0, 1)"""
    if isinstance(validation_fraction, bool) or not isinstance(validation_fraction, int | float):
        raise ValueError(f"validation_fraction must be a number in [0, 1), got {validation_fraction!r}.")
    if not 0.0 <= validation_fraction < 1.0:
        raise ValueError(f"validation_fraction must be in [0, 1), got {validation_fraction}.")
    return float(validation_fraction)


def assign_splits(sha1s: list[str], validation_fraction: float) -> list[str]:
    """
    Train / validation by game, from a hash of each game's SHA-1: stable when games are added
    or reordered. With two games or more and a positive fraction, both splits get at least one game.

    :param sha1s: one id per game
    :param validation_fraction: the expected share of games in validation
    """
    check_validation_fraction(validation_fraction)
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
    Streams games into a new dataset; :meth:`close` turns the streams into ``.npy`` files, writes
    the metadata (with checksums) and the report, and only then moves the dataset to ``out_dir``.
    Until then everything is written to a temporary folder beside ``out_dir``, which :meth:`abort`
    (or leaving a ``with`` block by an exception) removes.

    :param out_dir: the dataset directory (created; its parent too)
    :param source: what the games are (``"tenhou"``, ``"selfplay"``)
    :param overwrite: replace an existing dataset there (only its files; other files stay)
    :raises FileExistsError: see :func:`check_output_dir`
    """

    def __init__(self, out_dir: str | os.PathLike[str], source: str, overwrite: bool = False) -> None:
        self.out_dir = check_output_dir(out_dir, overwrite)
        self.overwrite = overwrite
        self.out_dir.parent.mkdir(parents=True, exist_ok=True)
        self.build_dir = Path(tempfile.mkdtemp(prefix=f".{self.out_dir.name}.building-", dir=self.out_dir.parent))
        """The temporary folder the dataset is written to until :meth:`close` moves it in."""
        self.source = source
        self._files = {name: open(self.build_dir / f"{name}.npy.part", "wb") for name in ARRAYS}  # noqa: SIM115
        self.games: list[dict[str, Any]] = []
        self.skipped: list[dict[str, str]] = []
        self.n_records = 0
        self.n_hands = 0
        self.missing_player_hands = 0
        self.decision_type_counts = np.zeros(len(DECISION_TYPE_NAMES), dtype=np.int64)
        self._started = time.time()
        self.closed = False

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is not None:
            self.abort()

    def abort(self) -> None:
        """Drop the build: remove the temporary folder; ``out_dir`` stays as it was."""
        for f in self._files.values():
            f.close()
        shutil.rmtree(self.build_dir, ignore_errors=True)
        self.closed = True

    def add_game(self, records: GameRecords, source: str, sha1: str, game_id: str | None = None, **extra: Any) -> None:
        """
        Append one game.

        :param records: its transitions
        :param source: where it came from (a file path, a self-play id)
        :param sha1: a digest of the source's bytes
        :param game_id: the game's identity (the split is decided by it); default ``sha1``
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
            {
                "source": source,
                "sha1": sha1,
                "game_id": game_id or sha1,
                "hands": records.n_hands,
                "start": start,
                "stop": start + n,
                **extra,
            }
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
        :raises ValueError: for a bad ``validation_fraction`` (the build is dropped, ``out_dir`` unchanged)
        """
        try:
            metadata = self._finish(validation_fraction, counts, extra)
            self._swap_in()
        except BaseException:
            self.abort()
            raise
        self.closed = True
        return metadata

    def _finish(self, validation_fraction: float, counts: dict[str, int] | None, extra: dict[str, Any]) -> dict[str, Any]:
        """Write the arrays, the metadata and the report into the temporary folder."""
        check_validation_fraction(validation_fraction)
        for f in self._files.values():
            f.close()
        arrays = {}
        for name, (dtype, row_shape) in ARRAYS.items():
            part = self.build_dir / f"{name}.npy.part"
            file = self.build_dir / f"{name}.npy"
            shape = (self.n_records, *row_shape)
            if self.n_records == 0:
                np.save(file, np.zeros(shape, dtype=dtype))
            else:
                target = np.lib.format.open_memmap(file, mode="w+", dtype=dtype, shape=shape)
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
            arrays[name] = {
                "file": f"{name}.npy",
                "dtype": dtype,
                "shape": list(shape),
                "bytes": file.stat().st_size,
                "sha256": file_sha256(file),
            }
        splits = assign_splits([g["game_id"] for g in self.games], validation_fraction)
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
        (self.build_dir / "report.txt").write_text(format_report(metadata))
        (self.build_dir / "metadata.json").write_text(json.dumps(metadata, indent=1))
        return metadata

    def _swap_in(self) -> None:
        """
        Move the finished dataset to ``out_dir``: a rename when ``out_dir`` is absent or empty;
        otherwise (an old dataset, checked again now) its dataset files are replaced one by one,
        ``metadata.json`` last, and every other file there is left alone.
        """
        out = self.out_dir
        if out.is_dir() and any(out.iterdir()):
            check_output_dir(out, self.overwrite)  # it may have changed during the build
            new = {p.name for p in self.build_dir.iterdir()}
            for name in DATASET_FILES:
                if name != "metadata.json" and name in new:
                    os.replace(self.build_dir / name, out / name)
                elif name not in new:
                    with contextlib.suppress(FileNotFoundError):
                        (out / name).unlink()  # e.g. a .npy.part of an old, interrupted build
            os.replace(self.build_dir / "metadata.json", out / "metadata.json")
            self.build_dir.rmdir()
        else:
            if out.is_dir():
                out.rmdir()
            os.rename(self.build_dir, out)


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
        game = np.asarray(self.arrays["game"])
        if n and (int(game.min()) < 0 or int(game.max()) >= len(games)):
            raise ValueError(
                f"{self.path / 'game.npy'} holds game indices in [{int(game.min())}, {int(game.max())}] but "
                f"{meta_path} lists {len(games)} games; the dataset is corrupt, rebuild it."
            )
        is_val = game_split[game] if n else np.zeros(0, dtype=bool)
        self.split_indices = {"train": np.flatnonzero(~is_val), "validation": np.flatnonzero(is_val)}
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
