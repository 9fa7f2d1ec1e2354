"""What a Mahjong player is: the ``(obs, mask) -> action`` policy of a callable or of an SB3-style model; the random player.

:mod:`sb3_vlog.mahjong.arena` re-exports every name of this module and builds players from their
descriptions (:func:`~sb3_vlog.mahjong.arena.make_player`).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import numpy as np

Policy = Callable[[dict[str, np.ndarray], np.ndarray], int]
PlayerLoader = Callable[[str], Any]


class RandomPlayer:
    """
    Picks uniformly among the legal actions.

    :param seed: seed of its generator (the arena reseeds it for every match)
    """

    def __init__(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def reseed(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def __call__(self, obs: dict[str, np.ndarray], mask: np.ndarray) -> int:
        return int(self.rng.choice(np.flatnonzero(mask)))


def as_policy(player: Any) -> Policy:
    """
    The ``(obs, mask) -> action`` function of a player.

    :param player: an object with ``predict`` (SB3 style) or a callable
    :raises TypeError: for anything else
    """
    predict = getattr(player, "predict", None)
    if callable(predict):

        def act(obs: dict[str, np.ndarray], mask: np.ndarray) -> int:
            action, _ = predict(obs, action_masks=mask, deterministic=True)
            return int(np.asarray(action).reshape(-1)[0])

        return act
    if callable(player):
        return player
    raise TypeError(f"a player must be callable (obs, mask) -> action or have .predict(...), got {type(player).__name__}.")


def player_name(spec: Any) -> str:
    """A short display name of a player description."""
    if isinstance(spec, (str, os.PathLike)):
        return str(spec)
    return str(getattr(spec, "__name__", type(spec).__name__))
