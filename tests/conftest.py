"""Test-suite settings: one torch thread (the suite runs on 2-core machines; threads only contend).

SB3's ``configure(None)`` (every ``learn()`` without TensorBoard) makes an empty ``SB3-<time>``
folder in the system's temporary directory; the suite points ``SB3_LOGDIR`` at one folder per
worker instead and removes it at the end, so a test run leaves no folders behind. The loggers the
tests build write only to stdout there (SB3 passes its own formats), so nothing is shared.
"""

import importlib.util
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import pytest
import torch as th

th.set_num_threads(1)

_SB3_LOGDIR = tempfile.mkdtemp(prefix="sb3_vlog_tests_sb3_logdir_")
os.environ.setdefault("SB3_LOGDIR", _SB3_LOGDIR)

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


def pytest_unconfigure(config: pytest.Config) -> None:
    """Removes the folder SB3's default loggers were pointed at (in every process: xdist's controller too)."""
    shutil.rmtree(_SB3_LOGDIR, ignore_errors=True)
