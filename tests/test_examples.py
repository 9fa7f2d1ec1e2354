"""Every file in examples/ runs (with small budgets), so the examples cannot drift from the code."""

import runpy
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))
SMALL_ARGS: dict[str, list[str]] = {
    "maze.py": ["--steps", "600", "--out", "out"],
    "compare_methods.py": ["--steps", "400"],
    "quickstart.py": ["--steps", "400"],
    "asym_ppo_point_mass.py": ["--steps", "1024"],
}


def test_every_example_has_small_arguments() -> None:
    assert EXAMPLES, "no examples found"
    assert {p.name for p in EXAMPLES} <= set(SMALL_ARGS), "give new examples small arguments in SMALL_ARGS"


@pytest.mark.parametrize("example", EXAMPLES, ids=lambda p: p.name)
def test_example_runs(example: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", [str(example), *SMALL_ARGS.get(example.name, [])])
    runpy.run_path(str(example), run_name="__main__")
