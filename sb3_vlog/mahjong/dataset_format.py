"""The on-disk format of a Mahjong dataset: its name and versions, the arrays and files it consists of, its metadata.json.

The files and arrays are described in :mod:`sb3_vlog.mahjong.dataset`, which re-exports every name
of this module; the writer (:mod:`sb3_vlog.mahjong.dataset_writer`) and the loader both build on it.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

from sb3_vlog.mahjong.actions import N_ACTIONS
from sb3_vlog.mahjong.records import EXECUTOR_BITS, ORACLE_BITS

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
