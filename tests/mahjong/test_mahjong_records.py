"""GameRecorder: next-decision links, done flags, rewards, packing."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_vlog.mahjong.actions import DecisionType, decision_types, discard_action
from sb3_vlog.mahjong.records import GameRecorder, pack_bits, unpack_bits


def _decision(rng: np.random.Generator, action: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    executor = rng.random((93, 34)) < 0.3
    oracle = rng.random((18, 34)) < 0.3
    mask = rng.random(54) < 0.3
    mask[action] = True
    return executor, oracle, mask


def test_pack_roundtrip() -> None:
    rng = np.random.default_rng(0)
    x = rng.random((5, 93, 34)) < 0.5
    packed = pack_bits(x)
    assert packed.shape == (5, 396) and packed.dtype == np.uint8
    np.testing.assert_array_equal(unpack_bits(packed, (93, 34)), x)


def test_links_done_and_rewards() -> None:
    rng = np.random.default_rng(1)
    rec = GameRecorder()
    # hand 0: players 0, 1, 0, 2 decide; player 3 never has a choice
    seq0 = [(0, 5), (1, 53), (0, 12), (2, 40)]
    for player, action in seq0:
        rec.add(player, *_decision(rng, action), action)
    rec.end_hand([8000, -8000, 0, 0])
    # hand 1: player 1 twice
    for player, action in [(1, 3), (1, 48)]:
        rec.add(player, *_decision(rng, action), action)
    rec.end_hand([-1000, 1000, 0, 0])
    g = rec.finish()
    assert len(g) == 6 and g.n_hands == 2
    np.testing.assert_array_equal(g.next_index, [2, -1, -1, -1, 5, -1])
    np.testing.assert_array_equal(g.done, [False, True, True, True, False, True])
    np.testing.assert_array_equal(g.reward, [0, -8000, 8000, 0, 0, 1000])
    np.testing.assert_array_equal(g.hand, [0, 0, 0, 0, 1, 1])
    np.testing.assert_array_equal(g.player, [0, 1, 0, 2, 1, 1])
    assert g.missing_player_hands == [(0, 3), (1, 0), (1, 2), (1, 3)]
    np.testing.assert_array_equal(
        g.decision_type,
        [
            DecisionType.DISCARD,
            DecisionType.PASS,
            DecisionType.DISCARD,
            DecisionType.CALL,
            DecisionType.DISCARD,
            DecisionType.RIICHI,
        ],
    )


def test_illegal_action_and_open_hand_rejected() -> None:
    rng = np.random.default_rng(2)
    rec = GameRecorder()
    executor, oracle, mask = _decision(rng, 0)
    mask[7] = False
    with pytest.raises(ValueError, match="not legal"):
        rec.add(0, executor, oracle, mask, 7)
    rec.add(0, executor, oracle, mask, 0)
    with pytest.raises(RuntimeError, match="end_hand"):
        rec.finish()


def test_decision_types_and_red_discards() -> None:
    np.testing.assert_array_equal(
        decision_types(np.array([0, 33, 34, 36, 37, 44, 47, 48, 49, 50, 51, 52, 53])),
        [0, 0, 0, 0, 2, 2, 2, 1, 3, 3, 5, 4, 4],
    )
    assert [discard_action(t, True) for t in (4, 13, 22)] == [34, 35, 36]
    assert discard_action(13, False) == 13
    with pytest.raises(ValueError, match="no red copy"):
        discard_action(5, True)
    with pytest.raises(ValueError, match="must lie in"):
        decision_types(np.array([54]))
