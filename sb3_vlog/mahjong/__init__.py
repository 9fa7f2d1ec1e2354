"""Offline Mahjong: datasets from Tenhou logs or self-play, tile augmentation, and a match arena on pymahjong.

Needs ``pymahjong`` (``pip install 'sb3-vlog[envs]'``). See ``docs/mahjong.md``.
"""

from sb3_vlog.envs.mahjong_table import SeededMahjongEnv
from sb3_vlog.mahjong.arena import RandomPlayer, make_player, run_arena
from sb3_vlog.mahjong.augment import TileAugmenter
from sb3_vlog.mahjong.builder import build_dataset
from sb3_vlog.mahjong.dataset import MahjongDataset, OfflineReplayBufferSamples
from sb3_vlog.mahjong.selfplay import generate_selfplay_dataset
from sb3_vlog.mahjong.tenhou import LogSkipped, SkipReason, replay_log

__all__ = [
    "LogSkipped",
    "MahjongDataset",
    "OfflineReplayBufferSamples",
    "RandomPlayer",
    "SeededMahjongEnv",
    "SkipReason",
    "TileAugmenter",
    "build_dataset",
    "generate_selfplay_dataset",
    "make_player",
    "replay_log",
    "run_arena",
]
