"""The VLOG paper's benchmark environments, registered with Gymnasium on import.

``import sb3_vlog.envs`` registers

- ``sb3_vlog/Maze-v0``: the 10x10 maze (:class:`~sb3_vlog.envs.maze.MazeEnv`);
- ``sb3_vlog/NoisyMinAtar-{Breakout,Seaquest,SpaceInvaders,Freeway,Asterix}-v0``: MinAtar with
  broken pixels (:class:`~sb3_vlog.envs.minatar.NoisyMinAtarEnv`, needs ``minatar``);
- ``sb3_vlog/Mahjong-v0``: one seat of Riichi Mahjong (:class:`~sb3_vlog.envs.mahjong.SingleSeatMahjongEnv`,
  needs ``pymahjong``);
- ``sb3_vlog/OracleHintBandit-v0`` and ``sb3_vlog/MaskedHint-v0``: small toy tasks for tests and
  examples (:mod:`sb3_vlog.envs.toy`);
- ``sb3_vlog/NoisyPointMass-v0``: a continuous-control task, a point mass steered to a goal through
  a noisy position sensor (:class:`~sb3_vlog.envs.point_mass.NoisyPointMassEnv`).

Every env has a Dict observation with the executor under ``"observation"`` and the oracle under
``"oracle"``. The MinAtar and Mahjong packages are imported only when such an env is built, so this
module imports without them; making one then raises an ``ImportError`` that names the
``pip install 'sb3-vlog[envs]'`` command.
"""

from __future__ import annotations

from typing import Any

from gymnasium.envs.registration import register, registry

from sb3_vlog.envs._optional import ENVS_EXTRA_HINT
from sb3_vlog.envs.mahjong import SingleSeatMahjongEnv
from sb3_vlog.envs.maze import MazeEnv
from sb3_vlog.envs.minatar import NoisyMinAtarEnv
from sb3_vlog.envs.point_mass import NoisyPointMassEnv

NAMESPACE = "sb3_vlog"
MINATAR_GAMES: tuple[str, ...] = ("Breakout", "Seaquest", "SpaceInvaders", "Freeway", "Asterix")
MAZE_ID = f"{NAMESPACE}/Maze-v0"
MAHJONG_ID = f"{NAMESPACE}/Mahjong-v0"
MINATAR_IDS: dict[str, str] = {game: f"{NAMESPACE}/NoisyMinAtar-{game}-v0" for game in MINATAR_GAMES}
HINT_BANDIT_ID = f"{NAMESPACE}/OracleHintBandit-v0"
MASKED_HINT_ID = f"{NAMESPACE}/MaskedHint-v0"
NOISY_POINT_MASS_ID = f"{NAMESPACE}/NoisyPointMass-v0"
ENV_IDS: tuple[str, ...] = (MAZE_ID, *MINATAR_IDS.values(), MAHJONG_ID, HINT_BANDIT_ID, MASKED_HINT_ID, NOISY_POINT_MASS_ID)
"""All ids registered by this module."""


def _register(env_id: str, entry_point: str, kwargs: dict[str, Any] | None = None) -> None:
    if env_id in registry:  # re-import (e.g. importlib.reload): keep the first registration
        return
    register(id=env_id, entry_point=entry_point, kwargs=kwargs or {})


def register_envs() -> None:
    """Register every env of :data:`ENV_IDS` (idempotent; done on import)."""
    _register(MAZE_ID, "sb3_vlog.envs.maze:MazeEnv")
    for game, env_id in MINATAR_IDS.items():
        _register(env_id, "sb3_vlog.envs.minatar:NoisyMinAtarEnv", {"game": game})
    _register(MAHJONG_ID, "sb3_vlog.envs.mahjong:SingleSeatMahjongEnv")
    _register(HINT_BANDIT_ID, "sb3_vlog.envs.toy:OracleHintBandit")
    _register(MASKED_HINT_ID, "sb3_vlog.envs.toy:MaskedHintEnv")
    _register(NOISY_POINT_MASS_ID, "sb3_vlog.envs.point_mass:NoisyPointMassEnv")


register_envs()


__all__ = [
    "ENVS_EXTRA_HINT",
    "ENV_IDS",
    "HINT_BANDIT_ID",
    "MAHJONG_ID",
    "MASKED_HINT_ID",
    "MAZE_ID",
    "MINATAR_IDS",
    "NOISY_POINT_MASS_ID",
    "MazeEnv",
    "NoisyMinAtarEnv",
    "NoisyPointMassEnv",
    "SingleSeatMahjongEnv",
    "register_envs",
]
