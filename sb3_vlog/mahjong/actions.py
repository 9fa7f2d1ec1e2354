"""The 54-action layout of pymahjong's ``MahjongEnv`` and the decision types used in reports.

The layout is pymahjong's (its ``MahjongEnv`` class constants are the source of truth, read here
rather than restated): 0-33 discard tile type t (non-red copy first), 34-36 discard the red five
of characters / dots / bamboos, 37-42 chi with the called tile lowest / middle / highest in the
meld (without, then with, a red five from the hand), 43-44 pon (without / with a red five),
45 ankan, 46 minkan, 47 kakan, 48 riichi, 49 ron (also chankan), 50 tsumo, 51 kyushukyuhai,
52 decline riichi, 53 decline a call or a win.

Tiles are indexed 0-33: 1-9 characters (0-8), 1-9 dots (9-17), 1-9 bamboos (18-26), East, South,
West, North (27-30), white, green, red dragon (31-33).
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np
from pymahjong import MahjongEnv

N_ACTIONS: int = MahjongEnv.ACTION_DIM
"""54: size of the action space."""
N_TILE_TYPES: int = MahjongEnv.MAHJONG_TILE_TYPES
"""34 tile types."""
N_EXECUTOR_PLANES: int = MahjongEnv.PLAYER_OBS_DIM
"""93 planes of the executor observation."""
N_ORACLE_PLANES: int = MahjongEnv.ORACLE_OBS_DIM
"""18 planes of the oracle observation (the three opponents' hands)."""

RED_FIVE_DISCARDS: tuple[int, int, int] = (34, 35, 36)
"""Discard the red five of characters, dots, bamboos."""
RED_FIVE_TILES: tuple[int, int, int] = (4, 13, 22)
"""The tile type of the red five of each suit (5m, 5p, 5s)."""

CHI_LEFT = MahjongEnv.CHILEFT
CHI_MIDDLE = MahjongEnv.CHIMIDDLE
CHI_RIGHT = MahjongEnv.CHIRIGHT
CHI_LEFT_RED = MahjongEnv.CHILEFT_USERED
CHI_MIDDLE_RED = MahjongEnv.CHIMIDDLE_USERED
CHI_RIGHT_RED = MahjongEnv.CHIRIGHT_USERED
PON = MahjongEnv.PON
PON_RED = MahjongEnv.PON_USERED
ANKAN = MahjongEnv.ANKAN
MINKAN = MahjongEnv.MINKAN
KAKAN = MahjongEnv.KAKAN
RIICHI = MahjongEnv.RIICHI
RON = MahjongEnv.RON
TSUMO = MahjongEnv.TSUMO
KYUSHUKYUHAI = MahjongEnv.PUSH
PASS_RIICHI = MahjongEnv.PASS_RIICHI
PASS_RESPONSE = MahjongEnv.PASS_RESPONSE


class DecisionType(IntEnum):
    """
    The kind of a recorded decision, from the action the player took (for per-type accuracy).

    ``DISCARD``: a discard (0-36); ``RIICHI``: declaring riichi (48); ``CALL``: chi, pon or a kan
    (37-47); ``WIN``: ron or tsumo (49, 50); ``PASS``: declining riichi or a call / win (52, 53);
    ``KYUSHU``: the abortive draw kyushukyuhai (51), rare and reported on its own.
    """

    DISCARD = 0
    RIICHI = 1
    CALL = 2
    WIN = 3
    PASS = 4
    KYUSHU = 5


DECISION_TYPE_NAMES: tuple[str, ...] = ("discard", "riichi", "chi/pon/kan", "ron/tsumo", "pass", "kyushukyuhai")
"""Display names, indexed by :class:`DecisionType`."""


def _decision_type_table() -> np.ndarray:
    table = np.empty(N_ACTIONS, dtype=np.uint8)
    table[: RED_FIVE_DISCARDS[-1] + 1] = DecisionType.DISCARD
    table[CHI_LEFT : KAKAN + 1] = DecisionType.CALL
    table[RIICHI] = DecisionType.RIICHI
    table[[RON, TSUMO]] = DecisionType.WIN
    table[KYUSHUKYUHAI] = DecisionType.KYUSHU
    table[[PASS_RIICHI, PASS_RESPONSE]] = DecisionType.PASS
    return table


DECISION_TYPE_OF_ACTION: np.ndarray = _decision_type_table()
"""``DECISION_TYPE_OF_ACTION[a]`` is the :class:`DecisionType` of taking action ``a``."""


def decision_types(actions: np.ndarray) -> np.ndarray:
    """
    The decision type of each taken action.

    :param actions: action indices in ``[0, 54)``
    :return: ``uint8`` array of :class:`DecisionType` values, same shape
    """
    actions = np.asarray(actions)
    if actions.size and (actions.min() < 0 or actions.max() >= N_ACTIONS):
        raise ValueError(f"actions must lie in [0, {N_ACTIONS}), got values from {actions.min()} to {actions.max()}.")
    return DECISION_TYPE_OF_ACTION[actions]


def discard_action(tile_type: int, red: bool) -> int:
    """
    The action that discards a tile.

    :param tile_type: tile type 0-33
    :param red: whether the tile is a red five
    :return: ``tile_type`` or, for a red five, 34-36
    """
    if red:
        if tile_type not in RED_FIVE_TILES:
            raise ValueError(f"tile type {tile_type} has no red copy (red fives are {RED_FIVE_TILES}).")
        return RED_FIVE_DISCARDS[RED_FIVE_TILES.index(tile_type)]
    return int(tile_type)
