"""Moved: the seeded four-seat table is :mod:`sb3_vlog.envs.mahjong_table` (kept here for one release)."""

from sb3_vlog.common.deprecation import moved_module

__getattr__, __dir__ = moved_module("sb3_vlog.mahjong.env", "sb3_vlog.envs.mahjong_table", globals())
