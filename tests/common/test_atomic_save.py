"""Saves are atomic: a failed save (here a file-size limit, as a full disk) leaves the previous file loadable."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from sb3_vlog import VLOGDQN, AsymmetricPPO
from sb3_vlog.common.save_util import replace_atomically
from sb3_vlog.envs.toy import OracleHintBandit

TOY = dict(n_contexts=8, n_actions=4)
ALGOS = {"VLOGDQN": dict(policy_kwargs=dict(hidden_size=16)), "AsymmetricPPO": dict(n_steps=16, batch_size=16)}


def _model(name: str, seed: int) -> VLOGDQN | AsymmetricPPO:
    cls = VLOGDQN if name == "VLOGDQN" else AsymmetricPPO
    return cls("MultiInputPolicy", OracleHintBandit(**TOY), seed=seed, **ALGOS[name])  # type: ignore[arg-type]


@pytest.mark.parametrize("name", list(ALGOS))
def test_save_over_a_model_under_a_file_size_limit_keeps_the_old_one(name: str, tmp_path: Path) -> None:
    path = tmp_path / "model.zip"
    old = _model(name, seed=0)
    old.save(path)
    before = path.read_bytes()
    obs = {"observation": np.random.default_rng(0).normal(size=(16, 8)).astype(np.float32)}
    actions, _ = old.predict(obs, deterministic=True)
    # another process saves a new model over it with a file-size limit below the file's size (a full disk)
    script = textwrap.dedent(
        f"""
        import resource, signal, sys
        import sb3_vlog
        from sb3_vlog.envs.toy import OracleHintBandit
        env = OracleHintBandit(**{TOY!r})
        model = getattr(sb3_vlog, {name!r})("MultiInputPolicy", env, seed=1, **{ALGOS[name]!r})
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, ({len(before) // 2}, {len(before) // 2}))
        try:
            model.save({str(path)!r})
        except OSError as err:
            print("save failed:", err.errno)
            sys.exit(3)
        """
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert done.returncode == 3, done.stdout + done.stderr
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.zip"]  # no temporary file left
    loaded = type(old).load(path)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], actions)


def test_save_keeps_sb3_paths_and_permissions(tmp_path: Path) -> None:
    model = _model("VLOGDQN", seed=0)
    model.save(tmp_path / "sub" / "model")  # as SB3: the folder is made and ".zip" added
    path = tmp_path / "sub" / "model.zip"
    assert path.is_file()
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask
    path.chmod(0o640)
    model.save(path)
    assert path.stat().st_mode & 0o777 == 0o640  # a replaced file keeps its permissions
    with open(tmp_path / "open.zip", "wb") as file:  # an open file is written as SB3 writes it
        model.save(file)
    assert type(model).load(tmp_path / "open.zip").num_timesteps == 0


def test_replace_atomically_leaves_the_old_file_when_the_write_raises(tmp_path: Path) -> None:
    path = tmp_path / "a.bin"
    path.write_bytes(b"old")

    def fail(file: object) -> None:
        file.write(b"partial")  # type: ignore[attr-defined]
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        replace_atomically(path, fail)
    assert path.read_bytes() == b"old" and sorted(os.listdir(tmp_path)) == ["a.bin"]
    replace_atomically(path, lambda f: f.write(b"new"))
    assert path.read_bytes() == b"new"
