"""Export an offline Mahjong dataset (``sb3-vlog mahjong build-dataset``) as a Minari dataset.

`Minari <https://minari.farama.org>`_ is the Farama Foundation's format for offline RL; d3rlpy,
TorchRL and others read it. The export writes, under a Minari datasets root ``OUT``, the dataset
``OUT/<dataset_id>/data`` (default id ``sb3_vlog/mahjong/tenhou-v0``), which Minari's own loader
reads back::

    MINARI_DATASETS_PATH=OUT python -c "import minari; print(minari.load_dataset('sb3_vlog/mahjong/tenhou-v0'))"

What is in it:

- **One episode per player and hand**: the decisions of one seat in one hand (the records linked by
  ``next_index``), in order. Episodes are ordered by game, then by the row of their first decision.
- ``observations``: a Dict of ``"observation"`` (the 93x34 executor planes) and ``"oracle"`` (the
  18x34 oracle planes: the opponents' hands), ``bool``. An episode of T decisions has T + 1
  observations, as every Minari episode; the last one (after the player's last decision of the
  hand, which the logs do not hold) is all zeros, as the dataset's ``next_observations`` are at
  ``done``.
- ``actions``: the action taken (``Discrete(54)``, pymahjong's action layout).
- ``rewards``: the player's point change over the hand (in points) on its last decision, 0 elsewhere.
- ``terminations``: True on the player's last decision of the hand; ``truncations``: all False.
- ``infos`` (T + 1 entries, one per observation): ``action_mask`` (the 54 legal actions, bool; all
  True for the final observation), ``decision_type`` (:class:`~sb3_vlog.mahjong.actions.DecisionType`,
  255 for the final observation), ``record`` (the row in the source dataset, -1 for the final
  observation), ``game`` (index into the metadata's games) and ``validation`` (whether the game is in
  the source's validation split).
- Metadata: Minari's (author, description, ``eval_env_spec`` = ``sb3_vlog/Mahjong-v0``, requirements)
  plus ``sb3_vlog_source``: the source dataset's metadata (counts, splits, the games with their
  SHA-1 and split, skipped logs) and the export's settings.

Needs the ``minari`` extra: ``pip install 'sb3-vlog[minari]'``.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from sb3_vlog.mahjong.dataset import EXECUTOR_KEY, ORACLE_KEY, MahjongDataset
from sb3_vlog.version import __version__

DEFAULT_DATASET_ID = "sb3_vlog/mahjong/tenhou-v0"
MINARI_EXTRA_HINT = "pip install 'sb3-vlog[minari]'"
FINAL_DECISION_TYPE = 255
"""``infos["decision_type"]`` of an episode's final observation (no decision is made there)."""


def import_minari() -> Any:
    """
    Import ``minari``, with an error that says how to install it.

    :raises ImportError: naming the extra
    """
    try:
        import minari
    except ImportError as err:
        raise ImportError(f"the Minari export needs the 'minari' package ({err}). Install it: {MINARI_EXTRA_HINT}") from err
    return minari


@contextlib.contextmanager
def minari_datasets_root(root: str | os.PathLike[str]) -> Iterator[Path]:
    """
    Point Minari's local datasets directory (``MINARI_DATASETS_PATH``) at ``root`` for the block.

    :param root: the datasets root
    """
    root = Path(root).resolve()
    previous = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        yield root
    finally:
        if previous is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = previous


def episode_rows(dataset: MahjongDataset) -> list[np.ndarray]:
    """
    The rows of each episode (one player's decisions in one hand), following ``next_index``.

    :param dataset: the source dataset
    :return: one array of rows per episode, ordered by their first row
    :raises ValueError: if a chain does not end on a ``done`` record (a damaged dataset)
    """
    next_index = np.asarray(dataset.arrays["next_index"])
    done = np.asarray(dataset.arrays["done"])
    is_next = np.zeros(len(dataset), dtype=bool)
    is_next[next_index[next_index >= 0]] = True
    episodes = []
    for start in np.flatnonzero(~is_next):
        rows = [int(start)]
        while next_index[rows[-1]] >= 0:
            rows.append(int(next_index[rows[-1]]))
        if not done[rows[-1]]:
            raise ValueError(
                f"record {rows[-1]} ends a chain of decisions but is not done: the dataset is damaged, rebuild it."
            )
        episodes.append(np.asarray(rows, dtype=np.int64))
    return episodes


