"""The CLI's loaders read a model's pickled entries without running code from the file; SB3's load still does."""

from __future__ import annotations

import base64
import json
import os
import pickle
import zipfile
from pathlib import Path

import numpy as np
import pytest

from sb3_vlog import VLOGDQN
from sb3_vlog.common.safe_load import safe_custom_objects
from sb3_vlog.envs.toy import OracleHintBandit
from sb3_vlog.offline import load_arena_player, load_model

TOY = dict(n_contexts=8, n_actions=4)


class _Payload:
    """Pickles as ``os.system("touch MARKER")``: what a crafted model file can hold."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[object, tuple[str]]:
        return os.system, (f"touch {self.marker}",)


def _crafted(tmp_path: Path, entry: str) -> tuple[Path, Path]:
    """A saved VLOGDQN whose ``entry`` runs a shell command when unpickled."""
    model = VLOGDQN("MultiInputPolicy", OracleHintBandit(**TOY), policy_kwargs=dict(hidden_size=16), seed=0)
    path, marker = tmp_path / f"{entry}.zip", tmp_path / f"ran_{entry}"
    model.save(tmp_path / "clean.zip")
    with zipfile.ZipFile(tmp_path / "clean.zip") as source, zipfile.ZipFile(path, "w") as target:
        for item in source.infolist():
            content = source.read(item.filename)
            if item.filename == "data":
                data = json.loads(content)
                data[entry] = {":type:": "payload", ":serialized:": base64.b64encode(pickle.dumps(_Payload(marker))).decode()}
                content = json.dumps(data).encode()
            target.writestr(item, content)
    return path, marker


def test_a_crafted_schedule_runs_nothing_and_the_model_loads(tmp_path: Path) -> None:
    path, marker = _crafted(tmp_path, "lr_schedule")
    obs = {"observation": np.random.default_rng(0).normal(size=(4, 8)).astype(np.float32)}
    player = load_arena_player(path)  # the arena's loader
    assert not marker.exists()
    clean = VLOGDQN.load(tmp_path / "clean.zip")
    np.testing.assert_array_equal(player.predict(obs, deterministic=True)[0], clean.predict(obs, deterministic=True)[0])
    assert player.lr_schedule(1.0) == pytest.approx(1e-4)  # rebuilt from learning_rate
    load_model(path)  # the Python API keeps SB3's behaviour: it runs the file's code
    assert marker.exists()


@pytest.mark.parametrize("entry", ["action_space", "policy_class", "_last_obs"])
def test_a_crafted_entry_is_refused_by_name_and_runs_nothing(entry: str, tmp_path: Path) -> None:
    path, marker = _crafted(tmp_path, entry)
    with pytest.raises(ValueError, match=rf"its (entry '{entry}'|policy class) can(not)? .*running code from the file"):
        load_arena_player(path)
    with pytest.raises(ValueError, match="running code from the file"):
        safe_custom_objects(path)
    assert not marker.exists()


def test_a_clean_model_loads_with_every_entry_read_safely(tmp_path: Path) -> None:
    model = VLOGDQN("MultiInputPolicy", OracleHintBandit(**TOY), policy_kwargs=dict(hidden_size=16), learning_starts=10)
    model.learn(30)
    model.save(tmp_path / "m.zip")
    objects = safe_custom_objects(tmp_path / "m.zip")
    assert {"policy_class", "observation_space", "action_space", "lr_schedule", "_last_obs"} <= set(objects)
    assert objects["policy_class"] is type(model.policy) and objects["observation_space"] == model.observation_space
    loaded = VLOGDQN.load(tmp_path / "m.zip", custom_objects=objects)
    assert loaded.num_timesteps == model.num_timesteps and loaded.exploration_rate == model.exploration_rate
