"""This process's resident memory, split into anonymous memory and mapped-file pages (Linux, ``/proc/self/status``).

Pages of a memory-mapped file that the process has touched count in its resident set (``VmRSS``)
as ``RssFile``: they are the kernel's page cache, shared, and dropped under memory pressure
without being written anywhere. What the process itself allocated (arrays, tensors, a dataset
read into memory) is ``RssAnon``. A reader that memory-maps its data should keep ``RssAnon``
bounded whatever the data's size; its ``RssFile`` grows with what it reads, up to what the
kernel lets it keep.
"""

from __future__ import annotations

from pathlib import Path

STATUS_FIELDS = ("VmRSS", "VmHWM", "RssAnon", "RssFile", "RssShmem")
"""The fields of ``/proc/self/status`` read by :func:`process_memory` (``VmHWM``: the peak of ``VmRSS``)."""


def process_memory(status: str | Path = "/proc/self/status") -> dict[str, int]:
    """
    The resident memory of this process, in bytes.

    :param status: the status file to read (another process's: ``/proc/PID/status``)
    :return: ``VmRSS``, ``VmHWM`` (peak resident set), ``RssAnon``, ``RssFile``, ``RssShmem``
    :raises OSError: where there is no such file (not Linux) or it lacks a field
    """
    values: dict[str, int] = {}
    for line in Path(status).read_text().splitlines():
        name, _, rest = line.partition(":")
        if name in STATUS_FIELDS:
            number, _, unit = rest.strip().partition(" ")
            values[name] = int(number) * (1024 if unit.strip() == "kB" else 1)
    missing = [name for name in STATUS_FIELDS if name not in values]
    if missing:
        raise OSError(f"{status} has no {', '.join(missing)} (a Linux kernel >= 4.5 reports them).")
    return values
