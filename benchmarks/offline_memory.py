"""Offline training on a dataset several times larger than a memory cap: the process's own memory stays under the cap.

A synthetic dataset in the project's on-disk format (:mod:`sb3_vlog.mahjong.synthetic`: random
records, written through the same writer as real data) of ``--dataset-gb`` GiB is written in a
child process (so its writing does not count in this process's peak), then this process trains a
model on it through :class:`~sb3_vlog.offline.trainer.OfflineTrainer` for ``--steps`` gradient
steps (sampled, augmented minibatches) with a validation evaluation (loss and accuracy) every
``--eval-freq`` steps, reading ``RssAnon`` from ``/proc/self/status`` after every step.

Two figures: the peak anonymous RSS (what the process allocated: torch, the model, the
minibatches; a dataset read into memory would be here), which must stay under ``--rss-cap-gb``,
and the peak total RSS (``VmHWM``), which also counts the dataset's pages the kernel has mapped in
(page cache, shared, dropped under memory pressure, growing with what has been read). The last
line is ``offline training memory: dataset X GiB ... peak anonymous RSS Y GiB ... cap Z GiB: within``
(exit status 1 when over the cap). The dataset is deleted afterwards unless ``--keep``.

Linux only (``/proc/self/status``). Usage::

    python benchmarks/offline_memory.py                                  # 3 GiB dataset, 1 GiB cap
    python benchmarks/offline_memory.py --dataset-gb 4 --rss-cap-gb 1 --hidden-size 1024 --batch-size 1024
    python benchmarks/offline_memory.py --dataset runs/big --steps 50     # an existing dataset
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import torch as th

from sb3_vlog.commands.parsing import CommandParser, add_threads
from sb3_vlog.common.process_memory import process_memory
from sb3_vlog.mahjong.builder import pool_context
from sb3_vlog.mahjong.dataset import MahjongDataset
from sb3_vlog.mahjong.synthetic import RECORD_BYTES, generate_synthetic_dataset
from sb3_vlog.offline.models import make_offline_model
from sb3_vlog.offline.trainer import OfflineTrainer

GIB = float(1 << 30)


def build_parser() -> argparse.ArgumentParser:
    """The benchmark's options."""
    parser = CommandParser(prog="python benchmarks/offline_memory.py", description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, default=None, help="train on this dataset instead of a synthetic one")
    parser.add_argument("--dataset-gb", type=float, default=3.0, help="size of the synthetic dataset on disk, GiB")
    parser.add_argument("--rss-cap-gb", type=float, default=1.0, help="the bound on the peak anonymous RSS, GiB")
    parser.add_argument("--dir", type=Path, default=None, help="where to write the synthetic dataset (default: a temp dir)")
    parser.add_argument("--keep", action="store_true", help="keep the synthetic dataset")
    parser.add_argument("--algo", default="baseline", help="the offline method")
    parser.add_argument("--objective", choices=("cql", "bc"), default="bc")
    parser.add_argument("--hidden-size", type=int, default=256)
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--steps", type=int, default=200, help="gradient steps")
    parser.add_argument("--eval-freq", type=int, default=100, help="gradient steps between validation evaluations")
    parser.add_argument("--eval-records", type=int, default=8192, help="validation records per evaluation")
    parser.add_argument("--device", default="cpu", help="torch device")
    parser.add_argument("--seed", type=int, default=0)
    add_threads(parser, what="the training")
    return parser


def write_dataset(path: Path, records: int, seed: int) -> float:
    """Write the synthetic dataset in a child process; returns its seconds."""
    start = time.perf_counter()
    child = pool_context().Process(
        target=generate_synthetic_dataset, args=(path, records), kwargs={"records_per_game": 8192, "seed": seed}
    )
    child.start()
    child.join()
    if child.exitcode != 0:
        raise SystemExit(f"writing the synthetic dataset failed (exit code {child.exitcode})")
    return time.perf_counter() - start


