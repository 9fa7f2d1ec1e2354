"""Random self-play data and the seeded env."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sb3_vlog.envs.mahjong_table import SeededMahjongEnv, hand_config, hand_seed
from sb3_vlog.mahjong.records import unpack_bits
from sb3_vlog.mahjong.selfplay import generate_selfplay_dataset, play_random_game


def test_seeded_env_deals_from_the_seed() -> None:
    env = SeededMahjongEnv()
    hands = []
    for seed in (1, 1, 2):
        env.reset(seed=seed)
        hands.append([t.to_string() for t in env.t.players[0].hand])
    assert hands[0] == hands[1] and hands[0] != hands[2]
    env.reset(seed=3, oya=2, game_wind="south")
    obs = env.get_obs(env.get_curr_player_id())
    assert np.flatnonzero(obs[78]).tolist() == [28] and np.flatnonzero(obs[79]).tolist() == [27]  # South round, dealer East
    with pytest.raises(ValueError, match="game_wind"):
        env.reset(seed=0, game_wind="up")
    assert [hand_config(h) for h in (0, 3, 4, 7, 8)] == [(0, "east"), (3, "east"), (0, "south"), (3, "south"), (0, "east")]
    assert hand_seed(0, 1) != hand_seed(0, 2) and hand_seed(5, 1) == hand_seed(5, 1)


def test_random_game_records() -> None:
    a, b, c = play_random_game(11, hands=2), play_random_game(11, hands=2), play_random_game(12, hands=2)
    np.testing.assert_array_equal(a.executor, b.executor)
    np.testing.assert_array_equal(a.action, b.action)
    assert len(a) != len(c) or not np.array_equal(a.action, c.action)
    mask = unpack_bits(a.action_mask, (54,))
    assert (mask.sum(axis=1) > 1).all() and mask[np.arange(len(a)), a.action].all()
    # each hand's point changes are zero-sum apart from riichi sticks left on the table
    totals = a.hand_point_changes.sum(axis=1)
    assert (totals <= 0).all() and (totals % 1000 == 0).all()
    assert a.n_hands == 2 and a.done.sum() == 8 - len(a.missing_player_hands)


def test_selfplay_dataset_metadata(selfplay_dataset: Path) -> None:
    import json

    meta = json.loads((selfplay_dataset / "metadata.json").read_text())
    assert meta["source"] == "selfplay" and meta["counts"]["games"] == 3 and meta["counts"]["hands"] == 12
    assert sum(meta["splits"][s]["records"] for s in ("train", "validation")) == meta["counts"]["records"]
    with pytest.raises(ValueError, match="at least 1"):
        generate_selfplay_dataset(selfplay_dataset.parent / "x", n_games=0)
