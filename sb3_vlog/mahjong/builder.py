"""Build a dataset from a directory of Tenhou logs, on all cores, with a report of every skipped file."""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from sb3_vlog.mahjong.dataset import DatasetWriter
from sb3_vlog.mahjong.tenhou import LogSkipped, ReplayedGame, SkipReason, replay_log


def find_log_files(log_dir: str | os.PathLike[str]) -> list[Path]:
    """
    Every regular file under ``log_dir`` (recursively, sorted), or ``log_dir`` itself if it is a file.
    File names do not matter: each file's content decides whether it is a log.

    :raises FileNotFoundError: when ``log_dir`` does not exist or holds no file
    """
    root = Path(log_dir)
    if root.is_file():
        return [root]
    if not root.is_dir():
        raise FileNotFoundError(f"LOG_DIR {root} does not exist; pass a directory of Tenhou mjlog files (XML or gzip).")
    files = sorted(p for p in root.rglob("*") if p.is_file())
    if not files:
        raise FileNotFoundError(f"LOG_DIR {root} holds no file; pass a directory of Tenhou mjlog files (XML or gzip).")
    return files


@dataclass
class _Outcome:
    path: Path
    game: ReplayedGame | None = None
    reason: SkipReason | None = None
    detail: str = ""


def _process(path: Path) -> _Outcome:
    try:
        return _Outcome(path, game=replay_log(path))
    except LogSkipped as err:
        return _Outcome(path, reason=err.reason, detail=err.detail)
    except Exception as err:
        raise RuntimeError(f"unexpected error while replaying {path}: {type(err).__name__}: {err}") from err


def _worker_init() -> None:
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - torch is a dependency
        pass


def pool_context() -> Any:
    """``fork`` where the platform has it (fast: workers need not import torch again), else ``spawn``."""
    return mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")


def _outcomes(files: list[Path], pool: Any) -> Iterator[_Outcome]:
    if pool is None:
        yield from map(_process, files)
    else:
        yield from pool.imap(_process, files, chunksize=1)


def build_dataset(
    log_dir: str | os.PathLike[str],
    out: str | os.PathLike[str],
    workers: int | None = None,
    validation_fraction: float = 0.1,
    overwrite: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """
    Replay every log under ``log_dir`` and write the dataset to ``out``.

    Games are stored in file-name order whatever the number of workers. A game seen twice
    (identical XML) is stored once; the other copy is listed as a duplicate.

    :param log_dir: a directory of Tenhou logs (plain or gzip XML, any name), or one log file
    :param out: the dataset directory to create
    :param workers: processes replaying logs; ``None`` uses every core (``os.cpu_count()``)
    :param validation_fraction: share of games in the validation split
    :param overwrite: replace an existing dataset at ``out``
    :param progress: show a progress bar
    :return: the dataset's metadata (counts, splits, skipped files)
    """
    files = find_log_files(log_dir)
    n_workers = (os.cpu_count() or 1) if workers is None else int(workers)
    if n_workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}.")
    n_workers = min(n_workers, len(files))
    writer = DatasetWriter(out, source="tenhou", overwrite=overwrite)
    seen: dict[str, str] = {}
    decision_points = choice_points = 0
    pool = pool_context().Pool(n_workers, initializer=_worker_init) if n_workers > 1 else None
    try:
        bar = tqdm(total=len(files), desc="replaying logs", unit="log", disable=not progress)
        for outcome in _outcomes(files, pool):
            name = str(outcome.path)
            game = outcome.game
            if game is None:
                assert outcome.reason is not None
                writer.add_skipped(name, outcome.reason.value, outcome.detail)
            elif game.sha1 in seen:
                writer.add_skipped(name, SkipReason.DUPLICATE.value, f"the same game as {seen[game.sha1]}")
            else:
                seen[game.sha1] = name
                writer.add_game(game.records, source=name, sha1=game.sha1, rules=game.rules.type_flags)
                decision_points += game.decision_points
                choice_points += game.choice_points
            bar.update(1)
            bar.set_postfix(games=len(writer.games), skipped=len(writer.skipped), records=writer.n_records)
        bar.close()
    finally:
        if pool is not None:
            pool.terminate()
            pool.join()
    return writer.close(
        validation_fraction=validation_fraction,
        counts={"files": len(files), "decision_points": decision_points, "choice_points": choice_points},
        log_dir=str(Path(log_dir).resolve()),
        workers=n_workers,
    )
