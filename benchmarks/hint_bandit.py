"""The main job: VLOG against its comparisons where oracle guiding shows within minutes, the oracle-hint bandit.

Each episode is one decision in one of 64 noisy contexts; the oracle (training only) is the
one-hot of the right action. From rewards alone a learner must try about half of the 8 actions
in every context; VLOG's posterior learns "the hinted action is right" once, and the KL term
teaches the prior to predict the hint from the context at every visit. VLOG-no-oracle (the same
network, its posterior fed the executor) and the Baseline (a deterministic latent) show what the
oracle adds; the Oracle method, which also acts on the hint, is the ceiling.

Runs every method on each seed of ``--seeds`` as ``--jobs`` parallel processes (``--threads`` torch threads each),
prints a table (mean ± SEM over seeds) and writes the success curves as a PNG.

    python benchmarks/hint_bandit.py                 # 8 seeds x 4 methods x 1,500 steps, 2 processes
    python benchmarks/hint_bandit.py --seeds 0-2 --steps 1000

None of the paper's own tasks (maze, noisy MinAtar, Mahjong) shows VLOG's effect in 15 minutes on
a 2-core CPU: on the maze VLOG needs about 320,000 env steps and the Baseline about 660,000 before
they reach the goal reliably (see docs/results.md for the runs at the paper's budget).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from sb3_vlog.commands.parsing import CommandParser, add_jobs, add_seeds, add_threads
from sb3_vlog.experiments.parallel import RunRequest, run_many
from sb3_vlog.experiments.plotting import find_runs, plot_learning_curves
from sb3_vlog.registry import get_method

ENV_ID = "sb3_vlog/OracleHintBandit-v0"
SETTINGS = {
    "learning_starts": 200,
    "train_freq": 1,
    "learning_rate": 1e-3,
    "batch_size": 64,
    "target_update_interval": 1_000,
    "policy_kwargs": {"hidden_size": 64},
}
"""A small network that learns from every step (the paper's maze/MinAtar settings are for millions of steps)."""

ON_POLICY_SETTINGS = {
    "n_steps": 256,
    "batch_size": 64,
    "learning_rate": 1e-3,
}
"""For the methods without a replay buffer (AsymmetricPPO): rollouts of 256 steps, 10 epochs each (SB3's default)."""


def settings_of(algo: str) -> dict:
    """The benchmark's hyperparameters of ``algo``: the replay settings, or the on-policy ones."""
    return dict(SETTINGS) if get_method(algo).replay_buffer else dict(ON_POLICY_SETTINGS)


def mean_sem(values: list[float]) -> tuple[float, float]:
    arr = np.asarray(values, dtype=float)
    return float(arr.mean()), float(arr.std(ddof=1) / np.sqrt(len(arr))) if len(arr) > 1 else 0.0


def build_parser() -> argparse.ArgumentParser:
    """The benchmark's options (the same names and meanings as ``sb3-vlog train``'s)."""
    parser = CommandParser(
        prog="python benchmarks/hint_bandit.py", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_seeds(parser, list(range(8)), what="the seeds of every method")
    parser.add_argument("--steps", type=int, default=1_500, help="env steps per run")
    parser.add_argument("--algos", nargs="+", default=["vlog", "vlog-no-oracle", "baseline", "oracle"], help="methods")
    parser.add_argument("--eval-episodes", type=int, default=200, help="greedy and epsilon-greedy episodes per evaluation")
    parser.add_argument("--out", default="runs/hint_bandit", metavar="DIR", help="directory of the runs and the figure")
    add_jobs(parser, 2, what="parallel runs, one process each (one per core)")
    add_threads(parser, what="each run")
    return parser


def main() -> None:
    args = build_parser().parse_args()

    out = Path(args.out)
    started = time.perf_counter()
    requests = []
    for algo in args.algos:
        for seed in args.seeds:
            run_dir = out / algo / f"seed_{seed}"
            if run_dir.exists():
                import shutil

                shutil.rmtree(run_dir)  # the main job always starts afresh
            requests.append(
                RunRequest(
                    ENV_ID,
                    algo,
                    seed,
                    args.steps,
                    str(run_dir),
                    hyperparams=settings_of(algo),
                    eval_freq=max(1, args.steps // 10),
                    n_eval_episodes=args.eval_episodes,
                    checkpoint_freq=0,
                )
            )
    outcomes = run_many(requests, jobs=args.jobs, threads=args.threads)
    failed = [o for o in outcomes if o.result is None]
    for outcome in failed:
        print(f"{outcome.request.label}: not finished ({outcome.error})")
    results = [o.result for o in outcomes if o.result is not None]

    print(
        f"\noracle-hint bandit, {len(args.seeds)} seeds x {args.steps:,} steps; success rate of {args.eval_episodes} "
        "greedy episodes (the right action in a fresh context), mean ± SEM over seeds:"
    )
    print(f"{'method':<16}{'final':>14}{'mean over training':>22}{'epsilon-greedy final':>24}{'acts on the oracle':>21}")
    finals: dict[str, float] = {}
    for algo in args.algos:
        runs = [r for r in results if r.algo == algo]
        if not runs:
            continue
        final = mean_sem([r.success_rates[-1] for r in runs])
        auc = mean_sem([float(np.mean(r.success_rates)) for r in runs])
        eps = mean_sem([r.eps_success_rates[-1] for r in runs])
        finals[algo] = final[0]
        cheats = "yes (ceiling)" if algo == "oracle" else "no"
        print(
            f"{algo:<16}{f'{final[0]:.2f} ± {final[1]:.2f}':>14}{f'{auc[0]:.2f} ± {auc[1]:.2f}':>22}"
            f"{f'{eps[0]:.2f} ± {eps[1]:.2f}':>24}{cheats:>21}"
        )
    if "vlog" in finals:
        others = {a: v for a, v in finals.items() if a not in ("vlog", "oracle")}
        if others:
            best = max(others, key=others.__getitem__)
            print(
                f"VLOG - best method that acts without the oracle ({best}): {finals['vlog'] - others[best]:+.2f} final success"
            )
    for path in plot_learning_curves(find_runs([out]), out, metric="success"):
        print(f"wrote {path}")
    print(f"total {time.perf_counter() - started:.0f} s")
    if failed:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
