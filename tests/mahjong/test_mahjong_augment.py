"""Suit / wind / dragon permutations: group structure, legality under permuted masks, inverses, consistency."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sb3_vlog.mahjong.augment import TileAugmenter, action_map, tile_map
from sb3_vlog.mahjong.dataset import MahjongDataset


def test_group_structure() -> None:
    aug = TileAugmenter()
    assert aug.n_permutations == 6 * 24 * 6
    assert len({m.tobytes() for m in aug.tile_maps}) == aug.n_permutations
    np.testing.assert_array_equal(aug.tile_maps[0], np.arange(34))
    for m, a in zip(aug.tile_maps, aug.action_maps, strict=True):
        assert sorted(m) == list(range(34)) and sorted(a) == list(range(54))
        # suits move as blocks keeping ranks; winds and dragons stay winds and dragons
        assert (m[:27] % 9 == np.arange(27) % 9).all()
        assert set(m[27:31]) == {27, 28, 29, 30} and set(m[31:34]) == {31, 32, 33}
        # a red five stays the red five of the suit its five goes to; relative actions are fixed
        np.testing.assert_array_equal(a[34:37], 34 + m[[4, 13, 22]] // 9)
        np.testing.assert_array_equal(a[37:], np.arange(37, 54))
    assert TileAugmenter(permute_winds=False).n_permutations == 36
    assert (TileAugmenter(permute_winds=False).tile_maps[:, 27:31] == np.arange(27, 31)).all()
    assert TileAugmenter(False, False, False).n_permutations == 1


def test_explicit_permutation() -> None:
    m = tile_map((1, 2, 0), (3, 2, 1, 0), (0, 2, 1))
    assert m[0] == 9 and m[13] == 22 and m[22] == 4  # 1m -> 1p, 5p -> 5s, 5s -> 5m
    assert m[27] == 30 and m[32] == 33
    a = action_map(m)
    assert a[34] == 35 and a[35] == 36 and a[36] == 34
    with pytest.raises(ValueError, match="permutation"):
        tile_map((0, 0, 1), (0, 1, 2, 3), (0, 1, 2))


def _check_batch(aug: TileAugmenter, b: dict[str, np.ndarray], seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = b["action"].shape[0]
    k = aug.draw(n, rng)
    obs, oracle = aug.observations(b["observation"], k), aug.observations(b["oracle"], k)
    actions, masks = aug.actions(b["action"], k), aug.masks(b["action_mask"], k)
    rows = np.arange(n)
    # every permuted decision is legal under its permuted mask, and masks keep their number of legal actions
    assert masks[rows, actions].all()
    np.testing.assert_array_equal(masks.sum(axis=1), b["action_mask"].sum(axis=1))
    # features and actions move together: legal discards are tiles in the (permuted) hand, taken discards too
    assert not (masks[:, :34] & ~obs[:, 0, :]).any()
    d = actions < 34
    assert obs[rows[d], 0, actions[d]].all()
    red = (actions >= 34) & (actions <= 36)
    assert obs[rows[red], 5, np.array([4, 13, 22])[actions[red] - 34]].all()
    # the tile counts of every plane are unchanged
    np.testing.assert_array_equal(obs.sum(axis=2), b["observation"].sum(axis=2))
    np.testing.assert_array_equal(oracle.sum(axis=2), b["oracle"].sum(axis=2))
    # applying the inverse gives back the record
    inv = aug.inverse_of(k)
    np.testing.assert_array_equal(aug.observations(obs, inv), b["observation"])
    np.testing.assert_array_equal(aug.observations(oracle, inv), b["oracle"])
    np.testing.assert_array_equal(aug.actions(actions, inv), b["action"])
    np.testing.assert_array_equal(aug.masks(masks, inv), b["action_mask"])


def test_every_record_of_selfplay_data(selfplay_dataset: Path) -> None:
    ds = MahjongDataset(selfplay_dataset, device="cpu")
    _check_batch(ds.augmenter, ds.numpy_batch(np.arange(len(ds))), seed=0)


def test_every_record_of_tenhou_data(tenhou_dataset: Path) -> None:
    ds = MahjongDataset(tenhou_dataset, device="cpu")
    _check_batch(ds.augmenter, ds.numpy_batch(np.arange(len(ds))), seed=1)


def test_sample_applies_one_permutation_to_state_and_next_state(selfplay_dataset: Path) -> None:
    ds = MahjongDataset(selfplay_dataset, device="cpu", seed=3)
    b = ds.numpy_batch(np.arange(len(ds)), augment=True)
    plain = ds.numpy_batch(np.arange(len(ds)), augment=False)
    assert not np.array_equal(b["observation"], plain["observation"])
    assert b["action_mask"][np.arange(len(ds)), b["action"]].all()
    # the next state's hand is the permuted next hand: its tiles relate to the permuted current hand as before
    has = ~plain["done"]
    before = (plain["observation"][has, 0] & plain["next_observation"][has, 0]).sum(axis=1)
    after = (b["observation"][has, 0] & b["next_observation"][has, 0]).sum(axis=1)
    np.testing.assert_array_equal(before, after)
    assert b["next_action_mask"][~has].all()
