"""The ``sb3-vlog mahjong`` command group.

Sub-commands: ``build-dataset`` (Tenhou logs -> dataset), ``verify-dataset``, ``export-minari``
(the dataset in Minari's format), ``arena`` (matches between players), ``train`` (offline CQL / BC
training, :mod:`sb3_vlog.offline`), ``table1`` / ``table2`` (the paper's match protocols over model
seeds), ``accuracy`` (held-out agreement with the recorded actions),
``accuracy-table`` (that agreement per decision type over runs, mean ± SEM over seeds) and
``curves`` (the runs' validation curves).
The data side (:mod:`sb3_vlog.mahjong`) knows nothing of the trainer: this module joins the two,
e.g. it hands the arena :func:`sb3_vlog.offline.load_arena_player` as its model loader.

More sub-commands are added through :data:`SUBCOMMANDS`: each entry is a function that receives
the group's sub-parser collection and adds one sub-command (:func:`~sb3_vlog.commands.parsing.add_command`,
then :func:`~sb3_vlog.commands.parsing.set_command` or ``set_defaults(func=...)``); ``sb3-vlog``
runs it with the one-line error style (exit status 2, see :mod:`sb3_vlog.commands.errors`).
"""

from __future__ import annotations

import argparse
import functools
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from sb3_vlog.commands.errors import run_command
from sb3_vlog.commands.parsing import (
    add_command,
    add_device,
    add_jobs,
    add_progress,
    add_seed,
    add_threads,
    add_verbose,
    method_name,
    runs_to_resume,
    set_command,
    set_threads,
)

EXIT_NOTES = "Exit status: 0 on success; 2 when it fails (one line on stderr names the problem)."


