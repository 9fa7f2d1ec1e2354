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
"""

from __future__ import annotations

import csv
import importlib
import itertools
import os
import random
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import MahjongPyWrapper as mp
import numpy as np
from tqdm import tqdm

from sb3_vlog.common.deprecation import renamed_attributes
from sb3_vlog.envs.mahjong_table import SeededMahjongEnv, hand_config, hand_seed
from sb3_vlog.mahjong.dataset import EXECUTOR_KEY, ORACLE_KEY

Policy = Callable[[dict[str, np.ndarray], np.ndarray], int]
PlayerLoader = Callable[[str], Any]

DEFAULT_LOADER: str | PlayerLoader | None = None
"""The loader used when none is given (``"module:function"`` or a callable). ``None``: a model path
needs ``loader=...``, e.g. :func:`sb3_vlog.offline.load_arena_player`, which loads any saved sb3_vlog
model (online or offline) on the CPU and plays it greedily over the legal actions."""

NO_LOADER_HINT = "pass loader=... (e.g. sb3_vlog.offline.load_arena_player) or --loader MODULE:FUNCTION"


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


def player_name(spec: Any) -> str:
    """A short display name of a player description."""
    if isinstance(spec, (str, os.PathLike)):
        return str(spec)
    return str(getattr(spec, "__name__", type(spec).__name__))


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
    """

    match: int
    seating: tuple[int, ...]
    payoffs: np.ndarray
    wins: np.ndarray
    deal_ins: np.ndarray

    @property
    def winner_seat(self) -> int:
        """The seat with the highest total (lowest seat on ties)."""
        return int(np.argmax(self.payoffs.sum(axis=0)))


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


def _run_match(task: tuple[int, int, int]) -> MatchResult:
    match, seed, hands = task
    players, policies = _WORKER["players"], _WORKER["policies"]
    seating = seatings(len(players))[match % len(seatings(len(players)))]
    match_seed = hand_seed(seed, match)
    _seed_everything(match_seed)
    for i, p in enumerate(players):
        reseed = getattr(p, "reseed", None)
        if callable(reseed):
            reseed(hand_seed(match_seed, 1000 + i))
    payoffs, wins, deal_ins = play_match([policies[i] for i in seating], match_seed, hands, env=_WORKER["env"])
    return MatchResult(match, tuple(seating), payoffs, wins, deal_ins)


# --- results --------------------------------------------------------------------------------------


def mean_sem(values: np.ndarray) -> tuple[float, float]:
    """Mean and standard error of the mean (0 for a single value)."""
    values = np.asarray(values, dtype=np.float64)
    if values.size == 0:
        return float("nan"), float("nan")
    sem = float(values.std(ddof=1) / np.sqrt(values.size)) if values.size > 1 else 0.0
    return float(values.mean()), sem


@dataclass
class ArenaResult:
    """
    All matches of an arena run.

    :param players: display names, by player index
    :param protocol: ``"table1"`` (2 players) or ``"table2"`` (4 players)
    :param hands_per_match: hands per match
    :param matches: the matches, in order
    """

    players: list[str]
    protocol: str
    hands_per_match: int
    matches: list[MatchResult] = field(default_factory=list)

    def per_match(self) -> dict[str, np.ndarray]:
        """
        Per match and player: ``payoff`` (summed over the player's seats, per hand), ``match_win``,
        ``hand_win_rate`` and ``deal_in_rate`` (averaged over its seats and the hands); ``(matches, players)``.
        """
        n = len(self.players)
        out = {k: np.zeros((len(self.matches), n)) for k in ("payoff", "match_win", "hand_win_rate", "deal_in_rate")}
        for m, r in enumerate(self.matches):
            seating = np.asarray(r.seating)
            for i in range(n):
                seats = seating == i
                out["payoff"][m, i] = r.payoffs[:, seats].sum() / self.hands_per_match
                out["match_win"][m, i] = float(seating[r.winner_seat] == i)
                out["hand_win_rate"][m, i] = r.wins[:, seats].mean()
                out["deal_in_rate"][m, i] = r.deal_ins[:, seats].mean()
        return out

    def summary_rows(self) -> list[dict[str, Any]]:
        """One row per player: every figure as mean and SEM over matches (rates in percent)."""
        per = self.per_match()
        rows = []
        for i, name in enumerate(self.players):
            role = ("tested", "reference")[i] if self.protocol == "table1" else "player"
            row: dict[str, Any] = {"player": name, "role": role, "seats": 2 if self.protocol == "table1" else 1}
            for key, scale in (("payoff", 1.0), ("match_win", 100.0), ("hand_win_rate", 100.0), ("deal_in_rate", 100.0)):
                mean, sem = mean_sem(per[key][:, i] * scale)
                name_out = key + "_pct" if scale != 1.0 else key
                row[name_out] = mean
                row[name_out + "_sem"] = sem
            row["matches"] = len(self.matches)
            rows.append(row)
        return rows


