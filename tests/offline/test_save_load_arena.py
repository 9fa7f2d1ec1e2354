"""Offline models: save -> load (by class and without knowing it) -> the same actions -> the arena plays them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sb3_vlog import VLOGDQN, BaselineDQN, OracleDQN, SuphxDQN
from sb3_vlog.mahjong import arena
from sb3_vlog.mahjong.arena import run_arena
from sb3_vlog.mahjong.dataset import MahjongDataset
from sb3_vlog.offline import OfflineTrainer, load_arena_player, load_model, make_offline_model
from sb3_vlog.offline.models import model_class_of


def _trained(algo: str, ds: MahjongDataset, hp: dict, objective: str = "bc"):  # type: ignore[no-untyped-def]
    model = make_offline_model(algo, ds.observation_space, ds.action_space, hp, seed=0, device="cpu")
    OfflineTrainer(model, ds, objective, progress_bar=False).train(2)
    return model


def test_save_load_same_actions(selfplay: MahjongDataset, small: dict, tmp_path: Path) -> None:
    batch = selfplay.numpy_batch(selfplay.split_indices["validation"][:20])
    obs = {"observation": batch["observation"], "oracle": batch["oracle"]}
    for algo, cls in (("vlog", VLOGDQN), ("baseline", BaselineDQN), ("oracle", OracleDQN), ("suphx", SuphxDQN)):
        model = _trained(algo, selfplay, small)
        model.save(tmp_path / f"{algo}.zip")
        loaded = cls.load(tmp_path / f"{algo}.zip", device="cpu")  # the class's own load, no env
        assert model_class_of(tmp_path / f"{algo}.zip") is cls
        expected, _ = model.predict(obs, action_masks=batch["action_mask"], deterministic=True)
        got, _ = loaded.predict(obs, action_masks=batch["action_mask"], deterministic=True)
        np.testing.assert_array_equal(expected, got)
        assert batch["action_mask"][np.arange(20), got].all()
        again, _ = load_model(tmp_path / f"{algo}.zip", device="cpu").predict(
            obs, action_masks=batch["action_mask"], deterministic=True
        )
        np.testing.assert_array_equal(expected, again)
    if hasattr(loaded, "beta"):
        assert loaded.beta == model.beta


def test_class_from_policy_without_offline_config(selfplay: MahjongDataset, small: dict, tmp_path: Path) -> None:
    for algo, cls in (("vlog", VLOGDQN), ("baseline", BaselineDQN), ("suphx", SuphxDQN)):
        model = make_offline_model(algo, selfplay.observation_space, selfplay.action_space, small, device="cpu")
        assert not hasattr(model, "offline_config")  # built directly, as an online run's model has none
        model.save(tmp_path / f"{algo}.zip")
        assert model_class_of(tmp_path / f"{algo}.zip") is cls
    (tmp_path / "junk.zip").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a saved SB3 model"):
        load_model(tmp_path / "junk.zip")
    with pytest.raises(FileNotFoundError):
        load_model(tmp_path / "missing.zip")


def test_arena_plays_saved_models(selfplay: MahjongDataset, small: dict, tmp_path: Path) -> None:
    assert arena.DEFAULT_LOADER is None  # the arena knows nothing of the trainer: the loader is given
    paths = []
    for algo in ("vlog", "baseline"):
        model = _trained(algo, selfplay, small, "cql")
        model.offline_config = {"algo": algo, "algo_class": f"{type(model).__module__}:{type(model).__name__}"}
        model.save(tmp_path / f"{algo}.zip")
        paths.append(str(tmp_path / f"{algo}.zip"))
    assert isinstance(load_arena_player(paths[0]), VLOGDQN)
    result = run_arena(paths, n_matches=2, hands_per_match=1, workers=1, seed=0, loader=load_arena_player, progress=False)
    assert result.protocol == "table1" and len(result.matches) == 2
    per = result.per_match()
    # zero-sum table: the two players' (each two seats) payoffs cancel
    np.testing.assert_allclose(per["payoff"].sum(axis=1), 0.0, atol=1e-6)
    again = run_arena(paths, n_matches=2, hands_per_match=1, workers=1, seed=0, loader=load_arena_player, progress=False)
    np.testing.assert_array_equal(per["payoff"], again.per_match()["payoff"])  # greedy models: reproducible


def test_offline_model_fine_tunes_online(selfplay: MahjongDataset, small: dict, tmp_path: Path) -> None:
    import gymnasium as gym

    import sb3_vlog.envs  # noqa: F401  (registers the ids)

    model = _trained("vlog", selfplay, small)
    model.save(tmp_path / "vlog.zip")
    env = gym.make("sb3_vlog/Mahjong-v0")
    assert env.observation_space == selfplay.observation_space and env.action_space == selfplay.action_space
    online = VLOGDQN.load(tmp_path / "vlog.zip", env=env, buffer_size=200, learning_starts=8, target_update_interval=4000)
    assert online.use_action_masks  # the env's masks are used again
    online.learn(24)
    assert online.num_timesteps >= 24 and online._n_updates > model._n_updates