def train(args: argparse.Namespace, path: Path) -> dict[str, float]:
    """Train on the dataset; the memory figures in bytes and the seconds."""
    before = process_memory()
    dataset = MahjongDataset(path, device=args.device, reward_scale=1e-3, seed=args.seed)
    hyperparams = {"batch_size": args.batch_size, "policy_kwargs": {"hidden_size": args.hidden_size}}
    model = make_offline_model(
        args.algo, dataset.observation_space, dataset.action_space, hyperparams, seed=args.seed, device=args.device
    )
    trainer = OfflineTrainer(
        model,
        dataset,
        args.objective,
        eval_freq=args.eval_freq,
        eval_max_records=args.eval_records,
        eval_batch_size=min(4096, args.eval_records),
        progress_bar=False,
        log_interval=max(1, args.steps),
    )
    model_ready = process_memory()["RssAnon"]
    peak = model_ready
    start = time.perf_counter()
    for step in range(args.steps):
        trainer.gradient_step(1.0 - step / args.steps)
        if args.eval_freq and (step + 1) % args.eval_freq == 0:
            trainer.evaluate(max_records=args.eval_records)
        peak = max(peak, process_memory()["RssAnon"])
    seconds = time.perf_counter() - start
    after = process_memory()
    return {
        "records": float(len(dataset)),
        "anon_before": float(before["RssAnon"]),
        "anon_model": float(model_ready),
        "anon_peak": float(peak),
        "hwm": float(after["VmHWM"]),
        "file": float(after["RssFile"]),
        "seconds": seconds,
    }


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; the last line is the memory bound. :return: exit status (1: over the cap)"""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not Path("/proc/self/status").is_file():
        parser.error("this benchmark reads /proc/self/status (Linux)")
    if args.steps < 1 or args.dataset_gb <= 0 or args.rss_cap_gb <= 0:
        parser.error("--steps, --dataset-gb and --rss-cap-gb must be positive")
    th.set_num_threads(args.threads)
    tmp = None
    path = args.dataset
    try:
        if path is None:
            tmp = Path(tempfile.mkdtemp(prefix="offline_memory_", dir=args.dir))
            path = tmp / "dataset"
            records = int(args.dataset_gb * GIB) // RECORD_BYTES
            print(f"writing a synthetic dataset of {records:,} records ({records * RECORD_BYTES / GIB:.2f} GiB) to {path}")
            print(f"  written in {write_dataset(path, records, args.seed):.0f} s")
        data_bytes = sum(f.stat().st_size for f in Path(path).glob("*.npy"))
        m = train(args, Path(path))
    finally:
        if tmp is not None and not args.keep:
            shutil.rmtree(tmp, ignore_errors=True)
    print(
        f"{args.algo} {args.objective}, hidden {args.hidden_size}, batch {args.batch_size}, {args.steps} gradient steps in "
        f"{m['seconds']:.0f} s (evaluation every {args.eval_freq} on {args.eval_records} records), device {args.device}; "
        f"anonymous RSS before the dataset {m['anon_before'] / GIB:.2f} GiB, with the model {m['anon_model'] / GIB:.2f} GiB; "
        f"mapped-file pages resident at the end (the dataset's and the libraries') {m['file'] / GIB:.2f} GiB"
    )
    within = m["anon_peak"] <= args.rss_cap_gb * GIB
    print(
        f"offline training memory: dataset {data_bytes / GIB:.2f} GiB ({int(m['records']):,} records), "
        f"peak anonymous RSS {m['anon_peak'] / GIB:.2f} GiB, peak total RSS {m['hwm'] / GIB:.2f} GiB "
        f"(mapped dataset pages included), cap {args.rss_cap_gb:.2f} GiB: {'within' if within else 'OVER'} "
        f"(dataset / cap = {data_bytes / (args.rss_cap_gb * GIB):.1f})"
    )
    return 0 if within else 1


if __name__ == "__main__":
    sys.exit(main())