def format_summary(result: ArenaResult) -> str:
    """A table of the summary, ``mean ± SEM``."""
    head = (
        f"protocol {result.protocol} ({'2 tested + 2 reference seats' if result.protocol == 'table1' else '4 players'}), "
        f"{len(result.matches)} matches of {result.hands_per_match} hands; payoff = points per hand"
        + (" (the two seats summed)" if result.protocol == "table1" else "")
    )
    lines = [head, f"{'player':<30} {'role':<9} {'payoff':>16} {'match win %':>14} {'hand win %':>14} {'deal-in %':>14}"]
    for row in result.summary_rows():
        lines.append(
            f"{row['player'][-30:]:<30} {row['role']:<9} {row['payoff']:>9.1f} ± {row['payoff_sem']:<5.1f}"
            f" {row['match_win_pct']:>6.1f} ± {row['match_win_pct_sem']:<5.1f}"
            f" {row['hand_win_rate_pct']:>6.2f} ± {row['hand_win_rate_pct_sem']:<5.2f}"
            f" {row['deal_in_rate_pct']:>6.2f} ± {row['deal_in_rate_pct_sem']:<5.2f}"
        )
    return "\n".join(lines)


def write_csv(result: ArenaResult, path: str | os.PathLike[str]) -> list[Path]:
    """
    Write the summary to ``path`` and the per-match figures to ``<stem>_matches.csv`` beside it.

    :return: the two paths
    """
    summary_path = Path(path)
    summary_path.parent.mkdir(parents=True, exist_ok=True)
    rows = result.summary_rows()
    with open(summary_path, "w", newline="") as f:
        dict_writer = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        dict_writer.writeheader()
        dict_writer.writerows(rows)
    matches_path = summary_path.with_name(summary_path.stem + "_matches.csv")
    per = result.per_match()
    with open(matches_path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["match", "seating", "player", *per.keys()])
        for m, r in enumerate(result.matches):
            for i, name in enumerate(result.players):
                writer.writerow([r.match, "".join(map(str, r.seating)), name, *(per[k][m, i] for k in per)])
    return [summary_path, matches_path]


def run_arena(
    players: Sequence[Any],
    n_matches: int,
    hands_per_match: int = 8,
    workers: int | None = None,
    seed: int = 0,
    loader: str | PlayerLoader | None = None,
    progress: bool = True,
    torch_threads: int | None = 1,
) -> ArenaResult:
    """
    Play ``n_matches`` matches (see the module doc for the protocols).

    :param players: 2 or 4 players: ``"random"``, model paths, callables or objects with ``predict``
    :param n_matches: number of matches
    :param hands_per_match: hands per match
    :param workers: processes; ``None`` uses every core
    :param seed: seed of the walls and of the players' randomness (results do not depend on ``workers``)
    :param loader: how to load model paths (``"module:function"`` or a callable, e.g.
        :func:`sb3_vlog.offline.load_arena_player`; default :data:`DEFAULT_LOADER`)
    :param progress: show a progress bar
    :param torch_threads: torch threads per worker (``None`` leaves torch's default)
    """
    if len(players) not in (2, 4):
        raise ValueError(f"the arena needs 2 players (Table 1 protocol) or 4 (Table 2), got {len(players)}.")
    if n_matches < 1 or hands_per_match < 1:
        raise ValueError(f"n_matches and hands_per_match must be at least 1, got {n_matches} and {hands_per_match}.")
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
    result = ArenaResult(players=names, protocol="table1" if len(players) == 2 else "table2", hands_per_match=hands_per_match)
    tasks = [(m, seed, hands_per_match) for m in range(n_matches)]
    n_workers = min((os.cpu_count() or 1) if workers is None else int(workers), n_matches)
    if n_workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}.")
    bar = tqdm(total=n_matches, desc="matches", unit="match", disable=not progress)
    if n_workers == 1:
        saved = dict(_WORKER)
        rng_states = _rng_states()
        try:
            _init_worker(list(players), loader, None)
            for task in tasks:
                result.matches.append(_run_match(task))
                bar.update(1)
        finally:
            _WORKER.clear()
            _WORKER.update(saved)
            _restore_rng_states(rng_states)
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


__getattr__ = renamed_attributes(__name__, {"load_player": "make_player"}, globals())
