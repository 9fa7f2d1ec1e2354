"""benchmarks/offline_memory.py: a tiny run writes a synthetic dataset, trains on it, prints the memory line, cleans up."""

import re
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import pytest

pytestmark = pytest.mark.skipif(not Path("/proc/self/status").is_file(), reason="reads /proc/self/status (Linux)")

LINE = re.compile(
    r"offline training memory: dataset ([0-9.]+) GiB \(([0-9,]+) records\), peak anonymous RSS ([0-9.]+) GiB, "
    r"peak total RSS ([0-9.]+) GiB \(mapped dataset pages included\), cap ([0-9.]+) GiB: (within|OVER) "
    r"\(dataset / cap = [0-9.]+\)"
)


def test_tiny_run_prints_the_memory_line_and_deletes_the_dataset(
    tmp_path: Path, load_script: Callable[[str], ModuleType], capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("pymahjong")
    script = load_script("benchmarks/offline_memory.py")
    args = ["--dataset-gb", "0.01", "--steps", "2", "--eval-freq", "1", "--eval-records", "64"]
    args += ["--hidden-size", "8", "--batch-size", "8", "--dir", str(tmp_path)]
    assert script.main([*args, "--rss-cap-gb", "64"]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    match = LINE.fullmatch(last)
    assert match, last
    assert float(match.group(1)) == pytest.approx(0.01, abs=0.005) and float(match.group(3)) > 0
    assert match.group(5) == "64.00" and match.group(6) == "within"
    assert list(tmp_path.iterdir()) == []  # the synthetic dataset is gone
    assert script.main([*args, "--rss-cap-gb", "0.001"]) == 1  # this process holds more than 1 MiB
    assert LINE.fullmatch(capsys.readouterr().out.strip().splitlines()[-1]).group(6) == "OVER"  # type: ignore[union-attr]
