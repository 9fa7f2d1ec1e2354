"""Offline Mahjong at the paper's size: gradient steps per second in fp32 and bf16, held-out accuracy, the cost of a match.

For each configuration of the grid ``--algo`` x ``--objective`` x ``--hidden-size`` x
``--batch-size`` (default: VLOG, CQL, the paper's hidden size 1024 and batch 1024), the method is
built once per precision of ``--precisions`` (default fp32 and bf16) with the paper's offline
settings (:func:`~sb3_vlog.offline.models.offline_hyperparams`: the Mahjong CNN, lr 1e-4) and
``precision="fp32"`` or ``"bf16"``, from the same seed. All train in this one process on the same
dataset through :class:`~sb3_vlog.offline.trainer.OfflineTrainer`, so a gradient step includes
sampling the minibatch (with the tile augmentation), the loss, the backward pass, Adam, the beta
step and the target copy. After one untimed warm-up step each, the timed steps are run in
``--rounds`` chunks, the precisions of a configuration taking turns, so that a change of load on
a shared machine hits them alike; the configurations run one after the other. Each line gives
gradient steps per wall-clock second and per CPU-second of this process (less sensitive to other
load on the machine; GPU time is not in it), and each configuration ends with
``bf16/fp32 gradient steps/s ratio: X`` (wall clock), with the per-CPU-second ratio beside it.
A grid of more than one configuration ends with a side-by-side table of all of them.

With ``--accuracy-steps N`` each configuration first trains, for each seed of ``--seeds``, a
fresh model per precision for N gradient steps and prints the held-out (validation split) top-1
accuracy of each, then their mean difference against the spread between seeds.

With ``--arena-matches N`` it then times N matches of ``--arena-hands`` hands (8, the paper's)
on the Table 1 seating, two copies of the first ``--arena-players`` model against two of the
second (default VLOG against the Baseline, fresh untrained fp32 models), for each hidden size, on
the CPU in this process with ``--threads`` threads, as one arena worker plays them: seconds per
match and per hand (the arena runs ``--jobs`` such workers in parallel). Untrained models call,
riichi and win in other proportions than trained ones, so hands may last longer or shorter.

The dataset is ``--dataset DIR`` (built by ``sb3-vlog mahjong build``), or a temporary one built
from the first ``--n-logs`` Tenhou logs of ``--logs DIR``.

Usage::

    python benchmarks/offline_speed.py --logs data/tenhou-logs --n-logs 12               # speed only
    python benchmarks/offline_speed.py --dataset runs/ds --steps 40 --rounds 4
    python benchmarks/offline_speed.py --dataset runs/ds --accuracy-steps 100 --seeds 0 1
    python benchmarks/offline_speed.py --dataset runs/ds --device cuda --algo vlog baseline --objective bc cql \\
        --hidden-size 512 1024 --batch-size 256 1024 --arena-matches 2                  # the issue-30 grid
"""

from __future__ import annotations

import argparse
import gc
import itertools
import shutil
import statistics
import tempfile
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch as th

from sb3_vlog.commands.parsing import CommandParser, add_seeds, add_threads
from sb3_vlog.common.base import GuidedDQNBase
from sb3_vlog.common.precision import PRECISIONS, bf16_support
from sb3_vlog.mahjong.arena import run_arena
from sb3_vlog.mahjong.builder import build_dataset
from sb3_vlog.mahjong.dataset import MahjongDataset
from sb3_vlog.offline.accuracy import evaluate_accuracy
from sb3_vlog.offline.models import make_offline_model, offline_hyperparams
from sb3_vlog.offline.run import DEFAULT_REWARD_SCALE
from sb3_vlog.offline.trainer import OfflineTrainer


class Speed(NamedTuple):
    """Gradient steps per second of wall-clock time, and per second of this process's CPU time."""

    wall: float
    cpu: float


class Config(NamedTuple):
    """One configuration of the grid: the method, the objective, the hidden size and the batch size."""

    algo: str
    objective: str
    hidden_size: int
    batch_size: int


def grid(args: argparse.Namespace) -> list[Config]:
    """Every configuration of ``--algo`` x ``--objective`` x ``--hidden-size`` x ``--batch-size``, in that order."""
    defaults = offline_hyperparams(args.algo[0], {})
    hidden = args.hidden_size or [defaults["policy_kwargs"]["hidden_size"]]
    batch = args.batch_size or [defaults["batch_size"]]
    return [Config(*c) for c in itertools.product(args.algo, args.objective, hidden, batch)]


