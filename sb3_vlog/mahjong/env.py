"""Moved: the seeded four-seat table is :mod:`sb3_vlog.envs.mahjong_table` (kept here for one release)."""

from sb3_vlog.common.deprecation import warn_renamed
from sb3_vlog.envs.mahjong_table import WINDS, SeededMahjongEnv, hand_config, hand_seed

warn_renamed("sb3_vlog.mahjong.env", "sb3_vlog.envs.mahjong_table", stacklevel=2)

__all__ = ["WINDS", "SeededMahjongEnv", "hand_config", "hand_seed"]
