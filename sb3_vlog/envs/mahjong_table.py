"""pymahjong's four-seat ``MahjongEnv`` with a working seed.

In pymahjong 1.1.2, ``MahjongEnv.reset(seed=...)`` fails (it sets a ``seed`` attribute that its
C++ table does not have) and a table that is not seeded always deals the same tiles, so every
hand would be the same. :class:`SeededMahjongEnv` deals from ``Table.set_seed``; everything else
is ``MahjongEnv``'s.
"""

from __future__ import annotations

from collections.abc import Sequence

import MahjongPyWrapper as mp
import numpy as np
from pymahjong import MahjongEnv

WINDS: tuple[str, ...] = ("east", "south", "west", "north")


def hand_config(hand: int) -> tuple[int, str]:
    """
    Dealer seat and round wind of hand ``hand`` of a match: the deal passes around the table
    (seat ``hand % 4`` deals), East round for hands 0-3, South for 4-7, and so on.

    :return: ``(oya, game_wind)``
    """
    return hand % 4, ("east", "south")[(hand // 4) % 2]


def hand_seed(seed: int, *keys: int) -> int:
    """A wall seed derived from a base seed and keys (match, hand), via numpy's SeedSequence."""
    return int(np.random.SeedSequence([seed % (1 << 63), *keys]).generate_state(1)[0] & 0x7FFFFFFF)


class SeededMahjongEnv(MahjongEnv):  # type: ignore[misc]
    """``MahjongEnv`` whose :meth:`reset` deals from a seed."""

    def reset(  # type: ignore[override]
        self,
        *,
        seed: int,
        oya: int = 0,
        game_wind: str = "east",
        scores: Sequence[int] | None = None,
        kyoutaku: int = 0,
        honba: int = 0,
    ) -> None:
        """
        Start a hand.

        :param seed: seed of the wall (any integer; reduced to 31 bits)
        :param oya: the dealer's seat, 0-3
        :param game_wind: the round wind, ``"east"``, ``"south"``, ``"west"`` or ``"north"``
        :param scores: the four starting scores (default 25000 each)
        :param kyoutaku: riichi sticks on the table
        :param honba: repeat counters
        """
        if oya not in (0, 1, 2, 3):
            raise ValueError(f"oya must be a seat 0-3, got {oya}.")
        if game_wind not in WINDS:
            raise ValueError(f"game_wind must be one of {WINDS}, got {game_wind!r}.")
        scores = [self.INIT_POINTS] * 4 if scores is None else [int(s) for s in scores]
        if len(scores) != 4:
            raise ValueError(f"scores needs 4 entries, got {len(scores)}.")
        self.t = mp.Table()
        self.t.set_seed(int(seed) % (1 << 31))
        self.t.game_init_with_config([], scores, int(kyoutaku), int(honba), WINDS.index(game_wind), int(oya))
        self.riichi_stage2 = False
        self.may_riichi_tile_id = None
        self.game_count += 1
        self._proceed()

    def full_observation(self, player: int) -> tuple[np.ndarray, np.ndarray]:
        """The acting player's executor ``(93, 34)`` and oracle ``(18, 34)`` observations, encoded once."""
        full = self.get_full_obs(player)
        return full[: self.PLAYER_OBS_DIM], full[self.PLAYER_OBS_DIM :]