def _episode_buffer(dataset: MahjongDataset, rows: np.ndarray, episode_id: int, validation: np.ndarray) -> Any:
    from minari.data_collector.episode_buffer import EpisodeBuffer

    batch = dataset.numpy_batch(rows)
    n = rows.shape[0]

    def with_final(values: np.ndarray, final: Any) -> np.ndarray:
        tail = np.full((1, *values.shape[1:]), final, dtype=values.dtype)
        return np.concatenate([values, tail])

    games = np.asarray(dataset.arrays["game"][rows], dtype=np.int64)
    return EpisodeBuffer(
        id=episode_id,
        observations={
            EXECUTOR_KEY: with_final(batch[EXECUTOR_KEY], False),
            ORACLE_KEY: with_final(batch[ORACLE_KEY], False),
        },
        actions=batch["action"],
        rewards=batch["reward"],
        terminations=batch["done"].copy(),
        truncations=np.zeros(n, dtype=bool),
        # scalar infos go as lists: Minari 0.5's arrow storage cannot read back 1-D info arrays
        infos={
            "action_mask": with_final(batch["action_mask"], True),
            "decision_type": with_final(batch["decision_type"], FINAL_DECISION_TYPE).tolist(),
            "record": with_final(rows, -1).tolist(),
            "game": with_final(games, games[-1]).tolist(),
            "validation": with_final(validation[games], bool(validation[games[-1]])).tolist(),
        },
    )


