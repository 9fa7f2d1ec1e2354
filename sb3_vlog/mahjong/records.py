"""Turn the decisions of a game into stored transitions.

Both dataset sources (replayed Tenhou logs and random self-play) feed a :class:`GameRecorder`
one decision at a time and close each hand with the four players' point changes; it links every
decision to the same player's next decision in the hand, marks each player's last decision of the
hand as ``done`` with the hand's point change as reward, and packs the boolean arrays.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sb3_vlog.mahjong.actions import N_ACTIONS, N_EXECUTOR_PLANES, N_ORACLE_PLANES, N_TILE_TYPES, decision_types

EXECUTOR_BITS = N_EXECUTOR_PLANES * N_TILE_TYPES
ORACLE_BITS = N_ORACLE_PLANES * N_TILE_TYPES


def pack_bits(arrays: np.ndarray) -> np.ndarray:
    """Bit-pack boolean arrays of shape ``(n, ...)`` into ``uint8`` rows (numpy's big-endian bit order)."""
    arrays = np.asarray(arrays, dtype=bool)
    return np.packbits(arrays.reshape(arrays.shape[0], -1), axis=1)


def unpack_bits(rows: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """Inverse of :func:`pack_bits`: rows of shape ``(n, bytes)`` to booleans of shape ``(n, *shape)``."""
    count = int(np.prod(shape))
    return np.unpackbits(np.asarray(rows), axis=1, count=count).reshape((rows.shape[0], *shape)).view(bool)


@dataclass
class GameRecords:
    """
    The transitions of one game, indices local to the game.

    :param executor: packed executor observations, ``uint8 (n, 396)``
    :param oracle: packed oracle observations, ``uint8 (n, 77)``
    :param action_mask: packed legal-action masks, ``uint8 (n, 7)``
    :param action: the action taken, ``uint8 (n,)``
    :param reward: the player's point change when this is its last decision of the hand, else 0
    :param done: whether this is the player's last decision of the hand
    :param next_index: the player's next decision in the hand (local index), -1 when there is none
    :param player: the seat (0-3) that decided
    :param hand: the hand number within the game
    :param decision_type: :class:`~sb3_vlog.mahjong.actions.DecisionType` of the taken action
    :param n_hands: number of hands played
    :param hand_point_changes: the four players' point change in each hand, ``(n_hands, 4)``
    :param missing_player_hands: (hand, player) pairs in which that player had no decision with a
        choice, so its point change for that hand is in no record
    """

    executor: np.ndarray
    oracle: np.ndarray
    action_mask: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    done: np.ndarray
    next_index: np.ndarray
    player: np.ndarray
    hand: np.ndarray
    decision_type: np.ndarray
    n_hands: int
    hand_point_changes: np.ndarray
    missing_player_hands: list[tuple[int, int]] = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.action.shape[0])


class GameRecorder:
    """
    Collects the decisions of one game, hand by hand.

    Call :meth:`add` for every decision with a choice (more than one legal action), in the order
    they are made, :meth:`end_hand` after each hand, then :meth:`finish`.
    """

    def __init__(self) -> None:
        self._executor: list[np.ndarray] = []
        self._oracle: list[np.ndarray] = []
        self._mask: list[np.ndarray] = []
        self._action: list[int] = []
        self._player: list[int] = []
        self._hand: list[int] = []
        self._reward: list[float] = []
        self._done: list[bool] = []
        self._next: list[int] = []
        self._hand_start = 0
        self._n_hands = 0
        self._hand_points: list[np.ndarray] = []
        self._missing: list[tuple[int, int]] = []

    def add(self, player: int, executor: np.ndarray, oracle: np.ndarray, mask: np.ndarray, action: int) -> None:
        """
        Record one decision.

        :param player: the deciding seat, 0-3
        :param executor: its executor observation, ``(93, 34)``
        :param oracle: its oracle observation, ``(18, 34)``
        :param mask: the legal actions, ``(54,)`` booleans
        :param action: the action taken; must be legal under ``mask``
        :raises ValueError: on a wrong shape or an illegal action
        """
        mask = np.asarray(mask, dtype=bool).reshape(-1)
        if mask.shape[0] != N_ACTIONS:
            raise ValueError(f"action mask has {mask.shape[0]} entries, expected {N_ACTIONS}.")
        if not 0 <= action < N_ACTIONS or not mask[action]:
            raise ValueError(f"action {action} of player {player} is not legal here (legal: {np.flatnonzero(mask).tolist()}).")
        executor = np.asarray(executor, dtype=bool)
        oracle = np.asarray(oracle, dtype=bool)
        if executor.shape != (N_EXECUTOR_PLANES, N_TILE_TYPES) or oracle.shape != (N_ORACLE_PLANES, N_TILE_TYPES):
            raise ValueError(
                f"observations must be ({N_EXECUTOR_PLANES}, {N_TILE_TYPES}) and ({N_ORACLE_PLANES}, {N_TILE_TYPES}), "
                f"got {executor.shape} and {oracle.shape}."
            )
        self._executor.append(executor)
        self._oracle.append(oracle)
        self._mask.append(mask)
        self._action.append(int(action))
        self._player.append(int(player))
        self._hand.append(self._n_hands)
        self._reward.append(0.0)
        self._done.append(False)
        self._next.append(-1)

    def end_hand(self, point_changes: np.ndarray | list[float]) -> None:
        """
        Close the current hand.

        :param point_changes: each seat's point change over the hand (end minus start score)
        """
        points = np.asarray(point_changes, dtype=np.float64).reshape(-1)
        if points.shape[0] != 4:
            raise ValueError(f"point_changes needs 4 entries (one per seat), got {points.shape[0]}.")
        last: dict[int, int] = {}
        for i in range(self._hand_start, len(self._action)):
            p = self._player[i]
            if p in last:
                self._next[last[p]] = i
            last[p] = i
        for p in range(4):
            if p in last:
                self._done[last[p]] = True
                self._reward[last[p]] = float(points[p])
            else:
                self._missing.append((self._n_hands, p))
        self._hand_points.append(points)
        self._n_hands += 1
        self._hand_start = len(self._action)

    def finish(self) -> GameRecords:
        """The game's records; every hand must have been closed."""
        if self._hand_start != len(self._action):
            raise RuntimeError("finish() called with an open hand: call end_hand() after each hand's decisions.")
        n = len(self._action)
        action = np.asarray(self._action, dtype=np.uint8)
        if n:
            executor = pack_bits(np.stack(self._executor))
            oracle = pack_bits(np.stack(self._oracle))
            mask = pack_bits(np.stack(self._mask))
        else:
            executor = np.zeros((0, (EXECUTOR_BITS + 7) // 8), dtype=np.uint8)
            oracle = np.zeros((0, (ORACLE_BITS + 7) // 8), dtype=np.uint8)
            mask = np.zeros((0, (N_ACTIONS + 7) // 8), dtype=np.uint8)
        return GameRecords(
            executor=executor,
            oracle=oracle,
            action_mask=mask,
            action=action,
            reward=np.asarray(self._reward, dtype=np.float32),
            done=np.asarray(self._done, dtype=bool),
            next_index=np.asarray(self._next, dtype=np.int64),
            player=np.asarray(self._player, dtype=np.uint8),
            hand=np.asarray(self._hand, dtype=np.int32),
            decision_type=decision_types(action).astype(np.uint8),
            n_hands=self._n_hands,
            hand_point_changes=np.asarray(self._hand_points, dtype=np.float64).reshape(-1, 4),
            missing_player_hands=list(self._missing),
        )
