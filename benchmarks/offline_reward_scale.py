"""Offline Mahjong: how the reward scale sets the balance of CQL's two terms, and what it does to accuracy.

CQL's loss is ``mean 0.5 * (Q[a] - y)^2 + alpha * mean(logsumexp_a' Q[a'] - Q[a])``: the TD term is
in units of Q squared, the conservative term in units of Q. Rewards are a hand's point change
(hundreds to tens of thousands of points), so the scale of the rewards decides which term
dominates, with ``alpha`` fixed at the paper's 1. For each ``--scales`` value and each seed this
trains a fresh model for ``--steps`` gradient steps on the same minibatches and prints, averaged
over the last ``--window`` steps, the TD term, the CQL term and their ratio, then the held-out
(validation split) top-1 accuracy. The last line is
``cql_term/q_loss: X at scale A, Y at scale B``.

Usage (a dataset from ``sb3-vlog mahjong build-dataset``)::

    python benchmarks/offline_reward_scale.py --dataset runs/ds --steps 300 --seeds 0 1
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import numpy as np
import torch as th

from sb3_vlog.commands.parsing import CommandParser, add_seeds, add_threads
from sb3_vlog.mahjong.dataset import MahjongDataset
from sb3_vlog.offline.accuracy import evaluate_accuracy
from sb3_vlog.offline.models import make_offline_model
from sb3_vlog.offline.trainer import OfflineTrainer


def train_one(args: argparse.Namespace, scale: float, seed: int) -> dict[str, float]:
    """One model trained at reward scale ``scale``: its mean TD and CQL terms over the last steps, and accuracy."""
    dataset = MahjongDataset(args.dataset, device="cpu", reward_scale=scale, seed=seed)
    hyperparams = {"policy_kwargs": {"hidden_size": args.hidden_size}, "batch_size": args.batch_size}
    hyperparams["learning_rate"] = args.learning_rate
    model = make_offline_model(
        args.algo, dataset.observation_space, dataset.action_space, hyperparams, seed=seed, device="cpu"
    )
    trainer = OfflineTrainer(model, dataset, "cql", augment=True, log_interval=10**9, progress_bar=False)
    trainer.dataset.rng = np.random.default_rng(seed)  # the same minibatches at every scale
    q_loss, cql = [], []
    for step in range(args.steps):
        logs = trainer.gradient_step(1.0 - step / args.steps)
        if step >= args.steps - args.window:
            q_loss.append(float(logs["q_loss"]))
            cql.append(float(logs["cql_term"]))
    accuracy = evaluate_accuracy(model, dataset, "validation").accuracy
    return {"q_loss": statistics.mean(q_loss), "cql_term": statistics.mean(cql), "accuracy": accuracy}


def build_parser() -> argparse.ArgumentParser:
    """The benchmark's options (the same names and meanings as the ``sb3-vlog`` commands')."""
    parser = CommandParser(
        prog="python benchmarks/offline_reward_scale.py",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--dataset", type=Path, required=True, help="a Mahjong dataset directory")
    parser.add_argument("--scales", type=float, nargs="+", default=[1e-3, 1.0], help="reward scales to compare")
    add_seeds(parser, [0, 1], what="the seeds of every scale")
    parser.add_argument("--algo", default="vlog", help="the offline method")
    parser.add_argument("--steps", type=int, default=300, help="gradient steps per model")
    parser.add_argument("--window", type=int, default=50, help="last steps averaged for the loss terms")
    parser.add_argument("--hidden-size", type=int, default=256, help="hidden size (the paper: 1024)")
    parser.add_argument("--batch-size", type=int, default=256, help="batch size (the paper: 1024)")
    parser.add_argument("--learning-rate", type=float, default=5e-4, help="Adam's learning rate (the paper: 1e-4)")
    add_threads(parser, what="the benchmark")
    return parser


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The options of ``argv``, checked."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.steps < 1 or not 1 <= args.window <= args.steps:
        parser.error(f"--steps must be >= 1 and --window in [1, --steps], got {args.steps} and {args.window}")
    if any(not (s > 0 and np.isfinite(s)) for s in args.scales):
        parser.error(f"--scales must be finite and > 0, got {args.scales}")
    return args


def main(argv: list[str] | None = None) -> dict[float, list[dict[str, float]]]:
    """
    Run the comparison and print one row per scale and seed; the last line gives the ratios.

    :param argv: command-line arguments (default: ``sys.argv``)
    :return: per scale, the figures of each seed
    """
    args = parse_args(argv)
    th.set_num_threads(args.threads)
    print(
        f"offline {args.algo} cql, hidden {args.hidden_size}, batch {args.batch_size}, lr {args.learning_rate}, "
        f"{args.steps} gradient steps, terms averaged over the last {args.window}"
    )
    print(f"{'scale':>8} {'seed':>4} {'q_loss (TD)':>12} {'cql_term':>10} {'cql/TD':>10} {'accuracy':>9}")
    results: dict[float, list[dict[str, float]]] = {}
    for scale in args.scales:
        results[scale] = []
        for seed in args.seeds:
            r = train_one(args, scale, seed)
            results[scale].append(r)
            ratio = r["cql_term"] / r["q_loss"]
            print(f"{scale:>8g} {seed:>4} {r['q_loss']:>12.4g} {r['cql_term']:>10.4g} {ratio:>10.3g} {r['accuracy']:>9.4f}")
    means = {s: statistics.mean(r["accuracy"] for r in rs) for s, rs in results.items()}
    print("mean held-out accuracy: " + ", ".join(f"{means[s]:.4f} at scale {s:g}" for s in args.scales))
    ratios = {s: statistics.mean(r["cql_term"] / r["q_loss"] for r in rs) for s, rs in results.items()}
    print("cql_term/q_loss: " + ", ".join(f"{ratios[s]:.3g} at scale {s:g}" for s in args.scales))
    return results


if __name__ == "__main__":
    main()