def export_minari(
    dataset_dir: str | os.PathLike[str],
    out: str | os.PathLike[str],
    dataset_id: str = DEFAULT_DATASET_ID,
    data_format: str = "arrow",
    author: str = "sb3_vlog",
    author_email: str | None = None,
    description: str | None = None,
    code_permalink: str | None = None,
    episodes_per_write: int = 256,
    overwrite: bool = False,
) -> dict[str, Any]:
    """
    Write a Mahjong dataset as a Minari dataset under the Minari datasets root ``out``.

    :param dataset_dir: the source dataset (``sb3-vlog mahjong build-dataset``)
    :param out: the Minari datasets root; the dataset goes to ``out/<dataset_id>/data``
    :param dataset_id: the Minari id, ``(namespace/)(env_name/)name-v(version)``
    :param data_format: Minari's storage format: ``"arrow"`` (booleans stored as bits) or ``"hdf5"``
    :param author: Minari's ``author`` metadata
    :param author_email: Minari's ``author_email`` metadata (any contact; Minari warns when it is None)
    :param description: Minari's ``description``; ``None`` writes one from the source's counts
    :param code_permalink: Minari's ``code_permalink``; ``None`` names this sb3_vlog version
    :param episodes_per_write: episodes held in memory and written at once
    :param overwrite: replace an existing Minari dataset of that id under ``out``
    :return: a summary: ``dataset_id``, ``path``, ``episodes``, ``steps``, ``bytes``, ``seconds``
    :raises FileExistsError: if the dataset exists and ``overwrite`` is False
    :raises ValueError: for a malformed id, an unknown format or an empty source
    """
    minari = import_minari()
    from minari.dataset.minari_dataset import parse_dataset_id

    started = time.perf_counter()
    if data_format not in ("arrow", "hdf5"):
        raise ValueError(f"data_format must be 'arrow' or 'hdf5', got {data_format!r}.")
    if episodes_per_write < 1:
        raise ValueError(f"episodes_per_write must be >= 1, got {episodes_per_write}.")
    parse_dataset_id(dataset_id)  # raises for a malformed id
    source = MahjongDataset(dataset_dir, device="cpu")
    if len(source) == 0:
        raise ValueError(f"{dataset_dir} holds no records; there is nothing to export.")
    meta = source.metadata
    episodes = episode_rows(source)
    validation = np.asarray([g["split"] == "validation" for g in meta["games"]], dtype=bool)
    counts = meta["counts"]
    if description is None:
        description = (
            f"Riichi Mahjong decisions replayed from {counts['games']} {meta['source']} games ({counts['hands']} hands, "
            f"{counts['records']} decisions with a choice) by sb3_vlog {__version__}: one episode per player and hand, "
            "Dict observations of the executor (93x34 planes) and the oracle (18x34 planes: the opponents' hands), "
            "the 54 actions of pymahjong, the hand's point change as the reward of the player's last decision, "
            "and the legal actions in infos['action_mask']."
        )

    out_root = Path(out)
    out_root.mkdir(parents=True, exist_ok=True)
    with minari_datasets_root(out_root) as root:
        target = root / dataset_id
        if target.exists():
            if not overwrite:
                raise FileExistsError(f"{target} exists; choose another OUT or --dataset-id, or pass overwrite=True.")
            shutil.rmtree(target)
        chunks = range(0, len(episodes), episodes_per_write)
        minari_dataset = None
        for first in chunks:
            buffers = [
                _episode_buffer(source, rows, first + i, validation)
                for i, rows in enumerate(episodes[first : first + episodes_per_write])
            ]
            if minari_dataset is None:
                minari_dataset = minari.create_dataset_from_buffers(
                    dataset_id,
                    buffers,
                    eval_env="sb3_vlog/Mahjong-v0",
                    algorithm_name=f"{meta['source']} players (recorded actions)",
                    author=author,
                    author_email=author_email,
                    code_permalink=code_permalink or f"sb3_vlog {__version__}: sb3_vlog/mahjong/minari_export.py",
                    observation_space=source.observation_space,
                    action_space=source.action_space,
                    description=description,
                    data_format=data_format,
                    requirements=["sb3-vlog[envs]", f"pymahjong=={meta['pymahjong_version']}"],
                    jpeg_encoding=False,
                )
            else:
                minari_dataset.update_dataset_from_buffer(buffers)
        assert minari_dataset is not None
        minari_dataset.storage.update_metadata(
            {
                "sb3_vlog_source": {
                    "path": str(Path(dataset_dir).resolve()),
                    "format": meta["format"],
                    "format_version": meta["format_version"],
                    "sb3_vlog_version": meta["sb3_vlog_version"],
                    "pymahjong_version": meta["pymahjong_version"],
                    "counts": counts,
                    "splits": meta["splits"],
                    "reward": meta["reward"],
                    "games": meta["games"],
                    "skipped": meta["skipped"],
                },
                "sb3_vlog_export": {
                    "sb3_vlog_version": __version__,
                    "episode": "one player's decisions in one hand",
                    "final_observation": "zeros (no observation after the player's last decision)",
                    "infos": {
                        "action_mask": "legal actions (all True at the final observation)",
                        "decision_type": "sb3_vlog.mahjong.actions.DecisionType "
                        f"({FINAL_DECISION_TYPE} at the final observation)",
                        "record": "row in the source dataset (-1 at the final observation)",
                        "game": "index into sb3_vlog_source.games",
                        "validation": "the game is in the source's validation split",
                    },
                },
            }
        )
        size = sum(f.stat().st_size for f in target.rglob("*") if f.is_file())
    return {
        "dataset_id": dataset_id,
        "path": str(target),
        "root": str(root),
        "episodes": len(episodes),
        "steps": len(source),
        "bytes": size,
        "seconds": time.perf_counter() - started,
        "data_format": data_format,
    }


def load_exported(out: str | os.PathLike[str], dataset_id: str = DEFAULT_DATASET_ID) -> Any:
    """
    Load an exported dataset with Minari's own loader (``minari.load_dataset``) from the root ``out``.

    :param out: the Minari datasets root the export wrote into
    :param dataset_id: the dataset's id
    :return: the ``minari.MinariDataset``
    """
    minari = import_minari()
    with minari_datasets_root(out):
        return minari.load_dataset(dataset_id)


def format_export_summary(summary: dict[str, Any]) -> str:
    """A one-paragraph report of :func:`export_minari`'s summary."""
    per_100k = summary["bytes"] / max(summary["steps"], 1) * 100_000
    load = f"import minari; print(minari.load_dataset('{summary['dataset_id']}'))"
    return (
        f"Minari dataset {summary['dataset_id']} ({summary['data_format']}): {summary['episodes']} episodes, "
        f"{summary['steps']} steps, {summary['bytes'] / 2**20:.1f} MiB ({per_100k / 2**20:.0f} MiB per 100k decisions), "
        f"{summary['seconds']:.1f} s\n"
        f"written to {summary['path']}; load it with\n"
        f'  MINARI_DATASETS_PATH={summary["root"]} python -c "{load}"\n'
    )
