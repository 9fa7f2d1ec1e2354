"""One owner per run directory: an ``flock`` on ``<run>/.lock``, held for the whole run or resume.

A second process that would write the same run directory (two ``sb3-vlog train`` with the same
default ``--out``, two ``--resume`` of one run, an ``--overwrite`` of a run still going) is refused
with one line naming the holder (its process id, host and command, written into the lock file).
The kernel releases an ``flock`` when its process dies, so a lock left by a killed process never
blocks: the file stays behind, unlocked, and the next run takes it. POSIX only (``fcntl``); works
on local file systems and on NFS with lock support.
"""

from __future__ import annotations

import json
import os
import socket
import sys
import time
from pathlib import Path
from typing import Any

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

RUN_LOCK_FILE = ".lock"
"""The lock file of a run directory (it stays behind when the run ends; only the ``flock`` matters)."""


class RunLockedError(BlockingIOError):
    """Another process holds the run directory's lock."""


def _holder_text(path: Path) -> str:
    try:
        holder: dict[str, Any] = json.loads(path.read_text() or "{}")
    except (OSError, ValueError):
        holder = {}
    if not holder:
        return "another process"
    command = " ".join(holder.get("argv", [])) or "?"
    return f"process {holder.get('pid', '?')} on {holder.get('host', '?')} (since {holder.get('started', '?')}: {command})"


class RunLock:
    """
    The lock of one run directory (the directory must exist).

    :param run_dir: the run directory
    """

    def __init__(self, run_dir: str | Path) -> None:
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / RUN_LOCK_FILE
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        """Whether this object holds the lock."""
        return self._fd is not None

    def acquire(self) -> RunLock:
        """
        Take the lock without waiting, and write who holds it into the lock file.

        :raises RunLockedError: naming the holder, when another process holds it
        """
        if fcntl is None:  # pragma: no cover - Windows: no lock
            return self
        if self._fd is not None:
            raise RuntimeError(f"{self.path} is already held by this object.")
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise RunLockedError(
                f"{self.run_dir} is in use by {_holder_text(self.path)}: wait for it to end or stop it, or choose another "
                "--out (a run directory has one writer at a time)."
            ) from None
        except BaseException:
            os.close(fd)
            raise
        holder = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "started": time.strftime("%Y-%m-%d %H:%M:%S"),
            "argv": sys.argv,
        }
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(holder).encode(), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        """Let the lock go (the file stays: removing it could race with a process opening it)."""
        if self._fd is None or fcntl is None:
            return
        fd, self._fd = self._fd, None
        try:
            fcntl.flock(fd, fcntl.LOCK_UN)
        finally:
            os.close(fd)

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def check_not_locked(run_dir: str | Path) -> None:
    """
    Refuse a run directory that another process is writing (nothing is held after the check).

    :raises RunLockedError: naming the holder
    """
    if (Path(run_dir) / RUN_LOCK_FILE).is_file():
        with RunLock(run_dir):
            pass
