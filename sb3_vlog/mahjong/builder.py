"""Build a dataset from a directory of Tenhou logs, on all cores, with a report of every skipped entry.

Every argument is checked before any log is read, the dataset is written to a temporary folder
beside OUT and moved in only when complete (see :class:`~sb3_vlog.mahjong.dataset.DatasetWriter`),
and a build that finds no usable game fails instead of writing an empty dataset.
"""

from __future__ import annotations

import functools
import multiprocessing as mp
import os
import stat
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from tqdm import tqdm

from sb3_vlog.mahjong.dataset import DatasetWriter, check_output_dir, check_validation_fraction
from sb3_vlog.mahjong.tenhou import (
    DEFAULT_MAX_LOG_BYTES,
    LogSkipped,
    ReplayedGame,
    SkipReason,
    game_identity,
    hand_identities,
    parse_log,
    read_log_bytes,
    replay_log,
)


@dataclass(frozen=True)
class SkippedEntry:
    """
    A directory entry that is not read as a log.

    :param path: the entry
    :param reason: why (``not-a-file``)
    :param detail: what it is
    """

    path: Path
    reason: SkipReason
    detail: str


def _special_kind(mode: int) -> str | None:
    if stat.S_ISFIFO(mode):
        return "a named pipe (FIFO), never opened"
    if stat.S_ISSOCK(mode):
        return "a socket, never opened"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device file, never opened"
    return None


def _classify(path: Path) -> SkippedEntry | None:
    """``None`` for a regular file (or a link to one), else why the entry is skipped."""
    try:
        lmode = os.lstat(path).st_mode
    except OSError as err:
        return SkippedEntry(path, SkipReason.NOT_A_FILE, f"cannot be examined: {err}")
    if stat.S_ISREG(lmode):
        return None
    if stat.S_ISLNK(lmode):
        target = os.readlink(path)
        try:
            mode = os.stat(path).st_mode
        except OSError:
            return SkippedEntry(path, SkipReason.NOT_A_FILE, f"a broken symbolic link (to {target}, which does not exist)")
        if stat.S_ISREG(mode):
            return None  # a link to a regular file is read as that file
        if stat.S_ISDIR(mode):
            return SkippedEntry(path, SkipReason.NOT_A_FILE, f"a symbolic link to the directory {target} (not followed)")
        kind = _special_kind(mode) or "not a regular file"
        return SkippedEntry(path, SkipReason.NOT_A_FILE, f"a symbolic link to {target}: {kind}")
    return SkippedEntry(path, SkipReason.NOT_A_FILE, _special_kind(lmode) or "not a regular file")


def scan_log_dir(log_dir: str | os.PathLike[str]) -> tuple[list[Path], list[SkippedEntry]]:
    """
    Every regular file under ``log_dir`` (recursively, sorted; links to regular files included), or
    ``log_dir`` itself if it is a file, and every other entry with why it is skipped (named pipes,
    sockets, devices, broken links, links to directories, unreadable directories). File names do
    not matter: each file's content decides whether it is a log.

    :raises FileNotFoundError: when ``log_dir`` does not exist or holds no regular file
    """
    root = Path(log_dir)
    if root.is_file():
        return [root], []
    if not root.is_dir():
        raise FileNotFoundError(f"LOG_DIR {root} does not exist; pass a directory of Tenhou mjlog files (XML or gzip).")
    files: list[Path] = []
    skipped: list[SkippedEntry] = []

    def unreadable(err: OSError) -> None:
        skipped.append(
            SkippedEntry(Path(err.filename or root), SkipReason.NOT_A_FILE, f"a directory that cannot be read: {err}")
        )

    for directory, dirnames, filenames in os.walk(root, onerror=unreadable, followlinks=False):
        for name in dirnames:
            path = Path(directory, name)
            if path.is_symlink():
                skipped.append(_classify(path) or SkippedEntry(path, SkipReason.NOT_A_FILE, "a symbolic link"))
        for name in filenames:
            path = Path(directory, name)
            entry = _classify(path)
            if entry is None:
                files.append(path)
            else:
                skipped.append(entry)
    if not files:
        extra = f" ({len(skipped)} other entries skipped)" if skipped else ""
        raise FileNotFoundError(
            f"LOG_DIR {root} holds no regular file{extra}; pass a directory of Tenhou mjlog files (XML or gzip)."
        )
    return sorted(files), sorted(skipped, key=lambda e: str(e.path))


