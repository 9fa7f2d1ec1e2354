"""Maze comparison (the paper's Fig. 2 at a small budget): K seeds x methods x T env steps.

Prints the final success rate of each method side by side (mean ± SEM over seeds) and writes the
learning curves and the latent PCA as PNG files.

    python benchmarks/maze.py --seeds 2 --steps 100000 --algos vlog baseline --out runs/maze

Not part of the test suite (the paper trains 4M steps x 8 seeds).
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np
import torch as th

from sb3_vlog.experiments import method_names, run_experiment
from sb3_vlog.experiments.algos import parse_assignments
from sb3_vlog.experiments.plotting import find_runs, plot_learning_curves, plot_maze_pca


def training_goal_reaches(run_dir: Path, max_episode_steps: int) -> tuple[int, int]:
    """(training episodes that reached the goal, training episodes) from the run's monitor.csv."""
    with open(run_dir / "monitor.csv") as f:
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    return sum(int(row["l"]) < max_episode_steps for row in rows), len(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=2, help="number of seeds per method (0..K-1)")
    parser.add_argument("--steps", type=int, default=100_000, help="env steps per run")
    parser.add_argument("--algos", nargs="+", default=["vlog", "baseline"], help=f"methods among {method_names()}")
    parser.add_argument("--learning-starts", type=int, default=None, help="default: min(50,000, steps / 10)")
    parser.add_argument("--max-episode-steps", type=int, default=5000, help="maze truncation (5000 as the paper)")
    parser.add_argument("--eval-episodes", type=int, default=5)
    parser.add_argument("--hp", nargs="*", default=[], metavar="KEY=VALUE", help="more hyperparameter overrides")
    parser.add_argument("--out", default="runs/maze", help="where runs and plots are written")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    args = parser.parse_args()

    th.set_num_threads(args.threads)
    learning_starts = args.learning_starts if args.learning_starts is not None else min(50_000, args.steps // 10)
    hyperparams = {"learning_starts": learning_starts, **parse_assignments(args.hp)}
    out = Path(args.out)
    finals: dict[str, list[float]] = {algo: [] for algo in args.algos}
    reaches: dict[str, list[tuple[int, int]]] = {algo: [] for algo in args.algos}
    started = time.perf_counter()
    for seed in range(args.seeds):
        for algo in args.algos:
            result = run_experiment(
                "sb3_vlog/Maze-v0",
                algo,
                seed=seed,
                steps=args.steps,
                out_dir=out / algo / f"seed_{seed}",
                hyperparams=hyperparams,
                env_kwargs={"max_episode_steps": args.max_episode_steps},
                n_eval_episodes=args.eval_episodes,
                progress_bar=True,
            )
            finals[algo].append(result.success_rates[-1])
            reaches[algo].append(training_goal_reaches(out / algo / f"seed_{seed}", args.max_episode_steps))
            goal, episodes = reaches[algo][-1]
            print(
                f"{algo:>16} seed {seed}: final success {result.success_rates[-1]:.2f}, "
                f"training episodes that reached the goal {goal}/{episodes} ({result.wall_time_s:.0f} s)"
            )

    print(f"\nmaze, {args.seeds} seeds x {args.steps} steps (learning_starts {learning_starts}), final success rate:")
    print("  ".join(f"{algo:>16}" for algo in args.algos))
    cells = []
    for algo in args.algos:
        values = np.array(finals[algo])
        sem = values.std(ddof=1) / np.sqrt(len(values)) if len(values) > 1 else 0.0
        cells.append(f"{values.mean():>9.2f} ± {sem:.2f}")
    print("  ".join(f"{c:>16}" for c in cells))
    print("training episodes that reached the goal (all seeds):")
    print("  ".join(f"{f'{sum(g for g, _ in reaches[a])}/{sum(n for _, n in reaches[a])}':>16}" for a in args.algos))
    runs = find_runs([out])
    for path in [*plot_learning_curves(runs, out, metric="success"), *plot_maze_pca(runs, out)]:
        print(f"wrote {path}")
    print(f"total {time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
