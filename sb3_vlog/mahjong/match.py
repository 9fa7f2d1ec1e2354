"""One Mahjong match: the seatings of the players over matches and playing a match hand by hand.

:mod:`sb3_vlog.mahjong.arena` re-exports every name of this module and runs many matches.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import MahjongPyWrapper as mp
import numpy as np

from sb3_vlog.envs.mahjong_table import SeededMahjongEnv, hand_config, hand_seed
from sb3_vlog.mahjong.dataset_format import EXECUTOR_KEY, ORACLE_KEY
from sb3_vlog.mahjong.players import as_policy


def seatings(n_players: int) -> list[tuple[int, ...]]:
    """
    The seat rotations: for 2 players the six placements of two A (0) and two B (1); for 4 the 24
    orders. ``seatings(n)[m % len]`` gives, per seat, the player index of match ``m``.
    """
    if n_players == 2:
        return sorted(set(itertools.permutations((0, 0, 1, 1))))
    if n_players == 4:
        return list(itertools.permutations(range(4)))
    raise ValueError(f"the arena needs 2 or 4 players, got {n_players}.")


@dataclass
class MatchResult:
    """
    One match.

    :param match: its number
    :param seating: player index per seat
    :param payoffs: point change per hand and seat, ``(hands, 4)``
    :param wins: whether each seat won each hand, ``(hands, 4)``
    :param deal_ins: whether each seat dealt into a ron, ``(hands, 4)``
    :param deal: the deal (walls) it was played on; matches of one deal were dealt the same tiles
        (``None``: its own deal, the match number)
    """

    match: int
    seating: tuple[int, ...]
    payoffs: np.ndarray
    wins: np.ndarray
    deal_ins: np.ndarray
    deal: int | None = None

    @property
    def deal_index(self) -> int:
        """The deal it was played on (its match number when it has its own)."""
        return self.match if self.deal is None else self.deal

    @property
    def winner_seat(self) -> int:
        """The seat with the highest total (lowest seat on ties)."""
        return int(np.argmax(self.payoffs.sum(axis=0)))

    @property
    def seat_ranks(self) -> np.ndarray:
        """Each seat's final rank, 0 (first) to 3, by total; ties go to the lower seat, as for the winner."""
        order = sorted(range(4), key=lambda seat: (-float(self.payoffs[:, seat].sum()), seat))
        ranks = np.empty(4, dtype=np.int64)
        ranks[order] = np.arange(4)
        return ranks


def play_match(
    players: Sequence[Any], seed: int, hands: int = 8, env: SeededMahjongEnv | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Play one match with a player per seat.

    :param players: four players (callables or objects with ``predict``), by seat
    :param seed: seed of the walls
    :param hands: number of hands
    :param env: the env to use (a new one when ``None``)
    :return: payoffs, hand wins and deal-ins, each ``(hands, 4)``
    :raises ValueError: when a policy returns an illegal action
    """
    if len(players) != 4:
        raise ValueError(f"a match needs 4 seats, got {len(players)} players.")
    policies = [as_policy(p) for p in players]
    env = SeededMahjongEnv() if env is None else env
    payoffs = np.zeros((hands, 4))
    wins = np.zeros((hands, 4), dtype=bool)
    deal_ins = np.zeros((hands, 4), dtype=bool)
    for h in range(hands):
        oya, wind = hand_config(h)
        env.reset(seed=hand_seed(seed, h), oya=oya, game_wind=wind)
        while not env.is_over():
            seat = env.get_curr_player_id()
            mask = env.get_valid_actions(nhot=True)
            legal = np.flatnonzero(mask)
            if legal.shape[0] == 1:
                action = int(legal[0])
            else:
                executor, oracle = env.full_observation(seat)
                action = int(policies[seat]({EXECUTOR_KEY: executor, ORACLE_KEY: oracle}, mask))
                if not 0 <= action < mask.shape[0] or not mask[action]:
                    raise ValueError(
                        f"the player in seat {seat} chose action {action}, not legal here (legal: {legal.tolist()})."
                    )
            env.step(seat, action)
        payoffs[h] = env.get_payoffs()
        result = env.t.get_result()
        for s in result.winner:
            wins[h, int(s)] = True
        if result.result_type == mp.ResultType.RonAgari:
            for s in result.loser:
                deal_ins[h, int(s)] = True
    return payoffs, wins, deal_ins