def find_log_files(log_dir: str | os.PathLike[str]) -> list[Path]:
    """
    The regular files of :func:`scan_log_dir` (the entries it skips are not returned).

    :raises FileNotFoundError: when ``log_dir`` does not exist or holds no file
    """
    return scan_log_dir(log_dir)[0]


@dataclass
class _Outcome:
    path: Path
    game: ReplayedGame | None = None
    reason: SkipReason | None = None
    detail: str = ""


def _process(path: Path, max_log_bytes: int = DEFAULT_MAX_LOG_BYTES) -> _Outcome:
    try:
        return _Outcome(path, game=replay_log(path, max_log_bytes))
    except LogSkipped as err:
        return _Outcome(path, reason=err.reason, detail=err.detail)
    except Exception as err:
        raise RuntimeError(f"unexpected error while replaying {path}: {type(err).__name__}: {err}") from err


class LogIdentity(NamedTuple):
    """
    What a log file is, from reading and parsing it only (no replay).

    :param game_id: the game's identity (:func:`~sb3_vlog.mahjong.tenhou.game_identity`)
    :param hand_ids: each hand's identity (:func:`~sb3_vlog.mahjong.tenhou.hand_identities`)
    """

    game_id: str
    hand_ids: list[str]


def identify_log(path: Path, max_log_bytes: int = DEFAULT_MAX_LOG_BYTES) -> LogIdentity:
    """
    The game and hand identities of a log file.

    :raises LogSkipped: when the file is not a readable mjlog
    """
    root = parse_log(read_log_bytes(path, max_log_bytes))
    return LogIdentity(game_identity(root), hand_identities(root))


def pick_unique_games(identities: dict[Path, LogIdentity], order: list[Path]) -> tuple[list[Path], dict[Path, str]]:
    """
    The files to replay: one per game, hands being the unit. A file whose hands are all or partly
    those of another file (a second copy, a copy cut between hands) is a duplicate of the file with
    the most hands (the first in ``order`` among equals), so no hand is stored twice and the train /
    validation split, by game, never puts one hand on both sides.

    :param identities: the identities of the readable files
    :param order: the files in the order the dataset stores them
    :return: the files kept, in ``order``, and for each duplicate why (naming the file kept)
    """
    rank = {path: i for i, path in enumerate(order)}
    owner_of_hand: dict[str, Path] = {}
    owner_of_game: dict[str, Path] = {}
    duplicates: dict[Path, str] = {}
    for path in sorted(identities, key=lambda p: (-len(identities[p].hand_ids), rank[p])):
        game_id, hand_ids = identities[path]
        if game_id in owner_of_game:
            duplicates[path] = f"the same game as {owner_of_game[game_id]}"
            continue
        shared = [h for h in hand_ids if h in owner_of_hand]
        if shared:
            duplicates[path] = (
                f"a part of the game in {owner_of_hand[shared[0]]}: {len(shared)} of its {len(hand_ids)} hand(s) are there"
            )
            continue
        owner_of_game[game_id] = path
        owner_of_hand.update(dict.fromkeys(hand_ids, path))
    return [p for p in order if p in identities and p not in duplicates], duplicates


def _worker_init() -> None:
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - torch is a dependency
        pass


def pool_context() -> Any:
    """``fork`` where the platform has it (fast: workers need not import torch again), else ``spawn``."""
    return mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")


def _outcomes(files: list[Path], pool: Any, max_log_bytes: int) -> Iterator[_Outcome]:
    process = functools.partial(_process, max_log_bytes=max_log_bytes)
    if pool is None:
        yield from map(process, files)
    else:
        yield from pool.imap(process, files, chunksize=1)


