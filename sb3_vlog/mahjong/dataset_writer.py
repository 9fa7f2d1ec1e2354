"""Writing a Mahjong dataset: :class:`DatasetWriter`, the checks of the output directory, the train / validation split.

A dataset is built in a temporary folder beside its directory (``.NAME.building-*``) and moved in
only once it is complete, so a failed or killed build leaves the previous dataset as it was.
Replacing a dataset (``overwrite=True``) replaces only the dataset's own files
(:data:`~sb3_vlog.mahjong.dataset_format.DATASET_FILES`), never other files in the directory.
:mod:`sb3_vlog.mahjong.dataset` re-exports every name of this module.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from sb3_vlog.common.save_util import default_mode
from sb3_vlog.mahjong.actions import (
    DECISION_TYPE_NAMES,
    N_ACTIONS,
    N_EXECUTOR_PLANES,
    N_ORACLE_PLANES,
    N_TILE_TYPES,
)
from sb3_vlog.mahjong.dataset_format import (
    ARRAYS,
    DATASET_FILES,
    EXECUTOR_KEY,
    FORMAT_NAME,
    FORMAT_VERSION,
    ORACLE_KEY,
    SPLITS,
    file_sha256,
    is_dataset_dir,
)
from sb3_vlog.mahjong.dataset_report import format_report
from sb3_vlog.mahjong.records import GameRecords
from sb3_vlog.version import __version__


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
        """
        Drop the build: remove the temporary folder; ``out_dir`` stays as it was. The folder is
        removed even when closing its files fails (a full disk makes ``close`` raise as it flushes).
        """
        try:
            for f in self._files.values():
                with contextlib.suppress(OSError):  # the data is dropped anyway
                    f.close()
        finally:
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
            os.chmod(self.build_dir, default_mode(0o777))  # mkdtemp's folder is 0700; a dataset is the user's usual
            os.rename(self.build_dir, out)
