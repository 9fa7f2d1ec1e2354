"""Matches between Mahjong players on pymahjong's four-seat ``MahjongEnv`` (paper Sec. 5.3).

A *player* is either a callable ``player(obs, mask) -> action`` (``obs`` a dict with
``"observation"`` (93, 34) and ``"oracle"`` (18, 34) booleans, ``mask`` the (54,) legal actions)
or an object with SB3's ``predict(obs, action_masks=mask, deterministic=True)`` (trained sb3_vlog
models). Players given by name are ``"random"`` (uniform over legal actions) or the path of a
saved model, loaded by the ``loader`` given: a ``load(path)`` function or ``"module:function"``
(``--loader MODULE:FUNCTION`` on the command line). The arena knows nothing of how models are
trained: :func:`sb3_vlog.offline.load_arena_player` loads any saved sb3_vlog model, and
``sb3-vlog mahjong arena`` passes it when no ``--loader`` is given.

A match is ``hands_per_match`` hands (8, as in the paper); each hand starts from 25000 points,
the deal passes around the table (seat ``h % 4`` deals hand ``h``), East round then South round,
and the walls come from the match seed. A player's match score is its summed point change; the
top score wins the match (ties go to the lower seat, seat 0 being the first dealer). Payoffs are
reported per hand, as the paper's "mean of points change per game".

- Two players ``A B`` (paper Table 1): two copies of A (tested) and two of B (reference) sit at
  the table, cycling over the six ways to seat them; A's payoff is the sum of its two copies'
  payoffs, and A wins a match when either copy ranks first (50% for equal strength).
- Four players (Table 2): one seat each, cycling over the 24 seatings; per player payoff, match
  win rate, hand win rate (hands it won by ron or tsumo) and deal-in rate (hands in which its
  discard was ronned).

Every figure is a mean over matches with its standard error (SEM). Matches run on all cores.

This module builds players from their descriptions and runs the matches on a pool of processes;
what a player is lives in :mod:`sb3_vlog.mahjong.players`, one match in :mod:`sb3_vlog.mahjong.match`
and the figures and CSV files in :mod:`sb3_vlog.mahjong.arena_stats`, and every name of those
modules is importable from here too.
"""

from __future__ import annotations

import importlib
import os
import random
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from sb3_vlog.envs.mahjong_table import SeededMahjongEnv, hand_seed
from sb3_vlog.mahjong.arena_stats import ArenaResult
from sb3_vlog.mahjong.arena_stats import format_summary as format_summary
from sb3_vlog.mahjong.arena_stats import mean_sem as mean_sem
from sb3_vlog.mahjong.arena_stats import write_csv as write_csv
from sb3_vlog.mahjong.match import MatchResult, play_match, seatings
from sb3_vlog.mahjong.players import PlayerLoader, RandomPlayer, as_policy, player_name
from sb3_vlog.mahjong.players import Policy as Policy

DEFAULT_LOADER: str | PlayerLoader | None = None
"""The loader used when none is given (``"module:function"`` or a callable). ``None``: a model path
needs ``loader=...``, e.g. :func:`sb3_vlog.offline.load_arena_player`, which loads any saved sb3_vlog
model (online or offline) on the CPU and plays it greedily over the legal actions."""

NO_LOADER_HINT = "pass loader=... (e.g. sb3_vlog.offline.load_arena_player) or --loader MODULE:FUNCTION"


def resolve_loader(loader: str | PlayerLoader | None) -> PlayerLoader | None:
    """
    A loader function from ``"module:function"``, a callable, or ``None`` (:data:`DEFAULT_LOADER`).

    :raises ValueError: for a malformed or unimportable ``"module:function"``
    """
    loader = DEFAULT_LOADER if loader is None else loader
    if loader is None or callable(loader):
        return loader
    module_name, sep, func_name = str(loader).partition(":")
    if not sep or not module_name or not func_name:
        raise ValueError(f"loader must be 'module:function', got {loader!r}.")
    try:
        func = getattr(importlib.import_module(module_name), func_name)
    except (ImportError, AttributeError) as err:
        raise ValueError(f"cannot import the player loader {loader!r}: {err}") from None
    if not callable(func):
        raise ValueError(f"player loader {loader!r} is not callable.")
    return func


def make_player(spec: Any, loader: str | PlayerLoader | None = None) -> Any:
    """
    A player from its description.

    :param spec: ``"random"``, the path of a saved model, or already a player (returned as is)
    :param loader: how to load a saved model (see :func:`resolve_loader`)
    :raises FileNotFoundError: for a path that does not exist
    :raises ValueError: when a model path is given but no loader is known
    """
    if not isinstance(spec, (str, os.PathLike)):
        as_policy(spec)  # validates
        return spec
    name = str(spec)
    if name == "random":
        return RandomPlayer()
    if not Path(name).exists():
        raise FileNotFoundError(f"player {name!r}: no such file; a player is 'random' or the path of a saved model.")
    func = resolve_loader(loader)
    if func is None:
        raise ValueError(f"player {name!r} is a file but no model loader is set; {NO_LOADER_HINT}.")
    return func(name)


# --- workers -------------------------------------------------------------------------------------

_WORKER: dict[str, Any] = {}


def _seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % (1 << 32))
    try:
        import torch

        torch.manual_seed(seed)
    except ImportError:  # pragma: no cover - torch is a dependency
        pass


def _rng_states() -> tuple[Any, Any, Any]:
    import torch

    return random.getstate(), np.random.get_state(), torch.get_rng_state()