def build_dataset(
    log_dir: str | os.PathLike[str],
    out: str | os.PathLike[str],
    workers: int | None = None,
    validation_fraction: float = 0.1,
    overwrite: bool = False,
    progress: bool = True,
    max_log_bytes: int = DEFAULT_MAX_LOG_BYTES,
) -> dict[str, Any]:
    """
    Replay every log under ``log_dir`` and write the dataset to ``out``.

    Every argument is checked first; then the dataset is built in a temporary folder beside
    ``out`` and moved in when complete, so a failed, interrupted or killed build leaves an existing
    dataset at ``out`` as it was. Games are stored in file-name order whatever the number of
    workers. A game seen twice (the same parsed game, however its file is encoded), or a part of
    it (a copy cut between hands), is stored once, from the copy with the most hands; the others are
    listed as duplicates, so no hand is stored twice or in both splits. Every entry not used is listed in the report.

    :param log_dir: a directory of Tenhou logs (plain or gzip XML, any name), or one log file
    :param out: the dataset directory to create
    :param workers: processes replaying logs; ``None`` uses every core (``os.cpu_count()``)
    :param validation_fraction: share of games in the validation split, in [0, 1)
    :param overwrite: replace an existing dataset at ``out`` (only its files; other files stay)
    :param progress: show a progress bar
    :param max_log_bytes: the largest log read, on disk and decompressed (larger ones are skipped as ``too-large``)
    :return: the dataset's metadata (counts, splits, skipped files)
    :raises FileNotFoundError: no ``log_dir``, or no regular file in it
    :raises FileExistsError: ``out`` holds a dataset and not ``overwrite``, or holds other files only
    :raises ValueError: a bad argument, ``out`` inside ``log_dir``, or no usable game among the logs
    """
    check_validation_fraction(validation_fraction)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers must be an integer >= 1 (or None for every core), got {workers!r}.")
    if isinstance(max_log_bytes, bool) or not isinstance(max_log_bytes, int) or max_log_bytes < 1:
        raise ValueError(f"max_log_bytes must be an integer >= 1, got {max_log_bytes!r}.")
    out_path = Path(out).resolve()
    log_root = Path(log_dir).resolve()
    if out_path == log_root or log_root in out_path.parents:
        raise ValueError(
            f"OUT {out} is inside LOG_DIR {log_dir}: the dataset's own files would be read as logs; choose another OUT."
        )
    check_output_dir(out, overwrite)
    files, not_files = scan_log_dir(log_dir)
    # first pass, reading and parsing only: unreadable files and copies of a game need no replay
    early: dict[Path, _Outcome] = {}
    identities: dict[Path, LogIdentity] = {}
    for path in tqdm(files, desc="reading logs", unit="log", disable=not progress):
        try:
            identities[path] = identify_log(path, max_log_bytes)
        except LogSkipped as err:
            early[path] = _Outcome(path, reason=err.reason, detail=err.detail)
    unique, duplicates = pick_unique_games(identities, files)
    for path, detail in duplicates.items():
        early[path] = _Outcome(path, reason=SkipReason.DUPLICATE, detail=detail)
    n_workers = max(1, min((os.cpu_count() or 1) if workers is None else workers, len(unique)))
    decision_points = choice_points = 0
    with DatasetWriter(out, source="tenhou", overwrite=overwrite) as writer:
        for entry in not_files:
            writer.add_skipped(str(entry.path), entry.reason.value, entry.detail)
        pool = pool_context().Pool(n_workers, initializer=_worker_init) if n_workers > 1 else None
        try:
            bar = tqdm(total=len(files), desc="replaying logs", unit="log", disable=not progress)
            replayed = _outcomes(unique, pool, max_log_bytes)
            for path in files:  # file-name order, whatever the number of workers
                outcome = early.get(path) or next(replayed)
                name = str(outcome.path)
                game = outcome.game
                if game is None:
                    assert outcome.reason is not None
                    writer.add_skipped(name, outcome.reason.value, outcome.detail)
                else:
                    writer.add_game(
                        game.records, source=name, sha1=game.sha1, game_id=game.game_id, rules=game.rules.type_flags
                    )
                    decision_points += game.decision_points
                    choice_points += game.choice_points
                bar.update(1)
                bar.set_postfix(games=len(writer.games), skipped=len(writer.skipped), records=writer.n_records)
            bar.close()
        finally:
            if pool is not None:
                pool.terminate()
                pool.join()
        if not writer.games:
            reasons: dict[str, int] = {}
            for item in writer.skipped:
                reasons[item["reason"]] = reasons.get(item["reason"], 0) + 1
            raise ValueError(
                f"no usable game in LOG_DIR {log_dir}: all {len(writer.skipped)} entries were skipped {reasons}; "
                f"nothing was written{' and the dataset at OUT is unchanged' if Path(out).exists() else ''}."
            )
        return writer.close(
            validation_fraction=validation_fraction,
            counts={"files": len(files), "decision_points": decision_points, "choice_points": choice_points},
            log_dir=str(Path(log_dir).resolve()),
            workers=n_workers,
        )
