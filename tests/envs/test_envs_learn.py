"""VLOGDQN learns for a few steps on every registered env (the masked Mahjong env included)."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th

import sb3_vlog.envs
from sb3_vlog.common.torch_layers import MahjongCNN, MinAtarCNN, MLPEncoder

VLOGDQN = pytest.importorskip("sb3_vlog").__dict__.get("VLOGDQN")
if VLOGDQN is None:
    pytest.skip("sb3_vlog.VLOGDQN is not available yet", allow_module_level=True)

SMALL = {"hidden_size": 32, "net_arch": [32, 32]}


@pytest.fixture(autouse=True, scope="module")
def one_torch_thread():
    """Small networks on a shared 2-core machine: one thread avoids oversubscription stalls."""
    threads = th.get_num_threads()
    th.set_num_threads(1)
    yield
    th.set_num_threads(threads)


def _learn(env: gym.Env, policy_kwargs: dict) -> "VLOGDQN":
    model = VLOGDQN(
        "MultiInputPolicy",
        env,
        learning_starts=200,
        batch_size=32,
        train_freq=4,
        target_update_interval=500,
        policy_kwargs={**SMALL, **policy_kwargs},
        seed=0,
    )
    model.learn(1_000)
    assert model.num_timesteps == 1_000
    return model


def test_learn_maze():
    model = _learn(gym.make("sb3_vlog/Maze-v0"), {"features_extractor_class": MLPEncoder})
    obs, _ = model.env.envs[0].reset(seed=0)
    action, _ = model.predict({"observation": obs["observation"]}, deterministic=True)  # executor only
    assert 0 <= int(action) < 4


@pytest.mark.parametrize("game", sb3_vlog.envs.MINATAR_GAMES)
def test_learn_noisy_minatar(game):
    pytest.importorskip("minatar")
    _learn(gym.make(sb3_vlog.envs.MINATAR_IDS[game]), {"features_extractor_class": MinAtarCNN})


def test_learn_mahjong_never_sends_an_illegal_action():
    pytest.importorskip("pymahjong")
    env = gym.make("sb3_vlog/Mahjong-v0", reward_scale=1e-3)  # SingleSeatMahjongEnv.step raises on an illegal action
    model = _learn(env, {"features_extractor_class": MahjongCNN})
    # the trained model can sit at the table as an opponent
    table = sb3_vlog.envs.SingleSeatMahjongEnv(opponents=model)
    table.reset(seed=0)
    terminated = False
    while not terminated:
        _, _, terminated, _, _ = table.step(int(np.flatnonzero(table.action_masks())[0]))
