"""Gymnasium registration and the optional ``envs`` extra."""

import importlib.util
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import sb3_vlog.envs
from sb3_vlog.envs import ENV_IDS, MINATAR_IDS, NoisyMinAtarEnv
from sb3_vlog.envs.mahjong import SingleSeatMahjongEnv

HAS = {name: importlib.util.find_spec(name) is not None for name in ("minatar", "pymahjong")}


def _needs(env_id: str) -> str | None:
    if "MinAtar" in env_id:
        return "minatar"
    if "Mahjong" in env_id:
        return "pymahjong"
    return None


def test_all_ids_registered():
    assert len(ENV_IDS) == 10  # 7 paper envs + 2 toy tasks + the noisy point mass
    for env_id in ENV_IDS:
        assert env_id in gym.registry
    assert set(MINATAR_IDS) == {"Breakout", "Seaquest", "SpaceInvaders", "Freeway", "Asterix"}
    sb3_vlog.envs.register_envs()  # idempotent


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_make_gives_the_oracle_contract(env_id):
    need = _needs(env_id)
    if need and not HAS[need]:
        pytest.skip(f"{need} not installed")
    env = gym.make(env_id)
    assert list(env.observation_space.spaces) == ["observation", "oracle"]
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    masks = getattr(env.unwrapped, "action_masks", None)
    action = int(np.flatnonzero(masks())[0]) if masks is not None else env.action_space.sample()
    obs, *_ = env.step(action)
    assert env.observation_space.contains(obs)
    env.close()


def test_minatar_game_from_id():
    if not HAS["minatar"]:
        pytest.skip("minatar not installed")
    assert gym.make(MINATAR_IDS["SpaceInvaders"]).unwrapped.game_name == "space_invaders"


def test_missing_minatar_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "minatar", None)  # makes `import minatar` fail
    with pytest.raises(ImportError, match=r"pip install 'sb3-vlog\[envs\]'") as err:
        gym.make(MINATAR_IDS["Breakout"])
    assert "minatar" in str(err.value)
    with pytest.raises(ImportError, match="minatar"):
        NoisyMinAtarEnv("Breakout")


def test_missing_pymahjong_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "pymahjong", None)
    with pytest.raises(ImportError, match=r"pymahjong.*pip install 'sb3-vlog\[envs\]'"):
        SingleSeatMahjongEnv()


def test_import_without_the_optional_packages():
    code = (
        "import sys\n"
        "sys.modules['minatar'] = None\n"
        "sys.modules['pymahjong'] = None\n"
        "import gymnasium as gym\n"
        "import sb3_vlog.envs\n"
        "gym.make('sb3_vlog/Maze-v0').reset(seed=0)\n"
        "try:\n"
        "    gym.make('sb3_vlog/Mahjong-v0')\n"
        "except ImportError as err:\n"
        "    print('ERR', err)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "ERR" in out.stdout and "sb3-vlog[envs]" in out.stdout