def make_model(args: argparse.Namespace, dataset: MahjongDataset, algo: str, hyperparams: dict, seed: int) -> GuidedDQNBase:
    """A fresh offline model of ``algo`` with the paper's settings and ``hyperparams``."""
    return make_offline_model(
        algo, dataset.observation_space, dataset.action_space, hyperparams, seed=seed, device=args.device
    )


def make_trainer(
    args: argparse.Namespace, dataset: MahjongDataset, config: Config, precision: str, seed: int
) -> OfflineTrainer:
    """A fresh model of the configuration in ``precision``, and its trainer (nothing written)."""
    hyperparams = {
        "precision": precision,
        "policy_kwargs": {"hidden_size": config.hidden_size},
        "batch_size": config.batch_size,
    }
    model = make_model(args, dataset, config.algo, hyperparams, seed)
    return OfflineTrainer(model, dataset, config.objective, augment=True, log_interval=10**9, progress_bar=False)


class TimedTrainer:
    """
    One precision of the benchmark: its trainer and the clocks of its timed steps.

    :param trainer: the trainer
    :param cuda: synchronise the GPU at both ends of each timed chunk
    """

    def __init__(self, trainer: OfflineTrainer, cuda: bool) -> None:
        self.trainer = trainer
        self.cuda = cuda
        self.wall = 0.0
        self.cpu = 0.0
        self.steps = 0

    def _sync(self) -> None:
        if self.cuda:
            th.cuda.synchronize()

    def advance(self, steps: int) -> None:
        """Run and time ``steps`` more gradient steps."""
        self._sync()
        wall, cpu = time.perf_counter(), time.process_time()
        for _ in range(steps):
            self.trainer.gradient_step()
        self._sync()
        self.wall += time.perf_counter() - wall
        self.cpu += time.process_time() - cpu
        self.steps += steps

    def speed(self) -> Speed:
        """The timed steps divided by the elapsed wall and CPU seconds."""
        assert self.steps > 0, "no gradient step was timed"
        return Speed(self.steps / self.wall, self.steps / self.cpu)


def open_dataset(args: argparse.Namespace, tmp: Path) -> MahjongDataset:
    """``--dataset``, or a dataset built in ``tmp`` from the first ``--n-logs`` logs of ``--logs``."""
    path = args.dataset
    if path is None:
        logs = sorted(p for p in Path(args.logs).iterdir() if p.is_file())[: args.n_logs]
        if not logs:
            raise SystemExit(f"no log file in {args.logs}")
        (tmp / "logs").mkdir()
        for log in logs:
            shutil.copy(log, tmp / "logs" / log.name)
        path = tmp / "dataset"
        build_dataset(tmp / "logs", path, workers=1, validation_fraction=args.validation_fraction, progress=False)
    return MahjongDataset(path, device=args.device, reward_scale=DEFAULT_REWARD_SCALE, seed=args.seed)


def accuracy_comparison(args: argparse.Namespace, dataset: MahjongDataset, config: Config) -> dict[str, list[float]]:
    """For each seed: train each precision for ``--accuracy-steps`` steps; print their held-out accuracies."""
    accuracies: dict[str, list[float]] = {p: [] for p in args.precisions}
    print(f"held-out accuracy after {args.accuracy_steps:,} gradient steps ({dataset.n_records('validation'):,} records):")
    for seed in args.seeds:
        row = []
        for precision in args.precisions:
            trainer = make_trainer(args, dataset, config, precision, seed)
            trainer.dataset.rng = np.random.default_rng(seed)  # the same minibatches for every precision
            for _ in range(args.accuracy_steps):
                trainer.gradient_step()
            accuracy = evaluate_accuracy(trainer.model, dataset, "validation").accuracy
            accuracies[precision].append(accuracy)
            row.append(f"{precision} {accuracy:.4f}")
        print(f"  seed {seed}: " + "   ".join(row))
    if list(accuracies) == list(PRECISIONS):
        differences = [b - f for f, b in zip(accuracies["fp32"], accuracies["bf16"], strict=True)]
        spread = [statistics.pstdev(accuracies[p]) if len(accuracies[p]) > 1 else float("nan") for p in PRECISIONS]
        print(
            f"  mean fp32 {statistics.mean(accuracies['fp32']):.4f}, bf16 {statistics.mean(accuracies['bf16']):.4f}; "
            f"bf16 - fp32 per seed: {', '.join(f'{d:+.4f}' for d in differences)}; "
            f"spread between seeds (std): fp32 {spread[0]:.4f}, bf16 {spread[1]:.4f}"
        )
    return accuracies


