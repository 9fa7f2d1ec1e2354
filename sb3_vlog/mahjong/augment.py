"""Tile-symmetry augmentation (paper App. F.3): exchange the suits, the winds and the dragons.

A permutation relabels tile types: the three suits swap as blocks (ranks kept, so a 5 stays a 5
and chi shapes stay chi shapes), the four winds among themselves, the three dragons among
themselves. Every one of pymahjong's 111 observation planes is indexed by tile type on its
34-column axis (hand counts, melds, discards, tegiri flags, red fives, dora and dora indicators,
the table's and the player's own wind, the last action's tile, the available-action tiles, the
opponents' hands), so the permutation moves the columns of every plane. Actions 0-33 follow the
tile, 34-36 (red-five discards) follow the suit; chi variants (37-42) name the called tile's
place in the meld and pon variants (43-44) the use of a red five, both unchanged by a relabelling
that keeps ranks, as are kans, riichi, ron, tsumo, kyushukyuhai and the passes.

Wind permutations follow the paper, with one caveat: the player's own wind plane moves with the
winds, and East marks the dealer (who wins and pays 1.5 times), so a permuted record can show a
dealer sitting South. Pass ``permute_winds=False`` to keep winds fixed. The paper's authors also
reversed the 1-9 order of the suits; that breaks the dora order and is not offered here.
"""

from __future__ import annotations

import itertools

import numpy as np

from sb3_vlog.mahjong.actions import N_ACTIONS, N_TILE_TYPES, RED_FIVE_DISCARDS

SUIT_BLOCKS: tuple[range, range, range] = (range(0, 9), range(9, 18), range(18, 27))
WIND_TILES: tuple[int, ...] = (27, 28, 29, 30)
DRAGON_TILES: tuple[int, ...] = (31, 32, 33)


def tile_map(suits: tuple[int, ...], winds: tuple[int, ...], dragons: tuple[int, ...]) -> np.ndarray:
    """
    The tile relabelling of one permutation.

    :param suits: ``suits[s]`` is the suit that suit ``s`` becomes (a permutation of 0, 1, 2)
    :param winds: ``winds[w]`` is the wind that wind ``w`` (0 = East) becomes
    :param dragons: ``dragons[d]`` is the dragon that dragon ``d`` becomes
    :return: ``(34,)`` array, ``map[t]`` = new tile type of tile type ``t``
    """
    for name, perm, n in (("suits", suits, 3), ("winds", winds, 4), ("dragons", dragons, 3)):
        if sorted(perm) != list(range(n)):
            raise ValueError(f"{name} must be a permutation of 0..{n - 1}, got {perm}.")
    out = np.empty(N_TILE_TYPES, dtype=np.int64)
    for s, block in enumerate(SUIT_BLOCKS):
        out[list(block)] = np.asarray(SUIT_BLOCKS[suits[s]])
    for w, tile in enumerate(WIND_TILES):
        out[tile] = WIND_TILES[winds[w]]
    for d, tile in enumerate(DRAGON_TILES):
        out[tile] = DRAGON_TILES[dragons[d]]
    return out


def action_map(tiles: np.ndarray) -> np.ndarray:
    """
    The action relabelling that goes with a tile relabelling.

    :param tiles: a ``(34,)`` tile map from :func:`tile_map`
    :return: ``(54,)`` array, ``map[a]`` = new action of action ``a``
    """
    out = np.arange(N_ACTIONS, dtype=np.int64)
    out[:N_TILE_TYPES] = tiles
    for s, action in enumerate(RED_FIVE_DISCARDS):
        new_suit = int(tiles[SUIT_BLOCKS[s][0]]) // 9
        out[action] = RED_FIVE_DISCARDS[new_suit]
    return out


class TileAugmenter:
    """
    All suit / wind / dragon permutations, applied to batches.

    Permutation 0 is the identity. With every kind on there are 3! * 4! * 3! = 864 of them.

    :param permute_suits: exchange the three suits
    :param permute_winds: exchange the four winds (see the module's note on the dealer)
    :param permute_dragons: exchange the three dragons
    """

    def __init__(self, permute_suits: bool = True, permute_winds: bool = True, permute_dragons: bool = True) -> None:
        suits = list(itertools.permutations(range(3))) if permute_suits else [(0, 1, 2)]
        winds = list(itertools.permutations(range(4))) if permute_winds else [(0, 1, 2, 3)]
        dragons = list(itertools.permutations(range(3))) if permute_dragons else [(0, 1, 2)]
        maps = [tile_map(s, w, d) for s, w, d in itertools.product(suits, winds, dragons)]
        self.tile_maps = np.stack(maps)
        self.tile_inverse = np.argsort(self.tile_maps, axis=1)
        self.action_maps = np.stack([action_map(m) for m in maps])
        self.action_inverse = np.argsort(self.action_maps, axis=1)

    @property
    def n_permutations(self) -> int:
        return int(self.tile_maps.shape[0])

    def draw(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` permutation indices drawn uniformly."""
        return rng.integers(self.n_permutations, size=n)

    def inverse_of(self, k: np.ndarray) -> np.ndarray:
        """The index of the inverse of each permutation in ``k``."""
        k = np.asarray(k)
        inverse = self.tile_inverse[k]
        matches = (self.tile_maps[None, :, :] == inverse[:, None, :]).all(axis=2)
        return np.argmax(matches, axis=1)

    def observations(self, obs: np.ndarray, k: np.ndarray) -> np.ndarray:
        """
        Relabel tile columns: ``out[b, :, map[t]] = obs[b, :, t]``.

        :param obs: ``(batch, planes, 34)``
        :param k: ``(batch,)`` permutation indices
        """
        k = np.asarray(k)
        columns_first = np.swapaxes(obs, 1, 2)  # (batch, 34, planes): gathering whole rows is fast
        moved = columns_first[np.arange(k.shape[0])[:, None], self.tile_inverse[k]]
        return np.ascontiguousarray(np.swapaxes(moved, 1, 2))

    def actions(self, actions: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Relabel actions, ``(batch,)``."""
        return self.action_maps[np.asarray(k), np.asarray(actions)]

    def masks(self, masks: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Relabel action masks, ``(batch, 54)``: ``out[b, map[a]] = masks[b, a]``."""
        return np.take_along_axis(masks, self.action_inverse[np.asarray(k)], axis=1)
