"""A run's history without its weights: what a report reads, small enough to keep beside the docs.

A run directory (written by :func:`~sb3_vlog.experiments.runner.run_experiment`) holds its
history (``config.json``, ``evaluations.npz``, ``train_stats.csv``, ``monitor.csv``,
``result.json``) beside its weights and replay buffer (``model.zip``, ``checkpoint/``: megabytes
to gigabytes). :func:`archive_runs` copies
the history of every run below a directory into another with the same layout, ``monitor.csv``
gzipped, so tables and learning curves can be made again where the weights are gone (the latent
figures need a model and leave such runs out). :func:`open_monitor` reads either form.
"""

from __future__ import annotations

import gzip
import shutil
from pathlib import Path
from typing import IO

from sb3_vlog.experiments.plotting import find_runs
from sb3_vlog.experiments.runner import RUN_FILES

__all__ = ["HISTORY_FILES", "MONITOR", "archive_runs", "open_monitor"]

MONITOR = "monitor.csv"
"""The training episodes, archived gzipped as ``monitor.csv.gz``."""
HISTORY_FILES = tuple(name for name in RUN_FILES if name not in ("model.zip", MONITOR))
"""The files of a run's history copied as they are (those a run has: a cut run has no ``result.json``)."""


def open_monitor(run_dir: str | Path) -> IO[str]:
    """
    A run's ``monitor.csv`` (or the archived ``monitor.csv.gz``) opened as text.

    :raises FileNotFoundError: naming the run directory when it has neither
    """
    run_dir = Path(run_dir)
    plain, packed = run_dir / MONITOR, run_dir / f"{MONITOR}.gz"
    if plain.is_file():
        return open(plain, newline="")
    if packed.is_file():
        return gzip.open(packed, "rt", newline="")
    raise FileNotFoundError(f"{run_dir} has no {MONITOR} (nor an archived {MONITOR}.gz): it holds no training episodes.")


def archive_runs(src: str | Path, dst: str | Path) -> list[Path]:
    """
    Copy the history of every run below ``src`` (each directory with a ``config.json`` and an
    ``evaluations.npz``) to the same place below ``dst``, without weights, replay buffers or
    TensorBoard logs; a run already archived is replaced by its newer history.

    :param src: a directory of runs (e.g. ``runs/maze/defaults``)
    :param dst: where the histories go; must not lie inside ``src``
    :return: the archived run directories below ``dst``
    :raises ValueError: if ``dst`` lies inside ``src`` (an archive must not archive itself), or as
        :func:`~sb3_vlog.experiments.plotting.find_runs` does: no run below ``src``, or one that
        cannot be read
    """
    src, dst = Path(src).resolve(), Path(dst).resolve()
    if dst == src or src in dst.parents:
        raise ValueError(f"the archive {dst} lies inside the runs it archives ({src}); give a directory outside it.")
    if not src.is_dir():
        raise ValueError(f"no runs below {src}: it does not exist; nothing to archive.")
    written = []
    for run in sorted(curve.run_dir.resolve() for curve in find_runs([src])):
        target = dst / run.relative_to(src)
        target.mkdir(parents=True, exist_ok=True)
        for name in HISTORY_FILES:
            if (run / name).is_file():
                shutil.copyfile(run / name, target / name)
            else:
                (target / name).unlink(missing_ok=True)  # not finished now: no stale result
        if (run / MONITOR).is_file():
            with open(run / MONITOR, "rb") as plain, gzip.GzipFile(target / f"{MONITOR}.gz", "wb", mtime=0) as packed:
                shutil.copyfileobj(plain, packed)
        written.append(target)
    return written
