"""The paper's maze (Fig. 2): methods x seeds x T env steps, as parallel processes, and their report.

Runs every (method, seed) with the paper's settings (replay of the whole run, epsilon 0.1, the
paper's evaluation: 10 greedy and 10 epsilon-greedy episodes every max(T/200, 5000) steps) as
``--jobs`` processes of one torch thread each, then prints one table (mean ± SEM over seeds) and
writes the learning curves and the latent PCA (Fig. 2C, with the four wall-separated cells of
Fig. 2D marked) as PNG files. Every run writes as it goes, so ``--report`` summarises runs that
are still going or were cut short (up to the step they reached), and ``--resume`` continues them.

    python benchmarks/maze.py --seeds 0 1 --steps 4000000 --algos vlog baseline vlog-no-oracle --jobs 2
    python benchmarks/maze.py --report --out runs/maze4m        # the table and figures of those runs
    python benchmarks/maze.py --resume --out runs/maze4m --jobs 2
    python benchmarks/maze.py --seeds 0-7 --seed-batch 4 --jobs 2 --algos vlog baseline --out runs/maze8   # 4 seeds a process

VLOG runs act on a sample of the prior, also in greedy evaluation, as the paper's authors do
(``policy_kwargs.deterministic_latent="sample"``); ``--hp`` adds or overrides settings. A method
without a replay buffer (``asym-ppo``) keeps SB3's PPO settings with the maze's discount
(:data:`ON_POLICY_SETTINGS`); it checkpoints and resumes like the others (without a replay buffer).

    python benchmarks/maze.py --algos asym-ppo --seeds 0 1 --checkpoint-freq 100000 --out runs/maze4m
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from sb3_vlog.commands.parsing import CommandParser, add_jobs, add_seeds, add_threads, positive_int
from sb3_vlog.common.settings import parse_assignments
from sb3_vlog.experiments.checkpoint import has_checkpoint
from sb3_vlog.experiments.parallel import RunRequest, run_many
from sb3_vlog.experiments.plotting import find_runs, plot_learning_curves, plot_maze_pca, plot_train_stats
from sb3_vlog.registry import get_method

MAZE_ID = "sb3_vlog/Maze-v0"

ON_POLICY_SETTINGS = {"gamma": 0.995}
"""The on-policy methods' settings: SB3's PPO defaults (rollouts of 2,048 steps, 10 epochs of
minibatches of 64, lr 3e-4) with the paper's maze discount, that of the DQN methods."""


def episode_lengths(run_dir: Path) -> list[int]:
    """The lengths of a run's training episodes, from its monitor.csv."""
    with open(run_dir / "monitor.csv") as f:
        return [int(row["l"]) for row in csv.DictReader(line for line in f if not line.startswith("#"))]


def training_episodes(run_dir: Path, max_episode_steps: int) -> tuple[int, int, int]:
    """(training episodes that reached the goal, training episodes, env steps) from a run's monitor.csv."""
    lengths = episode_lengths(run_dir)
    return sum(n < max_episode_steps for n in lengths), len(lengths), sum(lengths)


