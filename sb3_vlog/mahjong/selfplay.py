"""A dataset from self-play with random legal actions, in the same format as the Tenhou builder's.

It needs no external files, so the whole offline pipeline (writer, loader, augmentation,
training) can be tested anywhere. Each game is a series of hands on
:class:`~sb3_vlog.envs.mahjong_table.SeededMahjongEnv`, every hand starting from 25000 points.
"""

from __future__ import annotations

import hashlib
import os
from typing import Any

import numpy as np
from tqdm import tqdm

from sb3_vlog.envs.mahjong_table import SeededMahjongEnv, hand_config, hand_seed
from sb3_vlog.mahjong.dataset import DatasetWriter, check_validation_fraction
from sb3_vlog.mahjong.records import GameRecorder, GameRecords


def play_random_game(seed: int, hands: int = 8) -> GameRecords:
    """
    One game of ``hands`` hands where all four seats pick uniformly among their legal actions.

    :param seed: seed of the walls and the choices
    :param hands: number of hands
    :return: the records of every decision with more than one legal action
    """
    env = SeededMahjongEnv()
    rng = np.random.default_rng(seed)
    recorder = GameRecorder()
    # MahjongEnv.step draws from numpy's global generator when a kan tile is ambiguous
    saved = np.random.get_state()
    np.random.seed(seed % (1 << 32))
    try:
        _play(env, rng, recorder, seed, hands)
    finally:
        np.random.set_state(saved)
    return recorder.finish()


def _play(env: SeededMahjongEnv, rng: np.random.Generator, recorder: GameRecorder, seed: int, hands: int) -> None:
    for h in range(hands):
        oya, wind = hand_config(h)
        env.reset(seed=hand_seed(seed, h), oya=oya, game_wind=wind)
        while not env.is_over():
            player = env.get_curr_player_id()
            mask = env.get_valid_actions(nhot=True)
            action = int(rng.choice(np.flatnonzero(mask)))
            if mask.sum() > 1:
                executor, oracle = env.full_observation(player)
                recorder.add(player, executor, oracle, mask, action)
            env.step(player, action)
        recorder.end_hand(env.get_payoffs())


def generate_selfplay_dataset(
    out: str | os.PathLike[str],
    n_games: int = 4,
    hands_per_game: int = 8,
    seed: int = 0,
    validation_fraction: float = 0.25,
    overwrite: bool = False,
    progress: bool = False,
) -> dict[str, Any]:
    """
    Write a random self-play dataset.

    :param out: the dataset directory to create
    :param n_games: number of games
    :param hands_per_game: hands per game
    :param seed: base seed (game ``g`` uses a seed derived from it)
    :param validation_fraction: share of games in the validation split
    :param overwrite: replace an existing dataset at ``out`` (only its files)
    :param progress: show a progress bar
    :return: the dataset's metadata
    """
    if n_games < 1 or hands_per_game < 1:
        raise ValueError(f"n_games and hands_per_game must be at least 1, got {n_games} and {hands_per_game}.")
    check_validation_fraction(validation_fraction)
    with DatasetWriter(out, source="selfplay", overwrite=overwrite) as writer:  # a failed or killed run leaves `out` as it was
        for g in tqdm(range(n_games), desc="self-play", unit="game", disable=not progress):
            game_seed = hand_seed(seed, g)
            records = play_random_game(game_seed, hands_per_game)
            name = f"selfplay:seed={seed}:game={g}"
            writer.add_game(records, source=name, sha1=hashlib.sha1(name.encode()).hexdigest())
        return writer.close(validation_fraction=validation_fraction, selfplay={"seed": seed, "hands_per_game": hands_per_game})