def command(name: str, func: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    """
    ``func`` run with the one-line error style of ``sb3-vlog mahjong NAME`` (exit status 2).

    ``sb3-vlog`` already runs every command so; this wrapper is for calling ``func`` directly.
    """

    @functools.wraps(func)
    def run(args: argparse.Namespace) -> int:
        return run_command(f"sb3-vlog mahjong {name}", func, args)

    return run


def _add_trust_module(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--trust-module",
        action="append",
        default=[],
        metavar="NAME",
        help="a module outside sb3_vlog whose classes a model file may name (imported when it does); by default only "
        "sb3_vlog's, SB3's, gymnasium's spaces and torch's layers. This command reads the file's pickled entries "
        "without running code from it (see sb3_vlog.common.safe_load for what is and is not covered).",
    )


def _add_build_dataset(sub: Any) -> None:
    p = add_command(
        sub,
        "build-dataset",
        help="replay Tenhou logs into an offline dataset",
        description="Replay every Tenhou log under LOG_DIR (mjlog XML, plain or gzip, any file name) with pymahjong "
        "and write a bit-packed, memory-mapped dataset to OUT, with metadata.json (counts, checksums) and report.txt "
        "listing every skipped entry and why. The dataset is built beside OUT and moved in only when complete: a "
        "failed or killed build leaves an existing dataset as it was.",
        examples=[
            "sb3-vlog mahjong build-dataset logs/ data/tenhou --jobs 2",
            "sb3-vlog mahjong build-dataset logs/2019 data/tenhou --validation-fraction 0.05 --overwrite",
        ],
        notes=EXIT_NOTES,
    )
    p.add_argument("log_dir", metavar="LOG_DIR", help="directory of Tenhou logs (searched recursively), or one log file")
    p.add_argument("out", metavar="OUT", help="dataset directory to create")
    add_jobs(p, None, what="replaying processes")
    p.add_argument(
        "--validation-fraction", type=float, default=0.1, metavar="F", help="share of games in the validation split"
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing dataset at OUT (only its files; others stay)")
    p.add_argument(
        "--max-log-mb",
        type=float,
        default=64.0,
        metavar="MIB",
        help="skip logs larger than this many MiB, on disk or decompressed (a game log is ~0.1 MiB)",
    )
    set_command(p, _run_build_dataset)


def _run_build_dataset(args: argparse.Namespace) -> int:
    from sb3_vlog.mahjong import build_dataset
    from sb3_vlog.mahjong.dataset import format_report

    if not args.max_log_mb > 0:
        raise ValueError(f"--max-log-mb must be > 0, got {args.max_log_mb}.")
    metadata = build_dataset(
        args.log_dir,
        args.out,
        workers=args.jobs,
        validation_fraction=args.validation_fraction,
        overwrite=args.overwrite,
        max_log_bytes=max(1, int(args.max_log_mb * (1 << 20))),
    )
    print(format_report(metadata), end="")
    print(f"written to {Path(args.out).resolve()} (report: report.txt, metadata: metadata.json)")
    return 0


def _add_arena(sub: Any) -> None:
    p = add_command(
        sub,
        "arena",
        help="play matches between 2 or 4 players on pymahjong's MahjongEnv",
        description="Two players A B: the paper's Table 1 protocol (A twice against B twice, seats rotating, A's two "
        "payoffs summed, a match is won when an A ranks first). Four players A B C D: Table 2 (payoff, match win rate, "
        "hand win rate, deal-in rate of each). A player is 'random' or a saved model, loaded by --loader (by default "
        "any saved sb3_vlog model, played greedily over the legal actions).",
        examples=[
            "sb3-vlog mahjong arena runs/vlog/model.zip runs/baseline/model.zip --matches 1000",
            "sb3-vlog mahjong arena vlog.zip baseline.zip oracle.zip random --matches 200 --csv table2.csv",
            "sb3-vlog mahjong arena mine.zip random --matches 10 --loader my_package.players:load",
        ],
        notes=EXIT_NOTES,
    )
    p.add_argument("players", nargs="+", metavar="PLAYER", help="2 or 4 players: 'random' or a saved model")
    p.add_argument("--matches", type=int, required=True, metavar="N", help="number of matches (8 hands each)")
    p.add_argument("--hands", type=int, default=8, metavar="N", help="hands per match (8 in the paper)")
    add_jobs(p, None, what="processes playing matches")
    add_seed(p, 0, help="seed of the deals and the players")
    p.add_argument(
        "--loader",
        default=None,
        metavar="MODULE:FUNCTION",
        help="function that loads a saved model given its path (default: sb3_vlog.offline.load_arena_player, any saved "
        "sb3_vlog model)",
    )
    p.add_argument(
        "--csv", default=None, metavar="FILE", help="write the summary to this CSV file (per-match rows go next to it)"
    )
    p.add_argument(
        "--duplicate",
        action="store_true",
        help="play every deal in every seating (--matches a multiple of 6 for 2 players, 24 for 4) and, for 2 players, "
        "test the per-deal difference (paired t-test and Wilcoxon signed-rank test)",
    )
    _add_trust_module(p)
    set_command(p, _run_arena)


def _arena_loader(args: argparse.Namespace) -> Any:
    """``--loader``, else the trainer's loader (the arena itself knows nothing of sb3_vlog.offline)."""
    if args.loader is not None:
        return args.loader
    from sb3_vlog.offline import load_arena_player

    return functools.partial(load_arena_player, trusted_modules=tuple(args.trust_module))


def _add_arena_options(p: argparse.ArgumentParser) -> None:
    """The options of the Table 1 and Table 2 protocols: deals, hands, processes, seed, loader, output."""
    p.add_argument(
        "--deals",
        type=int,
        required=True,
        metavar="N",
        help="deals per pairing (Table 1) or table (Table 2), each played in every seating (6 or 24 matches)",
    )
    p.add_argument("--hands", type=int, default=8, metavar="N", help="hands per match (8 in the paper)")
    add_jobs(p, None, what="processes playing matches")
    add_seed(p, 0, help="seed of the deals (the same deals for every pairing or table) and the players")
    p.add_argument(
        "--loader",
        default=None,
        metavar="MODULE:FUNCTION",
        help="function that loads a saved model given its path (default: sb3_vlog.offline.load_arena_player)",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="directory for the Markdown table and the CSV files")
    add_progress(p, True, what="the matches")
    _add_trust_module(p)


def _add_table1(sub: Any) -> None:
    p = add_command(
        sub,
        "table1",
        help="the paper's Table 1 over model seeds: a method (2 seats) against the Baseline (2 seats)",
        description="Every tested model plays every reference model (--pairing all) or the one of the same index "
        "(matched), two copies against two, in the 6 seatings of each of --deals deals (the same deals for every "
        "pairing). Prints and writes the tested method's payoff (points per hand, its two seats summed) and match "
        "win rate (one of its copies ranks first; 50 percent = equal strength) as mean ± SEM over the tested seeds and "
        "over all matches, the per-seed figures, a one-sample t-test over seeds, and the paired t-test and "
        "Wilcoxon signed-rank test of the per-deal differences tested - reference (two-sided).",
        examples=[
            "sb3-vlog mahjong table1 --tested runs/vlog-cql-s*/best_model.zip "
            "--reference runs/baseline-cql-s*/best_model.zip --tested-name 'VLOG CQL' --reference-name 'Baseline CQL' "
            "--deals 500 --jobs 16 --out results/table1-cql",
            "sb3-vlog mahjong table1 --tested random --reference random --deals 2 --hands 1 --out /tmp/t1",
        ],
        notes=EXIT_NOTES,
    )
    p.add_argument("--tested", nargs="+", required=True, metavar="MODEL", help="the tested method's models, one per seed")
    p.add_argument("--reference", nargs="+", required=True, metavar="MODEL", help="the reference (Baseline) models")
    p.add_argument("--tested-name", default="tested", metavar="NAME", help="the tested method's name in the table")
    p.add_argument("--reference-name", default="reference", metavar="NAME", help="the reference method's name")
    p.add_argument(
        "--pairing",
        choices=["all", "matched"],
        default="all",
        help="all: every tested model with every reference model; matched: tested i with reference i",
    )
    _add_arena_options(p)
    set_command(p, _run_table1)


def _run_table1(args: argparse.Namespace) -> int:
    from sb3_vlog.mahjong.arena_protocol import format_table1, run_table1, write_table1

    started = time.time()
    result = run_table1(
        args.tested,
        args.reference,
        n_deals=args.deals,
        hands_per_match=args.hands,
        pairing=args.pairing,
        seed=args.seed,
        workers=args.jobs,
        loader=_arena_loader(args),
        tested_name=args.tested_name,
        reference_name=args.reference_name,
        progress=args.progress,
    )
    print(format_table1(result), end="")
    matches = sum(len(r.matches) for _, _, r in result.pairings)
    print(f"{matches} matches in {time.time() - started:.1f} s")
    print("written: " + ", ".join(str(path) for path in write_table1(result, args.out)))
    return 0


def _add_table2(sub: Any) -> None:
    p = add_command(
        sub,
        "table2",
        help="the paper's Table 2 over model seeds: four methods at one table",
        description="Table k seats seed k of each of the four methods (--method NAME MODEL... four times, the same "
        "number of models each) and plays each of --deals deals in the 24 seatings (the same deals at every table). "
        "Prints and writes per method the payoff, match win rate, hand win rate, deal-in rate, the share of matches "
        "finished 1st/2nd/3rd/4th and the mean rank (mean ± SEM over the tables, and SEM over the matches), and per "
        "pair of methods the paired t-test and Wilcoxon signed-rank test of their payoff difference by deal.",
        examples=[
            "sb3-vlog mahjong table2 --method VLOG runs/vlog-cql-s*/best_model.zip --method Oracle "
            "runs/oracle-cql-s*/best_model.zip --method Suphx runs/suphx-cql-s*/best_model.zip --method OPD "
            "runs/opd-cql-s*/best_model.zip --deals 200 --jobs 16 --out results/table2-cql",
        ],
        notes=EXIT_NOTES,
    )
    p.add_argument(
        "--method",
        nargs="+",
        action="append",
        required=True,
        metavar="NAME MODEL",
        help="a method's name then its models, one per seed; give it four times",
    )
    _add_arena_options(p)
    set_command(p, _run_table2)


def _run_table2(args: argparse.Namespace) -> int:
    from sb3_vlog.mahjong.arena_protocol import format_table2, run_table2, write_table2

    methods = []
    for entry in args.method:
        if len(entry) < 2:
            raise ValueError(f"--method takes a name and at least one model, got {' '.join(entry)!r}.")
        methods.append((entry[0], entry[1:]))
    started = time.time()
    result = run_table2(
        methods,
        n_deals=args.deals,
        hands_per_match=args.hands,
        seed=args.seed,
        workers=args.jobs,
        loader=_arena_loader(args),
        progress=args.progress,
    )
    print(format_table2(result), end="")
    print(f"{sum(len(t.matches) for t in result.tables)} matches in {time.time() - started:.1f} s")
    print("written: " + ", ".join(str(path) for path in write_table2(result, args.out)))
    return 0


def _run_arena(args: argparse.Namespace) -> int:
    from sb3_vlog.mahjong import run_arena
    from sb3_vlog.mahjong.arena import format_summary, write_csv

    if len(args.players) not in (2, 4):
        raise ValueError(f"give 2 or 4 players, got {len(args.players)}.")
    loader = _arena_loader(args)
    started = time.time()
    result = run_arena(
        args.players,
        n_matches=args.matches,
        hands_per_match=args.hands,
        workers=args.jobs,
        seed=args.seed,
        loader=loader,
        duplicate=args.duplicate,
    )
    print(format_summary(result))
    print(f"{args.matches} matches in {time.time() - started:.1f} s")
    if args.csv:
        paths = write_csv(result, args.csv)
        print("written: " + ", ".join(str(p) for p in paths))
    return 0


def _add_train(sub: Any) -> None:
    from sb3_vlog.offline import OFFLINE_HYPERPARAMS
    from sb3_vlog.offline.run import DEFAULT_REWARD_SCALE

    p = add_command(
        sub,
        "train",
        help="train a method offline from a dataset (CQL or behaviour cloning)",
        description="Train a method from an offline dataset with the CQL term (Q-learning + cql_alpha * "
        "(logsumexp Q - Q[a])) or by behaviour cloning (cross-entropy + KL / number of actions for VLOG). "
        "The paper's defaults "
        f"({', '.join(f'{k}={v}' for k, v in OFFLINE_HYPERPARAMS.items())}, MahjongCNN, hidden 1024) are overridden "
        "with --hp. Writes config.json, tb/ (TensorBoard and progress.csv), checkpoints/, model.zip and result.json "
        "(held-out accuracy) into --out; an existing run there is refused unless --overwrite. A run started with "
        "--checkpoint-freq continues after an interruption with --resume DIR (its own settings, the same minibatches "
        "as in one go). A NaN/inf loss, KL or beta stops the run with an error (exit status 2).",
        examples=[
            "sb3-vlog mahjong train --dataset data/tenhou --algo vlog --objective cql --steps 2000000 --out runs/vlog-cql",
            "sb3-vlog mahjong train --dataset data/tenhou --algo baseline --objective bc --steps 100000 --out runs/bc "
            "--hp batch_size=256",
            "sb3-vlog mahjong train --dataset data/tenhou --algo opd --objective cql --steps 2000000 --out runs/opd "
            "--teacher runs/oracle-cql/model.zip",
            "sb3-vlog mahjong train --dataset data/tenhou --algo vlog --objective bc --steps 20000 --eval-freq 1000 "
            "--checkpoint-freq 1000 --out runs/vlog-bc",
            "sb3-vlog mahjong train --resume runs/vlog-bc      # after an interruption: on from its last checkpoint",
        ],
        notes=EXIT_NOTES,
    )
    names = offline_method_names()
    p.add_argument(
        "--dataset",
        default=None,
        metavar="DIR",
        help="dataset directory (sb3-vlog mahjong build-dataset); with --resume only when it has moved since the run began",
    )
    p.add_argument(
        "--algo",
        default=None,
        metavar="ALGO",
        type=method_name(offline_method_names, what="offline method"),
        help=f"the method, one of: {', '.join(names)} (needed unless --resume)",
    )
    p.add_argument(
        "--objective", default=None, choices=["cql", "bc"], help="cql (all methods) or bc (not opd) (needed unless --resume)"
    )
    p.add_argument("--steps", type=int, default=None, help="gradient steps (the paper: 2,000,000) (needed unless --resume)")
    p.add_argument(
        "--out", default=None, metavar="DIR", help="run directory (refused when it holds a run, unless --overwrite)"
    )
    p.add_argument(
        "--resume",
        nargs="+",
        default=None,
        metavar="DIR",
        help="continue interrupted runs (started with --checkpoint-freq) from their last checkpoint, one after another, "
        "each with its own settings: run directories, or a parent of several",
    )
    _add_trust_module(p)
    p.add_argument("--overwrite", action="store_true", help="replace the run in --out (only its files)")
    p.add_argument("--verify", action="store_true", help="check the dataset's checksums before training")
    p.add_argument("--teacher", default=None, metavar="PATH", help="a trained OracleDQN model .zip (opd only)")
    p.add_argument(
        "--hp",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="overrides, e.g. batch_size=256 learning_rate=3e-4 target_update_interval=100 "
        "policy_kwargs.hidden_size=256; objective settings cql_alpha=1.0 cql_logsumexp_over=all (or legal) "
        "bc_logits_over=legal (or all)",
    )
    add_seed(p, 0, help="seed of the model's initialisation, the sampling and the augmentation")
    add_device(p)
    p.add_argument(
        "--reward-scale", type=float, default=DEFAULT_REWARD_SCALE, metavar="F", help="factor on the rewards in points"
    )
    p.add_argument("--no-augment", action="store_true", help="train without the tile-symmetry augmentation")
    p.add_argument("--log-interval", type=int, default=100, metavar="STEPS", help="gradient steps between log lines")
    p.add_argument(
        "--eval-freq",
        type=int,
        default=0,
        metavar="STEPS",
        help="gradient steps between validation evaluations (the validation loss, i.e. the training objective on the "
        "validation records without augmentation, and the accuracy per decision type), written to evaluations.csv and "
        "evaluations.png; the last step is evaluated too. 0: only the final accuracy report (no curve, no best model)",
    )
    p.add_argument(
        "--eval-records",
        type=int,
        default=4096,
        metavar="N",
        help="the first N validation records are used by the periodic evaluations; 0: all of them (then every "
        "evaluation, the best model's included, is on the same records as the final report)",
    )
    p.add_argument("--eval-batch-size", type=int, default=4096, metavar="N", help="records per forward pass of an evaluation")
    p.add_argument(
        "--best-metric",
        choices=["accuracy", "loss", "none"],
        default="accuracy",
        help="keep the model of the best periodic evaluation as best_model.zip, by validation accuracy (higher is "
        "better; the same measure for every method and objective) or validation loss (lower is better; under CQL it "
        "moves with the target network and, for VLOG, with beta); none: keep no best model",
    )
    p.add_argument(
        "--early-stop-patience",
        type=int,
        default=0,
        metavar="N",
        help="stop after N periodic evaluations in a row without an improvement of --best-metric; 0: never stop early",
    )
    p.add_argument(
        "--early-stop-min-delta",
        type=float,
        default=0.0,
        metavar="D",
        help="the improvement of --best-metric (accuracy as a fraction, or loss) that resets the patience",
    )
    p.add_argument(
        "--checkpoint-freq", type=int, default=0, metavar="STEPS", help="gradient steps between checkpoints; 0: none"
    )
    add_threads(p, what="the training")
    add_progress(p, True)
    add_verbose(p)
    # what a --resume compares the given flags with (a flag left at its default changes nothing)
    p.set_defaults(train_flag_defaults={attr: p.get_default(attr) for attr in RESUME_FLAGS})
    set_command(p, _run_train)


RESUME_FLAGS: dict[str, tuple[str, str, Callable[[Any], Any]]] = {
    "algo": ("--algo", "algo", lambda v: v),
    "objective": ("--objective", "objective", lambda v: v),
    "steps": ("--steps", "steps", lambda v: v),
    "teacher": ("--teacher", "teacher", lambda v: v),
    "seed": ("--seed", "seed", lambda v: v),
    "reward_scale": ("--reward-scale", "reward_scale", lambda v: v),
    "no_augment": ("--no-augment", "augment", lambda v: not v),
    "log_interval": ("--log-interval", "log_interval", lambda v: v),
    "eval_freq": ("--eval-freq", "eval_freq", lambda v: v),
    "eval_records": ("--eval-records", "eval_max_records", lambda v: None if v == 0 else v),
    "eval_batch_size": ("--eval-batch-size", "eval_batch_size", lambda v: v),
    "best_metric": ("--best-metric", "best_metric", lambda v: None if v == "none" else v),
    "early_stop_patience": ("--early-stop-patience", "early_stop_patience", lambda v: v),
    "early_stop_min_delta": ("--early-stop-min-delta", "early_stop_min_delta", lambda v: v),
    "checkpoint_freq": ("--checkpoint-freq", "checkpoint_freq", lambda v: v),
}
"""The ``mahjong train`` flags that set a run (attribute: flag, ``config.json`` entry, flag value -> entry)."""


def _resume_train(args: argparse.Namespace, parser_defaults: dict[str, Any]) -> int:
    """``mahjong train --resume``: every run checked before any starts, then each continued in turn."""
    import json

    from sb3_vlog.offline.checkpoint import load_offline_checkpoint_state
    from sb3_vlog.offline.run import resume_offline

    if args.overwrite or args.out is not None or args.hp:
        raise ValueError(
            "--resume continues runs with their own settings: leave out --overwrite, --out and --hp (start a new run "
            "with another --out to change them)."
        )
    dirs = runs_to_resume(args.resume)
    trusted = tuple(args.trust_module)
    for d in dirs:
        config = json.loads((d / "config.json").read_text())
        diffs = [
            f"{flag}: the run has {config.get(key)!r}, given {to_config(getattr(args, attr))!r}"
            for attr, (flag, key, to_config) in RESUME_FLAGS.items()
            if getattr(args, attr) != parser_defaults.get(attr) and to_config(getattr(args, attr)) != config.get(key)
        ]
        if diffs:
            raise ValueError(
                f"--resume {d}: a resume continues the run with its own settings, and these flags would change them: "
                f"{'; '.join(diffs)}. Leave them out, or start a new run with another --out."
            )
        load_offline_checkpoint_state(d, trusted)  # no checkpoint, or a damaged one, is named before any run starts
    set_threads(args.threads)
    for d in dirs:
        print(f"resuming {d}")
        result = resume_offline(
            d,
            dataset=args.dataset,
            device=args.device,
            progress_bar=args.progress,
            verbose=args.verbose,
            verify=args.verify,
            trusted_modules=trusted,
        )
        _print_train_result(str(Path(d).name), result, d)
    return 0


def _run_train(args: argparse.Namespace) -> int:
    from sb3_vlog.common.settings import parse_assignments
    from sb3_vlog.offline import run_offline

    if args.resume is not None:
        return _resume_train(args, args.train_flag_defaults)
    missing = [
        flag
        for flag, value in (
            ("--dataset", args.dataset),
            ("--algo", args.algo),
            ("--objective", args.objective),
            ("--steps", args.steps),
            ("--out", args.out),
        )
        if value is None
    ]
    if missing:
        raise ValueError(
            f"{', '.join(missing)} {'is' if len(missing) == 1 else 'are'} required (or --resume DIR to "
            "continue an interrupted run)."
        )
    if args.trust_module:
        raise ValueError("--trust-module is for --resume (the modules a checkpoint may name): a new run reads none.")
    set_threads(args.threads)
    result = run_offline(
        args.dataset,
        args.algo,
        args.objective,
        steps=args.steps,
        out_dir=args.out,
        hyperparams=parse_assignments(args.hp),
        teacher=args.teacher,
        seed=args.seed,
        device=args.device,
        reward_scale=args.reward_scale,
        augment=not args.no_augment,
        log_interval=args.log_interval,
        eval_freq=args.eval_freq,
        eval_max_records=None if args.eval_records == 0 else args.eval_records,
        eval_batch_size=args.eval_batch_size,
        best_metric=None if args.best_metric == "none" else args.best_metric,
        early_stop_patience=args.early_stop_patience,
        early_stop_min_delta=args.early_stop_min_delta,
        checkpoint_freq=args.checkpoint_freq,
        progress_bar=args.progress,
        verbose=args.verbose,
        overwrite=args.overwrite,
        verify=args.verify,
    )
    _print_train_result(f"{args.algo} {args.objective}", result, Path(args.out))
    return 0


def _print_train_result(name: str, result: Any, out: Path) -> None:
    from sb3_vlog.offline import AccuracyReport, format_accuracy

    stats = ", ".join(f"{k} {v:.4g}" for k, v in result.final_stats.items())
    print(f"{name}: {result.steps} gradient steps in {result.wall_time_s:.0f} s; last {stats}")
    if result.stopped_early:
        print(f"stopped early after {result.steps} of {result.requested_steps} gradient steps (--early-stop-patience)")
    if result.accuracy is not None:
        print("held-out (validation) top-1 agreement of the final model with the recorded actions:")
        print(format_accuracy(AccuracyReport.from_dict(result.accuracy)))
    if result.best is not None:
        best = result.best
        print(
            f"best model by validation {best['metric']}: {best['value']:.6g} at gradient step {best['step']} "
            f"({best['records']} records)" + (f", {best['path']}" if best["path"] else "")
        )
        if best["accuracy"] is not None and best["step"] != result.steps:
            print(format_accuracy(AccuracyReport.from_dict(best["accuracy"])))
    print(f"written to {out.resolve()} (model.zip, tb/, result.json, evaluations.csv)")


def _add_accuracy(sub: Any) -> None:
    p = add_command(
        sub,
        "accuracy",
        help="top-1 agreement of a model with the recorded actions, per decision type",
        description="Greedy action over the legal actions (model.predict with the action mask, deterministic) on "
        "every record of a split (default: validation, held out by game), compared with the action taken in the "
        "log; overall and per decision type, beside the expected agreement of a random legal action. The model "
        "sees the executor observation only (the Oracle method also gets the oracle, which it acts on).",
        examples=[
            "sb3-vlog mahjong accuracy runs/vlog-cql/model.zip --dataset data/tenhou",
            "sb3-vlog mahjong accuracy runs/bc/model.zip --dataset data/tenhou --max-records 100000 --json acc.json",
        ],
        notes=EXIT_NOTES,
    )
    p.add_argument("model", metavar="MODEL", help="a saved sb3_vlog model (.zip)")
    p.add_argument("--dataset", required=True, metavar="DIR", help="dataset directory")
    p.add_argument(
        "--split", default="validation", choices=["validation", "train"], help="the split to evaluate (validation: held out)"
    )
    p.add_argument("--batch-size", type=int, default=4096, metavar="N", help="records per predict call")
    p.add_argument("--max-records", type=int, default=None, metavar="N", help="evaluate only the first N records of the split")
    add_device(p)
    p.add_argument("--json", default=None, metavar="FILE", help="also write the report to this JSON file")
    add_progress(p, True, what="the evaluation")
    p.add_argument("--verify", action="store_true", help="check the dataset's checksums first")
    _add_trust_module(p)
    set_command(p, _run_accuracy)


def _run_accuracy(args: argparse.Namespace) -> int:
    import json

    from sb3_vlog.common.guards import check_finite_parameters
    from sb3_vlog.mahjong import MahjongDataset
    from sb3_vlog.offline import evaluate_accuracy, format_accuracy, load_model

    dataset = MahjongDataset(args.dataset, device="cpu", verify=args.verify)
    if dataset.n_records(args.split) == 0:
        raise ValueError(f"the {args.split!r} split of {args.dataset} has no records.")
    model = load_model(args.model, device=args.device, trusted_modules=args.trust_module, safe=True)
    check_finite_parameters(model.policy, args.model)  # a diverged model's argmax is action 0 everywhere
    report = evaluate_accuracy(
        model, dataset, args.split, batch_size=args.batch_size, max_records=args.max_records, progress=args.progress
    )
    print(f"{args.model} ({type(model).__name__}) on {args.dataset}, {args.split} split: {report.records} records")
    print(format_accuracy(report))
    if args.json:
        Path(args.json).write_text(json.dumps(report.to_dict(), indent=2))
        print(f"written: {args.json}")
    return 0


def _add_accuracy_table(sub: Any) -> None:
    p = add_command(
        sub,
        "accuracy-table",
        help="held-out accuracy per decision type over runs: mean ± SEM over seeds, beside a random legal action",
        description="Read the held-out accuracy reports of the offline runs at or below RUN_DIR (the result.json "
        "that sb3-vlog mahjong train writes), group them by method and objective, and print per group the top-1 "
        "accuracy overall and per decision type (discard, riichi, chi/pon/kan, ron/tsumo, pass, kyushukyuhai) as the "
        "mean ± SEM over its runs (one per seed), with the expected accuracy of a uniformly random legal action "
        "(mean 1/number of legal actions) and the records of each type. Runs without a report are listed as skipped. "
        "Every run must have been scored on the same validation records.",
        examples=[
            "sb3-vlog mahjong accuracy-table runs/table1 --markdown accuracy.md --csv accuracy.csv",
            "sb3-vlog mahjong accuracy-table runs/vlog-cql-* runs/baseline-cql-* --model best",
        ],
        notes=EXIT_NOTES,
    )
    p.add_argument("runs", nargs="+", metavar="RUN_DIR", help="offline run directories, or folders holding them")
    p.add_argument(
        "--model",
        choices=["final", "best"],
        default="final",
        help="score each run's final model (model.zip) or its best_model.zip (chosen on the same validation records, "
        "so optimistic)",
    )
    p.add_argument("--markdown", default=None, metavar="FILE", help="also write the table as Markdown")
    p.add_argument("--csv", default=None, metavar="FILE", help="also write the table as CSV (fractions, mean and SEM columns)")
    set_command(p, _run_accuracy_table)


def _run_accuracy_table(args: argparse.Namespace) -> int:
    from sb3_vlog.offline.accuracy_table import (
        accuracy_table,
        accuracy_table_markdown,
        find_offline_runs,
        format_accuracy_table,
        write_accuracy_table,
    )

    skipped: list[str] = []
    runs = find_offline_runs(args.runs, skipped)
    table = accuracy_table(runs, model=args.model, skipped=skipped)
    print(f"held-out top-1 accuracy (%) of the {args.model} models, mean ± SEM over n seeds:")
    print(format_accuracy_table(table))
    if table.skipped:
        print(f"skipped {len(table.skipped)} run(s):")
        for line in table.skipped:
            print(f"  {line}")
    if args.markdown:
        Path(args.markdown).write_text(accuracy_table_markdown(table))
        print(f"written: {args.markdown}")
    if args.csv:
        print(f"written: {write_accuracy_table(table, args.csv)}")
    return 0


def _add_curves(sub: Any) -> None:
    from sb3_vlog.offline.curves import CURVE_METRICS

    p = add_command(
        sub,
        "curves",
        help="draw the validation curves of offline runs, mean ± SEM over seeds",
        description="Read evaluations.csv of the offline runs at or below RUN_DIR (written by sb3-vlog mahjong train "
        "with --eval-freq), group them by method and objective, and draw one panel per metric: per group the mean ± "
        "SEM over its runs at each evaluated step (runs stopped early count until they stop); dotted lines mark the "
        "steps of the saved best models.",
        examples=[
            "sb3-vlog mahjong curves runs/table1 --figure curves.png",
            "sb3-vlog mahjong curves runs/table1 --figure types.png --metrics accuracy_riichi accuracy_chi_pon_kan",
        ],
        notes=EXIT_NOTES,
    )
    p.add_argument("runs", nargs="+", metavar="RUN_DIR", help="offline run directories, or folders holding them")
    p.add_argument("--figure", required=True, metavar="PNG", help="the figure to write")
    p.add_argument(
        "--metrics",
        nargs="+",
        default=list(CURVE_METRICS),
        metavar="COLUMN",
        help="columns of evaluations.csv to draw: loss, accuracy, accuracy_<type> (accuracy_discard, accuracy_riichi, "
        "accuracy_chi_pon_kan, accuracy_ron_tsumo, accuracy_pass), loss_<term> (loss_q_loss, loss_cql_term, "
        "loss_bc_loss, loss_kl)",
    )
    set_command(p, _run_curves)


def _run_curves(args: argparse.Namespace) -> int:
    from sb3_vlog.offline.accuracy_table import find_offline_runs
    from sb3_vlog.offline.curves import CURVE_FILE, plot_curves

    skipped: list[str] = []
    groups: dict[str, list[Path]] = {}
    best: dict[str, list[int]] = {}
    for run in find_offline_runs(args.runs, skipped):
        if not (run.path / CURVE_FILE).is_file():
            skipped.append(f"{run.path}: no {CURVE_FILE} (trained without --eval-freq)")
            continue
        groups.setdefault(run.label, []).append(run.path)
        if run.result.get("best"):
            best.setdefault(run.label, []).append(int(run.result["best"]["step"]))
    if not groups:
        raise ValueError(f"no run with {CURVE_FILE} at or below {', '.join(args.runs)} ({len(skipped)} skipped).")
    figure = plot_curves(groups, args.figure, metrics=args.metrics, best_steps=best)
    print(", ".join(f"{label}: {len(paths)} run(s)" for label, paths in groups.items()))
    for line in skipped:
        print(f"skipped {line}")
    print(f"written: {figure}")
    return 0


def _add_verify_dataset(sub: Any) -> None:
    p = add_command(
        sub,
        "verify-dataset",
        help="check a dataset's files against the checksums in its metadata.json",
        description="Read every array of a dataset and compare its size and SHA-256 with metadata.json, and check "
        "the record links; exit status 2 naming the first file that does not match.",
        examples=["sb3-vlog mahjong verify-dataset data/tenhou"],
        notes=EXIT_NOTES,
    )
    p.add_argument("dataset", metavar="DATASET", help="dataset directory")
    set_command(p, _run_verify_dataset)


def _run_verify_dataset(args: argparse.Namespace) -> int:
    from sb3_vlog.mahjong import MahjongDataset

    dataset = MahjongDataset(args.dataset, device="cpu")
    digests = dataset.verify()
    print(f"{args.dataset}: {len(digests)} arrays, {len(dataset)} records: every checksum matches metadata.json")
    return 0


def _add_export_minari(sub: Any) -> None:
    from sb3_vlog.mahjong.minari_export import DEFAULT_DATASET_ID

    p = add_command(
        sub,
        "export-minari",
        help="write a dataset as a Minari dataset (offline-RL format of the Farama Foundation)",
        description="Write DATASET (sb3-vlog mahjong build-dataset) as the Minari dataset OUT/DATASET_ID/data: one "
        "episode per player and hand, Dict observations (executor and oracle), actions, rewards, terminations, the "
        "legal actions in infos['action_mask'], with metadata; then load it back with Minari's own loader. Read it "
        "with MINARI_DATASETS_PATH=OUT and minari.load_dataset(DATASET_ID). Needs pip install 'sb3-vlog[minari]'.",
        examples=[
            "sb3-vlog mahjong export-minari data/tenhou minari_datasets",
            "sb3-vlog mahjong export-minari data/tenhou minari_datasets --data-format hdf5 --overwrite",
        ],
        notes=EXIT_NOTES,
    )
    p.add_argument("dataset", metavar="DATASET", help="dataset directory (sb3-vlog mahjong build-dataset)")
    p.add_argument("out", metavar="OUT", help="Minari datasets root to write into (created)")
    p.add_argument("--dataset-id", default=DEFAULT_DATASET_ID, metavar="ID", help="Minari dataset id")
    p.add_argument("--data-format", default="arrow", choices=["arrow", "hdf5"], help="Minari storage")
    p.add_argument("--author", default="sb3_vlog", help="Minari's author metadata")
    p.add_argument("--author-email", default=None, metavar="EMAIL", help="Minari's author_email metadata (any contact)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing Minari dataset of that id under OUT")
    set_command(p, _run_export_minari)


def _run_export_minari(args: argparse.Namespace) -> int:
    from sb3_vlog.mahjong.minari_export import export_minari, format_export_summary, load_exported

    summary = export_minari(
        args.dataset,
        args.out,
        dataset_id=args.dataset_id,
        data_format=args.data_format,
        author=args.author,
        author_email=args.author_email,
        overwrite=args.overwrite,
    )
    loaded = load_exported(args.out, args.dataset_id)
    if (loaded.total_episodes, loaded.total_steps) != (summary["episodes"], summary["steps"]):
        raise ValueError(
            f"Minari reads {loaded.total_episodes} episodes / {loaded.total_steps} steps back, "
            f"{summary['episodes']} / {summary['steps']} were written."
        )
    print(format_export_summary(summary), end="")
    print(f"validated: minari.load_dataset reads {loaded.total_episodes} episodes, {loaded.total_steps} steps")
    return 0


SUBCOMMANDS: list[Callable[[Any], None]] = [
    _add_build_dataset,
    _add_arena,
    _add_table1,
    _add_table2,
    _add_train,
    _add_accuracy,
    _add_accuracy_table,
    _add_curves,
    _add_verify_dataset,
    _add_export_minari,
]
"""Functions that each add one ``sb3-vlog mahjong`` sub-command; append yours to add more."""


def offline_method_names() -> list[str]:
    """The registered methods that train offline: the value methods (``value_terms``), not on-policy ones."""
    from sb3_vlog.registry import get_method, method_names

    return [name for name in method_names() if callable(getattr(get_method(name).algo_class, "value_terms", None))]


def register(subparsers: Any) -> None:
    """Add the ``mahjong`` command group to the ``sb3-vlog`` parser."""
    parser = add_command(
        subparsers,
        "mahjong",
        help="offline Mahjong: datasets from Tenhou logs, training, accuracy, matches",
        description="Offline Mahjong (the paper's Sec. 5.3): build a dataset from Tenhou logs, check it, export it "
        "to Minari, train a method on it offline (CQL or behaviour cloning), measure a model's agreement with the "
        "recorded actions, and play matches between models. Needs the envs extra (pymahjong). "
        "Run sb3-vlog mahjong SUBCOMMAND --help for each.",
        examples=[
            "sb3-vlog mahjong build-dataset logs/ data/tenhou",
            "sb3-vlog mahjong train --dataset data/tenhou --algo vlog --objective cql --steps 2000000 --out runs/vlog-cql",
            "sb3-vlog mahjong accuracy runs/vlog-cql/model.zip --dataset data/tenhou",
            "sb3-vlog mahjong arena runs/vlog-cql/model.zip random --matches 100",
        ],
    )
    sub = parser.add_subparsers(dest="mahjong_command", metavar="SUBCOMMAND", help="the sub-command to run")
    sub.required = True
    for add in SUBCOMMANDS:
        add(sub)