def _restore_rng_states(states: tuple[Any, Any, Any]) -> None:
    import torch

    random.setstate(states[0])
    np.random.set_state(states[1])
    torch.set_rng_state(states[2])


def _init_worker(specs: Sequence[Any], loader: str | PlayerLoader | None, threads: int | None) -> None:
    if threads is not None:
        import torch

        torch.set_num_threads(threads)
    players = [make_player(s, loader) for s in specs]
    _WORKER["players"] = players
    _WORKER["policies"] = [as_policy(p) for p in players]
    _WORKER["env"] = SeededMahjongEnv()


def _run_match(task: tuple[int, int, int, bool]) -> MatchResult:
    match, seed, hands, duplicate = task
    players, policies = _WORKER["players"], _WORKER["policies"]
    rotations = seatings(len(players))
    seating = rotations[match % len(rotations)]
    match_seed = hand_seed(seed, match)
    deal = match // len(rotations) if duplicate else None
    _seed_everything(match_seed)
    for i, p in enumerate(players):
        reseed = getattr(p, "reseed", None)
        if callable(reseed):
            reseed(hand_seed(match_seed, 1000 + i))
    walls = hand_seed(seed, deal) if deal is not None else match_seed
    payoffs, wins, deal_ins = play_match([policies[i] for i in seating], walls, hands, env=_WORKER["env"])
    return MatchResult(match, tuple(seating), payoffs, wins, deal_ins, deal)


def run_arena(
    players: Sequence[Any],
    n_matches: int,
    hands_per_match: int = 8,
    workers: int | None = None,
    seed: int = 0,
    loader: str | PlayerLoader | None = None,
    progress: bool = True,
    torch_threads: int | None = 1,
    duplicate: bool = False,
) -> ArenaResult:
    """
    Play ``n_matches`` matches (see the module doc for the protocols).

    :param players: 2 or 4 players: ``"random"``, model paths, callables or objects with ``predict``
    :param n_matches: number of matches; with ``duplicate``, a multiple of the seatings (6 for 2
        players, 24 for 4)
    :param hands_per_match: hands per match
    :param workers: processes; ``None`` uses every core
    :param seed: seed of the walls and of the players' randomness (results do not depend on ``workers``)
    :param loader: how to load model paths (``"module:function"`` or a callable, e.g.
        :func:`sb3_vlog.offline.load_arena_player`; default :data:`DEFAULT_LOADER`)
    :param progress: show a progress bar
    :param torch_threads: torch threads per worker, and of this process while it plays the matches itself
        (``workers=1``; its count is put back afterwards); ``None`` leaves torch's default
    :param duplicate: play every deal in every seating (matches ``6 d .. 6 d + 5`` of two players,
        ``24 d .. 24 d + 23`` of four, share the walls of deal ``d``), so that the luck of the deal
        falls on every player alike and the matches pair by deal
        (:meth:`~sb3_vlog.mahjong.arena_stats.ArenaResult.paired_differences`)
    """
    if len(players) not in (2, 4):
        raise ValueError(f"the arena needs 2 players (Table 1 protocol) or 4 (Table 2), got {len(players)}.")
    if n_matches < 1 or hands_per_match < 1:
        raise ValueError(f"n_matches and hands_per_match must be at least 1, got {n_matches} and {hands_per_match}.")
    n_seatings = len(seatings(len(players)))
    if duplicate and n_matches % n_seatings:
        raise ValueError(
            f"duplicate matches play each deal in all {n_seatings} seatings of {len(players)} players: n_matches must be "
            f"a multiple of {n_seatings}, got {n_matches}."
        )
    for spec in players:  # fail early, in this process, on a bad description
        if isinstance(spec, (str, os.PathLike)) and str(spec) != "random":
            if not Path(spec).exists():
                raise FileNotFoundError(
                    f"player {str(spec)!r}: no such file; a player is 'random' or the path of a saved model."
                )
            if resolve_loader(loader) is None:
                raise ValueError(f"player {str(spec)!r} is a file but no model loader is set; {NO_LOADER_HINT}.")
    names = [player_name(p) for p in players]
    if len(set(names)) < len(names):
        names = [f"{n} #{i}" for i, n in enumerate(names)]
    result = ArenaResult(
        players=names,
        protocol="table1" if len(players) == 2 else "table2",
        hands_per_match=hands_per_match,
        duplicate=duplicate,
    )
    tasks = [(m, seed, hands_per_match, duplicate) for m in range(n_matches)]
    n_workers = min((os.cpu_count() or 1) if workers is None else int(workers), n_matches)
    if n_workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}.")
    bar = tqdm(total=n_matches, desc="matches", unit="match", disable=not progress)
    if n_workers == 1:  # in this process: its torch threads and random states are put back afterwards
        import torch

        saved = dict(_WORKER)
        rng_states = _rng_states()
        threads = torch.get_num_threads()
        try:
            _init_worker(list(players), loader, torch_threads)
            for task in tasks:
                result.matches.append(_run_match(task))
                bar.update(1)
        finally:
            _WORKER.clear()
            _WORKER.update(saved)
            _restore_rng_states(rng_states)
            torch.set_num_threads(threads)
    else:
        from sb3_vlog.mahjong.builder import pool_context

        for spec in players:  # a loader error in a pool's initializer would only restart the workers
            make_player(spec, loader)

        with pool_context().Pool(n_workers, initializer=_init_worker, initargs=(list(players), loader, torch_threads)) as pool:
            for r in pool.imap(_run_match, tasks, chunksize=max(1, min(8, n_matches // (4 * n_workers)))):
                result.matches.append(r)
                bar.update(1)
    bar.close()
    return result
