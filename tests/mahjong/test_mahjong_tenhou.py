"""Replaying real Tenhou logs: legality, rewards against the log's own score changes, file handling."""

from __future__ import annotations

import gzip
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from sb3_vlog.mahjong.actions import PASS_RIICHI, RIICHI
from sb3_vlog.mahjong.records import unpack_bits
from sb3_vlog.mahjong.tenhou import GameRules, LogSkipped, SkipReason, replay_log


def _log_point_changes(path: Path) -> np.ndarray:
    """Each hand's point changes computed from the XML alone: the sc deltas, minus 1000 per riichi deposit."""
    hands: list[np.ndarray] = []
    for child in ET.parse(path).getroot():
        if child.tag == "INIT":
            hands.append(np.zeros(4))
        elif child.tag in ("AGARI", "RYUUKYOKU"):
            sc = [int(x) for x in str(child.get("sc")).split(",")]
            hands[-1] += np.asarray(sc[1::2]) * 100
        elif child.tag == "REACH" and child.get("step") == "2":
            hands[-1][int(str(child.get("who")))] -= 1000
    return np.stack(hands)


@pytest.fixture(scope="module")
def replayed(tenhou_logs: list[Path]):  # type: ignore[no-untyped-def]
    return [replay_log(p) for p in tenhou_logs]


def test_every_hand_replayed_and_rewards_match_the_log(tenhou_logs: list[Path], replayed) -> None:  # type: ignore[no-untyped-def]
    for path, game in zip(tenhou_logs, replayed, strict=True):
        expected = _log_point_changes(path)
        g = game.records
        # all hands, also after the double ron of the second log (pymahjong's checker alone stops there)
        assert g.n_hands == expected.shape[0] == len(ET.parse(path).getroot().findall("INIT"))
        np.testing.assert_array_equal(g.hand_point_changes, expected)
        for h in range(g.n_hands):
            for p in range(4):
                rows = np.flatnonzero((g.hand == h) & (g.player == p))
                if rows.size == 0:
                    assert (h, p) in g.missing_player_hands
                    continue
                # one done per player and hand, on its last decision, carrying the hand's point change
                assert g.done[rows].sum() == 1 and g.done[rows[-1]]
                assert g.reward[rows[-1]] == expected[h, p] and (g.reward[rows[:-1]] == 0).all()
                np.testing.assert_array_equal(g.next_index[rows[:-1]], rows[1:])
                assert g.next_index[rows[-1]] == -1


def test_actions_are_legal_and_consistent_with_the_observation(replayed) -> None:  # type: ignore[no-untyped-def]
    for game in replayed:
        g = game.records
        obs = unpack_bits(g.executor, (93, 34))
        mask = unpack_bits(g.action_mask, (54,))
        n = len(g)
        assert (mask.sum(axis=1) > 1).all()
        assert mask[np.arange(n), g.action].all()
        # discards of tile t are legal only with t in hand (plane 0), red-five discards only with the red five (plane 5)
        discard = g.action < 34
        assert obs[np.flatnonzero(discard), 0, g.action[discard]].all()
        legal_tiles = mask[:, :34]
        assert not (legal_tiles & ~obs[:, 0, :]).any()
        red = (g.action >= 34) & (g.action <= 36)
        assert obs[np.flatnonzero(red), 5, np.array([4, 13, 22])[g.action[red] - 34]].all()
        # riichi is two steps: a discard, then riichi / no riichi by the same player with exactly those two options
        step2 = np.flatnonzero((g.action == RIICHI) | (g.action == PASS_RIICHI))
        assert step2.size > 0
        for i in step2:
            assert set(np.flatnonzero(mask[i])) == {RIICHI, PASS_RIICHI}
            prev = np.flatnonzero(g.next_index == i)
            assert prev.size == 1 and g.action[prev[0]] <= 36 and g.player[prev[0]] == g.player[i]


def test_counts_match_the_log(tenhou_logs: list[Path], replayed) -> None:  # type: ignore[no-untyped-def]
    for path, game in zip(tenhou_logs, replayed, strict=True):
        root = ET.parse(path).getroot()
        g = game.records
        assert (g.action == RIICHI).sum() == len([c for c in root if c.tag == "REACH" and c.get("step") == "1"])
        assert (g.decision_type == 2).sum() == len(root.findall("N"))  # chi / pon / kan
        assert (g.decision_type == 3).sum() == len(root.findall("AGARI"))  # ron / tsumo
        assert game.decision_points > game.choice_points > 0


def test_gzip_and_any_file_name(tenhou_logs: list[Path], replayed, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    packed = tmp_path / "no_extension"
    packed.write_bytes(gzip.compress(tenhou_logs[0].read_bytes()))
    game = replay_log(packed)
    assert game.sha1 == replayed[0].sha1
    np.testing.assert_array_equal(game.records.executor, replayed[0].records.executor)
    np.testing.assert_array_equal(game.records.action, replayed[0].records.action)


def _variant(src: Path, dst: Path, go_type: str) -> Path:
    dst.write_text(src.read_text().replace('<GO type="169"', f'<GO type="{go_type}"'))
    return dst


@pytest.mark.parametrize(
    ("content", "reason"),
    [
        (b"# notes\n", SkipReason.NOT_A_LOG),
        (b"<html><body/></html>", SkipReason.NOT_A_LOG),
        (b"\x1f\x8b\x08\x00garbage", SkipReason.CORRUPT),
        (b"<mjloggm ver='2.3'><GO type='169'/><INIT", SkipReason.CORRUPT),
        (b"<mjloggm ver='2.3'><SHUFFLE/></mjloggm>", SkipReason.CORRUPT),
        (b"<mjloggm ver='2.3'><GO type='169'/></mjloggm>", SkipReason.NO_HANDS),
    ],
)
def test_unusable_files_are_classified(tmp_path: Path, content: bytes, reason: SkipReason) -> None:
    path = tmp_path / "f"
    path.write_bytes(content)
    with pytest.raises(LogSkipped) as info:
        replay_log(path)
    assert info.value.reason is reason


def test_rule_sets(tenhou_logs: list[Path], tmp_path: Path) -> None:
    with pytest.raises(LogSkipped) as info:
        replay_log(_variant(tenhou_logs[0], tmp_path / "sanma", str(169 | 0x10)))
    assert info.value.reason is SkipReason.THREE_PLAYER
    with pytest.raises(LogSkipped) as info:
        replay_log(_variant(tenhou_logs[0], tmp_path / "nored", str(169 | 0x02)))
    assert info.value.reason is SkipReason.UNSUPPORTED and "red" in info.value.detail
    # another room and a fast game play the same rules: replayed although pymahjong's checker only takes Tokujou/Houou
    game = replay_log(_variant(tenhou_logs[0], tmp_path / "ippan_fast", str(0x01 | 0x08 | 0x40)))
    assert game.records.n_hands == _log_point_changes(tenhou_logs[0]).shape[0]
    assert GameRules(169).hanchan and GameRules(169).red_fives and not GameRules(169).three_player


def test_mismatch_is_reported(tenhou_logs: list[Path], tmp_path: Path) -> None:
    text = tenhou_logs[0].read_text()
    root = ET.fromstring(text)
    agari = root.find("AGARI")
    assert agari is not None
    sc = str(agari.get("sc")).split(",")
    sc[1] = str(int(sc[1]) + 10)  # the log now claims other points
    agari.set("sc", ",".join(sc))
    path = tmp_path / "edited.xml"
    path.write_bytes(ET.tostring(root))
    with pytest.raises(LogSkipped) as info:
        replay_log(path)
    assert info.value.reason is SkipReason.REPLAY_MISMATCH
