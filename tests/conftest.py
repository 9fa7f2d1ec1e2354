"""Test-suite settings: one torch thread (the suite runs on 2-core machines; threads only contend)."""

import importlib.util
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import pytest
import torch as th

th.set_num_threads(1)

ROOT = Path(__file__).resolve().parents[1]


def _load_script(relative_path: str) -> ModuleType:
    path = ROOT / relative_path
    spec = importlib.util.spec_from_file_location(path.stem.replace("-", "_") + "_script", path)
    assert spec is not None and spec.loader is not None, path
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def load_script() -> Callable[[str], ModuleType]:
    """Imports a script of the repository (``"benchmarks/maze.py"``) as a module, to call its functions."""
    return _load_script
