"""Offline Mahjong at the paper's size: gradient steps per second in fp32 and bf16, and held-out accuracy.

One offline method (``--algo``, default VLOG) is built twice with the paper's offline settings
(:func:`~sb3_vlog.offline.models.offline_hyperparams`: the Mahjong CNN, hidden size 1024, batch
1024, lr 1e-4), once with ``precision="fp32"`` and once with ``precision="bf16"``, from the same
seed. Both train in this one process on the same dataset with the same objective
(``--objective``, default CQL) through :class:`~sb3_vlog.offline.trainer.OfflineTrainer`, so a
gradient step includes sampling the minibatch (with the tile augmentation), the loss, the backward
pass, Adam, the beta step and the target copy. After one untimed warm-up step each, the timed steps
are run in ``--rounds`` chunks, the two taking turns, so that a change of load on a shared machine
hits both alike. Each line gives gradient steps per wall-clock second and per CPU-second of this
process (less sensitive to other load on the machine; GPU time is not in it). The last line is
``bf16/fp32 gradient steps/s ratio: X`` (wall clock), with the per-CPU-second ratio beside it.

With ``--accuracy-steps N`` it first trains, for each seed of ``--seeds``, a fresh fp32 and a fresh
bf16 model for N gradient steps and prints the held-out (validation split) top-1 accuracy of
each, then their mean difference against the spread between seeds.

The dataset is ``--dataset DIR`` (built by ``sb3-vlog mahjong build``), or a temporary one built
from the first ``--n-logs`` Tenhou logs of ``--logs DIR``.

Usage::

    python benchmarks/offline_speed.py --logs data/tenhou-logs --n-logs 12               # speed only
    python benchmarks/offline_speed.py --dataset runs/ds --steps 40 --rounds 4
    python benchmarks/offline_speed.py --dataset runs/ds --accuracy-steps 100 --seeds 0 1
    python benchmarks/offline_speed.py --dataset runs/ds --device cuda
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch as th

from sb3_vlog.commands.parsing import CommandParser, add_seeds, add_threads
from sb3_vlog.common.precision import PRECISIONS, bf16_support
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


def make_trainer(args: argparse.Namespace, dataset: MahjongDataset, precision: str, seed: int) -> OfflineTrainer:
    """A fresh model of ``--algo`` at the paper's size in ``precision``, and its trainer (nothing written)."""
    hyperparams: dict = {"precision": precision}
    if args.hidden_size is not None:
        hyperparams["policy_kwargs"] = {"hidden_size": args.hidden_size}
    if args.batch_size is not None:
        hyperparams["batch_size"] = args.batch_size
    model = make_offline_model(
        args.algo, dataset.observation_space, dataset.action_space, hyperparams, seed=seed, device=args.device
    )
    return OfflineTrainer(model, dataset, args.objective, augment=True, log_interval=10**9, progress_bar=False)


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


def accuracy_comparison(args: argparse.Namespace, dataset: MahjongDataset) -> dict[str, list[float]]:
    """For each seed: train fp32 and bf16 for ``--accuracy-steps`` steps; print their held-out accuracies."""
    accuracies: dict[str, list[float]] = {p: [] for p in PRECISIONS}
    print(f"held-out accuracy after {args.accuracy_steps:,} gradient steps ({dataset.n_records('validation'):,} records):")
    for seed in args.seeds:
        row = []
        for precision in PRECISIONS:
            trainer = make_trainer(args, dataset, precision, seed)
            trainer.dataset.rng = np.random.default_rng(seed)  # the same minibatches for both precisions
            for _ in range(args.accuracy_steps):
                trainer.gradient_step()
            accuracy = evaluate_accuracy(trainer.model, dataset, "validation").accuracy
            accuracies[precision].append(accuracy)
            row.append(f"{precision} {accuracy:.4f}")
        print(f"  seed {seed}: " + "   ".join(row))
    differences = [b - f for f, b in zip(accuracies["fp32"], accuracies["bf16"], strict=True)]
    spread = [statistics.pstdev(accuracies[p]) if len(accuracies[p]) > 1 else float("nan") for p in PRECISIONS]
    print(
        f"  mean fp32 {statistics.mean(accuracies['fp32']):.4f}, bf16 {statistics.mean(accuracies['bf16']):.4f}; "
        f"bf16 - fp32 per seed: {', '.join(f'{d:+.4f}' for d in differences)}; "
        f"spread between seeds (std): fp32 {spread[0]:.4f}, bf16 {spread[1]:.4f}"
    )
    return accuracies


