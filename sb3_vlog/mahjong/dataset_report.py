"""The ``report.txt`` of a Mahjong dataset: its metadata's counts, splits and skipped files, for people.

:mod:`sb3_vlog.mahjong.dataset` re-exports :func:`format_report`.
"""

from __future__ import annotations

from typing import Any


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