def time_config(args: argparse.Namespace, dataset: MahjongDataset, config: Config, bf16: tuple[bool, str]) -> dict[str, Speed]:
    """One configuration: its header, the accuracy comparison, the timed steps of each precision, the ratio line."""
    supported, reason = bf16
    print(
        f"offline {config.algo} {config.objective}, hidden size {config.hidden_size}, batch {config.batch_size}, "
        f"device={args.device}, torch threads={args.threads}, {dataset.n_records('train'):,} training records, "
        f"bf16 units: {'yes' if supported else 'no (' + reason + '; bf16 falls back to fp32)'}"
    )
    if args.accuracy_steps:
        accuracy_comparison(args, dataset, config)
    cuda = args.device.startswith("cuda")
    runs = {p: TimedTrainer(make_trainer(args, dataset, config, p, args.seed), cuda) for p in args.precisions}
    for run in runs.values():
        run.trainer.gradient_step()  # warm-up: first-call costs (allocations, oneDNN kernels)
    for chunk in (len(part) for part in np.array_split(np.arange(args.steps), args.rounds)):
        for run in runs.values():
            run.advance(chunk)
    speeds = {p: run.speed() for p, run in runs.items()}
    for precision, speed in speeds.items():
        ran = runs[precision].trainer.model.run_precision
        label = precision if ran == precision else f"{precision} (ran {ran})"
        print(f"{label:<20} {speed.wall:8.3f} gradient steps/s   ({speed.cpu:.3f} per CPU-second)")
    if set(speeds) == set(PRECISIONS):
        wall = speeds["bf16"].wall / speeds["fp32"].wall
        cpu = speeds["bf16"].cpu / speeds["fp32"].cpu
        print(f"bf16/fp32 gradient steps/s ratio: {wall:.2f} (per CPU-second: {cpu:.2f})")
    del runs
    gc.collect()
    if cuda:
        th.cuda.empty_cache()
    return speeds


def format_grid(args: argparse.Namespace, speeds: dict[Config, dict[str, Speed]]) -> str:
    """The side-by-side table of every configuration: steps/s per precision (per CPU-second) and the ratio."""
    cols = [f"{p + ' steps/s':>22}" for p in args.precisions]
    ratio = set(args.precisions) == set(PRECISIONS)
    lines = [
        f"gradient steps/s, device={args.device}, torch threads={args.threads} (wall clock; per CPU-second in brackets):",
        f"{'algo':<16} {'objective':<9} {'hidden':>6} {'batch':>6} "
        + " ".join(cols)
        + (f" {'bf16/fp32':>9}" if ratio else ""),
    ]
    for config, by_precision in speeds.items():
        cells = [f"{f'{s.wall:.3f} ({s.cpu:.3f})':>22}" for s in (by_precision[p] for p in args.precisions)]
        line = f"{config.algo:<16} {config.objective:<9} {config.hidden_size:>6} {config.batch_size:>6} " + " ".join(cells)
        if ratio:
            line += f" {by_precision['bf16'].wall / by_precision['fp32'].wall:>9.2f}"
        lines.append(line)
    return "\n".join(lines)


def time_arena(args: argparse.Namespace, dataset: MahjongDataset, hidden_size: int) -> float:
    """Seconds per match of ``--arena-matches`` matches, two copies of each ``--arena-players`` model (CPU, fp32)."""
    hyperparams = {"policy_kwargs": {"hidden_size": hidden_size}}
    players = [
        make_offline_model(algo, dataset.observation_space, dataset.action_space, hyperparams, seed=args.seed, device="cpu")
        for algo in args.arena_players
    ]
    start = time.perf_counter()
    run_arena(
        players, n_matches=args.arena_matches, hands_per_match=args.arena_hands, workers=1, seed=args.seed, progress=False
    )
    per_match = (time.perf_counter() - start) / args.arena_matches
    a, b = args.arena_players
    print(
        f"arena: {args.arena_matches} match(es) of {args.arena_hands} hands, {a} x2 vs {b} x2, hidden {hidden_size}, "
        f"untrained, cpu, torch threads={args.threads}, 1 process: {per_match:.2f} s per match "
        f"({per_match / args.arena_hands:.3f} s per hand)"
    )
    return per_match