def build_parser() -> argparse.ArgumentParser:
    """The benchmark's options (the same names and meanings as the ``sb3-vlog`` commands')."""
    parser = CommandParser(prog="python benchmarks/offline_speed.py", description=__doc__.splitlines()[0])
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--dataset", type=Path, help="a Mahjong dataset directory")
    source.add_argument("--logs", type=Path, help="Tenhou logs: a temporary dataset is built from the first --n-logs")
    parser.add_argument("--n-logs", type=int, default=12, help="logs of --logs to build the dataset from")
    parser.add_argument("--validation-fraction", type=float, default=0.25, help="share of games held out (--logs)")
    parser.add_argument("--algo", default="vlog", help="the offline method (vlog, baseline, oracle, ...)")
    parser.add_argument("--objective", choices=("cql", "bc"), default="cql")
    parser.add_argument("--steps", type=int, default=20, help="timed gradient steps per precision")
    parser.add_argument("--rounds", type=int, default=4, help="chunks of the timed steps, the precisions taking turns")
    parser.add_argument("--hidden-size", type=int, default=None, help="override the paper's hidden size 1024")
    parser.add_argument("--batch-size", type=int, default=None, help="override the paper's batch size 1024")
    parser.add_argument("--accuracy-steps", type=int, default=0, help="first compare held-out accuracy after this many steps")
    add_seeds(parser, [0, 1], what="the seeds of the accuracy comparison")
    parser.add_argument("--device", default="cpu", help="torch device: cpu or cuda")
    add_threads(parser, what="the benchmark")
    parser.add_argument("--seed", type=int, default=0, help="seed of the timed models and of the sampling")
    return parser


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The options of ``argv``, checked."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.steps < 1 or not 1 <= args.rounds <= args.steps:
        parser.error(f"--steps must be >= 1 and --rounds in [1, --steps], got {args.steps} and {args.rounds}")
    if args.n_logs < 1 or args.accuracy_steps < 0:
        parser.error("--n-logs must be >= 1 and --accuracy-steps >= 0")
    if args.device.startswith("cuda") and not th.cuda.is_available():
        parser.error("--device cuda was asked for but torch sees no GPU")
    return args


def main(argv: list[str] | None = None) -> dict[str, Speed]:
    """
    Run the benchmark and print the figures; the last line is ``bf16/fp32 gradient steps/s ratio: X``.

    :param argv: command-line arguments (default: ``sys.argv``)
    :return: the speed of each precision
    """
    args = parse_args(argv)
    th.set_num_threads(args.threads)
    supported, reason = bf16_support(args.device)
    with tempfile.TemporaryDirectory(prefix="offline_speed_") as tmp:
        dataset = open_dataset(args, Path(tmp))
        params = offline_hyperparams(args.algo, {})
        hidden = args.hidden_size or params["policy_kwargs"]["hidden_size"]
        batch = args.batch_size or params["batch_size"]
        print(
            f"offline {args.algo} {args.objective}, hidden size {hidden}, batch {batch}, device={args.device}, "
            f"torch threads={args.threads}, {dataset.n_records('train'):,} training records, "
            f"bf16 units: {'yes' if supported else 'no (' + reason + '; bf16 falls back to fp32)'}"
        )
        if args.accuracy_steps:
            accuracy_comparison(args, dataset)
        cuda = args.device.startswith("cuda")
        runs = {p: TimedTrainer(make_trainer(args, dataset, p, args.seed), cuda) for p in PRECISIONS}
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
    wall = speeds["bf16"].wall / speeds["fp32"].wall
    cpu = speeds["bf16"].cpu / speeds["fp32"].cpu
    print(f"bf16/fp32 gradient steps/s ratio: {wall:.2f} (per CPU-second: {cpu:.2f})")
    return speeds


if __name__ == "__main__":
    main()
