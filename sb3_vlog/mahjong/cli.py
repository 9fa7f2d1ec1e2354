"""The ``sb3-vlog mahjong`` command group.

Sub-commands: ``build-dataset`` (Tenhou logs -> dataset) and ``arena`` (matches between players).
More sub-commands (training, accuracy) are added through :data:`SUBCOMMANDS`: each entry is a
function that receives the group's sub-parser collection and adds one sub-command, setting
``func`` with ``set_defaults``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any


def _add_build_dataset(sub: Any) -> None:
    p = sub.add_parser(
        "build-dataset",
        help="replay Tenhou logs into an offline dataset",
        description="Replay every Tenhou log under LOG_DIR (mjlog XML, plain or gzip, any file name) with pymahjong "
        "and write a bit-packed, memory-mapped dataset to OUT, with metadata.json and report.txt listing every "
        "skipped file and why.",
    )
    p.add_argument("log_dir", metavar="LOG_DIR", help="directory of Tenhou logs (searched recursively), or one log file")
    p.add_argument("out", metavar="OUT", help="dataset directory to create")
    p.add_argument("--workers", type=int, default=None, help="replaying processes (default: all cores)")
    p.add_argument("--validation-fraction", type=float, default=0.1, help="share of games in the validation split")
    p.add_argument("--overwrite", action="store_true", help="replace an existing dataset at OUT")
    p.set_defaults(func=_run_build_dataset)


def _run_build_dataset(args: argparse.Namespace) -> int:
    from sb3_vlog.mahjong.builder import build_dataset
    from sb3_vlog.mahjong.dataset import format_report

    try:
        metadata = build_dataset(
            args.log_dir,
            args.out,
            workers=args.workers,
            validation_fraction=args.validation_fraction,
            overwrite=args.overwrite,
        )
    except (FileNotFoundError, FileExistsError, ValueError) as err:
        print(f"sb3-vlog mahjong build-dataset: {err}", file=sys.stderr)
        return 2
    print(format_report(metadata), end="")
    print(f"written to {Path(args.out).resolve()} (report: report.txt, metadata: metadata.json)")
    return 0


def _add_arena(sub: Any) -> None:
    p = sub.add_parser(
        "arena",
        help="play matches between 2 or 4 players on pymahjong's MahjongEnv",
        description="Two players A B: the paper's Table 1 protocol (A twice against B twice, seats rotating, A's two "
        "payoffs summed, a match is won when an A ranks first). Four players A B C D: Table 2 (payoff, match win rate, "
        "hand win rate, deal-in rate of each). A player is 'random' or a saved model, loaded by --loader.",
    )
    p.add_argument("players", nargs="+", metavar="PLAYER", help="2 or 4 players: 'random' or a saved model")
    p.add_argument("--matches", type=int, required=True, help="number of matches (8 hands each)")
    p.add_argument("--hands", type=int, default=8, help="hands per match (default 8, as in the paper)")
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    p.add_argument("--seed", type=int, default=0, help="seed of the deals and the players")
    p.add_argument(
        "--loader",
        default=None,
        help="MODULE:FUNCTION that loads a saved model given its path (default: sb3_vlog's loader when available)",
    )
    p.add_argument("--csv", default=None, help="write the summary to this CSV file (per-match rows go next to it)")
    p.set_defaults(func=_run_arena)


def _run_arena(args: argparse.Namespace) -> int:
    from sb3_vlog.mahjong.arena import format_summary, run_arena, write_csv

    if len(args.players) not in (2, 4):
        print(f"sb3-vlog mahjong arena: give 2 or 4 players, got {len(args.players)}.", file=sys.stderr)
        return 2
    started = time.time()
    try:
        result = run_arena(
            args.players,
            n_matches=args.matches,
            hands_per_match=args.hands,
            workers=args.workers,
            seed=args.seed,
            loader=args.loader,
        )
    except (FileNotFoundError, ValueError) as err:
        print(f"sb3-vlog mahjong arena: {err}", file=sys.stderr)
        return 2
    print(format_summary(result))
    print(f"{args.matches} matches in {time.time() - started:.1f} s")
    if args.csv:
        paths = write_csv(result, args.csv)
        print("written: " + ", ".join(str(p) for p in paths))
    return 0


SUBCOMMANDS: list[Callable[[Any], None]] = [_add_build_dataset, _add_arena]
"""Functions that each add one ``sb3-vlog mahjong`` sub-command; append yours to add more."""


def register(subparsers: Any) -> None:
    """Add the ``mahjong`` command group to the ``sb3-vlog`` parser."""
    parser = subparsers.add_parser("mahjong", help="offline Mahjong: datasets from Tenhou logs, matches")
    sub = parser.add_subparsers(dest="mahjong_command", metavar="SUBCOMMAND")
    sub.required = True
    for add in SUBCOMMANDS:
        add(sub)