def goal_rate_by_window(run_dir: Path, max_episode_steps: int, window: int) -> list[tuple[int, int]]:
    """(training episodes that reached the goal, episodes) that ended in each ``window`` of env steps."""
    counts: dict[int, list[int]] = {}
    done = 0
    for length in episode_lengths(run_dir):
        done += length
        slot = counts.setdefault((done - 1) // window, [0, 0])
        slot[0] += length < max_episode_steps
        slot[1] += 1
    return [tuple(counts.get(i, [0, 0])) for i in range(max(counts) + 1)] if counts else []  # type: ignore[misc]


def mean_sem(values: list[float]) -> str:
    """``mean ± SEM`` over seeds (SEM 0 for one seed)."""
    arr = np.asarray(values, dtype=float)
    sem = arr.std(ddof=1) / np.sqrt(len(arr)) if len(arr) > 1 else 0.0
    return f"{arr.mean():.2f} ± {sem:.2f}"


def first_solved(timesteps: np.ndarray, rates: np.ndarray, level: float = 0.9) -> str:
    """The first evaluation step whose success rate reaches ``level`` (``-`` if none)."""
    hits = np.flatnonzero(rates >= level)
    return f"{int(timesteps[hits[0]]):,}" if hits.size else "-"


def relapses(rates: np.ndarray, level: float = 0.9) -> str:
    """After the first evaluation whose success rate reaches ``level``: how many of the later ones fall
    below it, as ``below/later`` (``-`` if none reached it). A policy that solved the maze and lost it."""
    hits = np.flatnonzero(rates >= level)
    if not hits.size:
        return "-"
    later = rates[hits[0] + 1 :]
    return f"{int((later < level).sum())}/{later.size}"


def print_per_seed(by_algo: dict[str, list], width: int, cell: Callable[[np.ndarray, np.ndarray], str]) -> None:
    """
    One line per method: ``cell(timesteps, success rates)`` of each seed, as
    ``greedy (epsilon-greedy) [deterministic greedy]``; the last is shown only where it is another
    policy than the greedy one (VLOG sampling its latent when greedy: the prior mean's greedy policy).
    """
    for algo, algo_runs in sorted(by_algo.items()):
        cells = []
        for run in sorted(algo_runs, key=lambda r: r.seed):
            greedy = cell(run.timesteps, run.success_rates) if run.success_rates is not None else "-"
            eps = cell(run.timesteps, run.eps_success_rates) if run.eps_success_rates is not None else "-"
            text = f"seed {run.seed}: {greedy} ({eps})"
            if run.greedy_samples_latent:
                rates = run.deterministic_success_rates
                text += f" [{cell(run.timesteps, rates) if rates is not None else 'not evaluated'}]"
            cells.append(text)
        print(f"  {algo:<{width}}" + "; ".join(cells))


def report(out: Path, max_episode_steps: int, label_by: str = "algo") -> None:
    """Print the table of every maze run below ``out`` and write the figures there (groups: see ``find_runs``)."""
    runs = [r for r in find_runs([out], label_by=label_by) if r.env_id == MAZE_ID]
    by_algo: dict[str, list] = {}
    for run in runs:
        by_algo.setdefault(run.name, []).append(run)
    w = max(16, *(len(name) + 2 for name in by_algo))
    print(f"\nmaze runs below {out} (success rate of 10 greedy / 10 epsilon-greedy evaluation episodes):")
    header = (
        f"{'method':<{w}}{'seeds':>6}{'env steps reached':>20}{'final greedy':>15}{'final eps-greedy':>18}"
        f"{'mean greedy':>14}{'goal reached in training':>27}{'wall h/run':>12}"
    )
    print(header)
    for algo, algo_runs in sorted(by_algo.items()):
        finals = [float(r.success_rates[-1]) for r in algo_runs if r.success_rates is not None]
        eps = [float(r.eps_success_rates[-1]) for r in algo_runs if r.eps_success_rates is not None]
        means = [float(np.mean(r.success_rates)) for r in algo_runs if r.success_rates is not None]
        reached, episodes, steps, walls = 0, 0, [], []
        for run in algo_runs:
            goal, n, s = training_episodes(run.run_dir, max_episode_steps)
            reached, episodes = reached + goal, episodes + n
            steps.append(s)
            result = run.run_dir / "result.json"
            if result.is_file():
                walls.append(json.loads(result.read_text())["wall_time_s"] / 3600)
        wall = f"{np.mean(walls):.2f}" if walls else "running"
        print(
            f"{algo:<{w}}{len(algo_runs):>6}{f'{min(steps):,}-{max(steps):,}':>20}{mean_sem(finals):>15}"
            f"{mean_sem(eps):>18}{mean_sem(means):>14}{f'{reached}/{episodes}':>27}{wall:>12}"
        )
    print(
        "(greedy: a VLOG run sampling its latent acts on a prior sample also when greedy, the authors' protocol; "
        "[...]: its deterministic greedy policy, the prior mean, for comparison with another method's greedy argmax)"
    )
    print("per seed: first evaluation with greedy success >= 0.9 (epsilon-greedy) [prior-mean greedy]:")
    print_per_seed(by_algo, w, first_solved)
    print("per seed: after that, greedy (epsilon-greedy) [prior-mean greedy] evaluations below 0.9 / evaluations:")
    print_per_seed(by_algo, w, lambda _, rates: relapses(rates))
    window = 100_000
    print(f"training episodes that reached the goal per {window:,} env steps (reached/ended):")
    for run in sorted(runs, key=lambda r: (r.name, r.seed)):
        windows = goal_rate_by_window(run.run_dir, max_episode_steps, window)
        print(f"  {run.name:<{w}}seed {run.seed}: " + " ".join(f"{g}/{n}" for g, n in windows))
    has_model = any(run.model_path is not None for run in runs)
    if not has_model:
        print("no run has a checkpoint or a saved model yet: the latent PCA is left out")
    written = [
        *plot_learning_curves(runs, out, metric="success"),
        *plot_learning_curves(runs, out, metric="eps_success"),
        *(plot_maze_pca(runs, out) if has_model else []),
        *plot_train_stats(runs, out),
    ]
    for path in written:
        print(f"wrote {path}")


def build_parser() -> argparse.ArgumentParser:
    """The benchmark's options (the same names and meanings as ``sb3-vlog train``'s)."""
    parser = CommandParser(
        prog="python benchmarks/maze.py", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_seeds(parser, [0, 1], what="the seeds of every method")
    parser.add_argument("--steps", type=int, default=4_000_000, help="env steps per run (the paper: 4,000,000)")
    parser.add_argument("--algos", nargs="+", default=["vlog", "baseline", "vlog-no-oracle"], help="methods")
    parser.add_argument("--learning-starts", type=int, default=None, help="default: min(50,000, steps / 10)")
    parser.add_argument("--max-episode-steps", type=int, default=5000, help="maze truncation (5000 as the paper)")
    parser.add_argument("--eval-episodes", type=int, default=10, help="greedy and epsilon-greedy episodes per evaluation")
    parser.add_argument("--hp", nargs="*", default=[], metavar="KEY=VALUE", help="more hyperparameter overrides")
    parser.add_argument(
        "--checkpoint-freq",
        type=int,
        default=None,
        help="env steps between checkpoints, for --resume (default: one per evaluation, max(steps / 200, 5000))",
    )
    parser.add_argument("--out", default="runs/maze", metavar="DIR", help="directory of the runs and figures")
    add_jobs(parser, 2, what="parallel runs, one process each (one per core)")
    add_threads(parser, what="each run")
    parser.add_argument(
        "--seed-batch",
        type=positive_int,
        default=1,
        metavar="K",
        help="train up to K of the --seeds of vlog, vlog-no-oracle or baseline in one process as one seed batch "
        "(sb3_vlog.common.seed_batch); other methods one run per process",
    )
    parser.add_argument("--report", action="store_true", help="only print the table and write the figures of --out")
    parser.add_argument("--resume", action="store_true", help="continue the unfinished runs below --out")
    parser.add_argument(
        "--label-by",
        choices=("algo", "dir"),
        default="algo",
        help="--report groups runs by method, or by their parent directory below --out (variants of one method)",
    )
    return parser


def main() -> None:
    args = build_parser().parse_args()
    out = Path(args.out)
    started = time.perf_counter()
    if args.report:
        report(out, args.max_episode_steps, args.label_by)
        return
    if args.resume:
        requests = []
        for config_path in sorted(out.rglob("config.json")):
            run_dir = config_path.parent
            if (run_dir / "result.json").is_file():
                continue
            if not has_checkpoint(run_dir):
                print(f"{run_dir}: no checkpoint (it was started without one), so it cannot resume; left as it is")
                continue
            requests.append(RunRequest.resume_of(run_dir))
    else:
        learning_starts = args.learning_starts if args.learning_starts is not None else min(50_000, args.steps // 10)
        extra = parse_assignments(args.hp)
        requests = []
        for algo in args.algos:
            if get_method(algo).replay_buffer:
                hyperparams = {"learning_starts": learning_starts, **extra}
            else:
                hyperparams = {**ON_POLICY_SETTINGS, **extra}
            if get_method(algo).vlog:
                policy_kwargs = {"deterministic_latent": "sample", **hyperparams.get("policy_kwargs", {})}
                hyperparams["policy_kwargs"] = policy_kwargs
            for seed in args.seeds:
                requests.append(
                    RunRequest(
                        MAZE_ID,
                        algo,
                        seed,
                        args.steps,
                        str(out / algo / f"seed_{seed}"),
                        hyperparams=hyperparams,
                        env_kwargs={"max_episode_steps": args.max_episode_steps},
                        n_eval_episodes=args.eval_episodes,
                        checkpoint_freq=args.checkpoint_freq,
                    )
                )
    outcomes = run_many(requests, jobs=args.jobs, threads=args.threads, seed_batch=args.seed_batch)
    for outcome in outcomes:
        if outcome.result is None:
            print(f"{outcome.request.label}: not finished ({outcome.error}); continue with --resume --out {out}")
    report(out, args.max_episode_steps)
    print(f"total {time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
