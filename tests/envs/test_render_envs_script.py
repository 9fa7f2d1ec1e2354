"""docs/scripts/render_envs.py writes the three env pictures of the docs."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")
pytest.importorskip("minatar")
pytest.importorskip("pymahjong")

SCRIPT = Path(__file__).resolve().parents[2] / "docs" / "scripts" / "render_envs.py"


def test_render_envs_writes_the_pictures(tmp_path):
    spec = importlib.util.spec_from_file_location("render_envs", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.main(["--out", str(tmp_path)])
    import matplotlib.image

    for name in ("maze.png", "noisy_minatar.png", "mahjong.png"):
        img = matplotlib.image.imread(tmp_path / name)
        assert img.ndim == 3 and min(img.shape[:2]) > 200
        assert np.unique(img.reshape(-1, img.shape[2]), axis=0).shape[0] > 10  # not blank