def build_parser() -> argparse.ArgumentParser:
    """The benchmark's options (the same names and meanings as the ``sb3-vlog`` commands')."""
    parser = CommandParser(prog="python benchmarks/offline_speed.py", description=__doc__.splitlines()[0])
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--dataset", type=Path, help="a Mahjong dataset directory")
    source.add_argument("--logs", type=Path, help="Tenhou logs: a temporary dataset is built from the first --n-logs")
    parser.add_argument("--n-logs", type=int, default=12, help="logs of --logs to build the dataset from")
    parser.add_argument("--validation-fraction", type=float, default=0.25, help="share of games held out (--logs)")
    parser.add_argument("--algo", nargs="+", default=["vlog"], help="the offline methods (vlog, baseline, oracle, ...)")
    parser.add_argument("--objective", nargs="+", choices=("cql", "bc"), default=["cql"], help="the objectives")
    parser.add_argument("--steps", type=int, default=20, help="timed gradient steps per precision and configuration")
    parser.add_argument("--rounds", type=int, default=4, help="chunks of the timed steps, the precisions taking turns")
    parser.add_argument("--hidden-size", type=int, nargs="+", default=None, help="hidden sizes (default: the paper's 1024)")
    parser.add_argument("--batch-size", type=int, nargs="+", default=None, help="batch sizes (default: the paper's 1024)")
    parser.add_argument("--precisions", nargs="+", choices=PRECISIONS, default=list(PRECISIONS), help="precisions to time")
    parser.add_argument("--accuracy-steps", type=int, default=0, help="first compare held-out accuracy after this many steps")
    add_seeds(parser, [0, 1], what="the seeds of the accuracy comparison")
    parser.add_argument("--device", default="cpu", help="torch device: cpu or cuda")
    add_threads(parser, what="the benchmark")
    parser.add_argument("--seed", type=int, default=0, help="seed of the timed models and of the sampling")
    parser.add_argument("--arena-matches", type=int, default=0, help="then time this many matches per hidden size (0: none)")
    parser.add_argument("--arena-hands", type=int, default=8, help="hands per timed match")
    parser.add_argument(
        "--arena-players", nargs=2, default=["vlog", "baseline"], metavar=("A", "B"), help="the methods of the timed matches"
    )
    return parser


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The options of ``argv``, checked."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.steps < 1 or not 1 <= args.rounds <= args.steps:
        parser.error(f"--steps must be >= 1 and --rounds in [1, --steps], got {args.steps} and {args.rounds}")
    if args.n_logs < 1 or args.accuracy_steps < 0 or args.arena_matches < 0 or args.arena_hands < 1:
        parser.error("--n-logs and --arena-hands must be >= 1, --accuracy-steps and --arena-matches >= 0")
    if len(set(args.precisions)) < len(args.precisions):
        parser.error(f"--precisions lists one twice: {args.precisions}")
    if args.device.startswith("cuda") and not th.cuda.is_available():
        parser.error("--device cuda was asked for but torch sees no GPU")
    return args


def main(argv: list[str] | None = None) -> dict[Config, dict[str, Speed]]:
    """
    Run the benchmark and print the figures (see the module doc for the lines).

    :param argv: command-line arguments (default: ``sys.argv``)
    :return: the speed of each precision, per configuration
    """
    args = parse_args(argv)
    th.set_num_threads(args.threads)
    bf16 = bf16_support(args.device)
    speeds: dict[Config, dict[str, Speed]] = {}
    with tempfile.TemporaryDirectory(prefix="offline_speed_") as tmp:
        dataset = open_dataset(args, Path(tmp))
        configs = grid(args)
        for config in configs:
            speeds[config] = time_config(args, dataset, config, bf16)
        if len(configs) > 1:
            print(format_grid(args, speeds))
        for hidden_size in dict.fromkeys(c.hidden_size for c in configs) if args.arena_matches else ():
            time_arena(args, dataset, hidden_size)
    return speeds


if __name__ == "__main__":
    main()
