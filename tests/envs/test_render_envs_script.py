"""docs/scripts/render_envs.py writes the three env pictures of the docs."""

import numpy as np
import pytest

pytest.importorskip("matplotlib")
pytest.importorskip("minatar")
pytest.importorskip("pymahjong")


def test_render_envs_writes_the_pictures(tmp_path, load_script):
    module = load_script("docs/scripts/render_envs.py")
    module.main(["--out", str(tmp_path)])
    import matplotlib.image

    for name in ("maze.png", "noisy_minatar.png", "mahjong.png"):
        img = matplotlib.image.imread(tmp_path / name)
        assert img.ndim == 3 and min(img.shape[:2]) > 200
        assert np.unique(img.reshape(-1, img.shape[2]), axis=0).shape[0] > 10  # not blank
