"""A zip saved by one class is refused by another class's load(), naming both (also SB3's DQN)."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import pytest
from stable_baselines3 import DQN

from sb3_vlog import VLOGDQN, VLOGQRDQN, BaselineDQN, OracleDQN, SuphxDQN
from sb3_vlog.common.save_util import SAVED_CLASS_KEY
from sb3_vlog.envs.toy import OracleHintBandit

TOY = dict(n_contexts=8, n_actions=4)
CLASSES = [VLOGDQN, VLOGQRDQN, BaselineDQN, OracleDQN, SuphxDQN]


@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> dict[type, Path]:
    folder = tmp_path_factory.mktemp("saved")
    out = {}
    for cls in CLASSES:
        kwargs = dict(hidden_size=8, n_quantiles=3) if cls is VLOGQRDQN else dict(hidden_size=8)
        path = folder / f"{cls.__name__}.zip"
        cls("MultiInputPolicy", OracleHintBandit(**TOY), policy_kwargs=kwargs, buffer_size=10).save(path)
        out[cls] = path
    return out


@pytest.mark.parametrize("loader", CLASSES, ids=lambda c: c.__name__)
@pytest.mark.parametrize("saver", CLASSES, ids=lambda c: c.__name__)
def test_only_the_saving_class_loads(saved: dict[type, Path], saver: type, loader: type) -> None:
    if saver is loader:
        model = loader.load(saved[saver])
        assert type(model) is loader and getattr(model, SAVED_CLASS_KEY).endswith(f":{loader.__name__}")
        return
    with pytest.raises(ValueError, match=rf"holds a model saved by {saver.__name__} .*not by {loader.__name__}:"):
        loader.load(saved[saver])


def test_sb3_dqn_zip_is_refused(tmp_path: Path) -> None:
    DQN("MultiInputPolicy", OracleHintBandit(**TOY), buffer_size=10).save(tmp_path / "dqn.zip")
    with pytest.raises(ValueError, match=r"saved by SB3's DQN .*not by sb3_vlog's VLOGDQN"):
        VLOGDQN.load(tmp_path / "dqn.zip")


def _without_class_tag(src: Path, dst: Path) -> Path:
    """A copy of a zip as saved before the class was stored."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "data":
                entries = json.loads(data)
                del entries[SAVED_CLASS_KEY]
                data = json.dumps(entries).encode()
            zout.writestr(item, data)
    return dst


def test_files_without_the_class_tag_are_checked_by_policy_module(saved: dict[type, Path], tmp_path: Path) -> None:
    old_vlog = _without_class_tag(saved[VLOGDQN], tmp_path / "old_vlog.zip")
    assert isinstance(VLOGDQN.load(old_vlog), VLOGDQN)
    with pytest.raises(ValueError, match="another sb3_vlog method"):
        VLOGQRDQN.load(old_vlog)
    with pytest.raises(ValueError, match="another sb3_vlog method"):
        BaselineDQN.load(old_vlog)


def test_file_objects_and_non_zips(saved: dict[type, Path], tmp_path: Path) -> None:
    with open(saved[OracleDQN], "rb") as f, pytest.raises(ValueError, match="saved by OracleDQN"):
        BaselineDQN.load(f)
    buffer = io.BytesIO(saved[BaselineDQN].read_bytes())
    assert isinstance(BaselineDQN.load(buffer), BaselineDQN)  # the position was restored for SB3's reader
    (tmp_path / "junk.zip").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a saved SB3 model"):
        VLOGDQN.load(tmp_path / "junk.zip")
