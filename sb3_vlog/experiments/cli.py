"""``sb3-vlog train`` and ``sb3-vlog plot``."""

from __future__ import annotations

import argparse
from pathlib import Path

from sb3_vlog.experiments.algos import method_names, parse_assignments


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``train`` and ``plot`` commands to the ``sb3-vlog`` parser."""
    train = subparsers.add_parser(
        "train",
        help="train one method on one env and seed with the paper's defaults",
        description="Train a method with the paper's defaults (overridable with --hp). Writes monitor.csv, "
        "evaluations.npz (EvalCallback), TensorBoard logs (tb/), model.zip, config.json and result.json into --out.",
    )
    train.add_argument("--env", required=True, help="Gymnasium id, e.g. sb3_vlog/Maze-v0")
    train.add_argument("--algo", required=True, help=f"method: one of {', '.join(method_names())}")
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--steps", type=int, required=True, help="training budget in env steps")
    train.add_argument("--teacher", default=None, help="path of a trained OracleDQN model (opd only)")
    train.add_argument("--out", default=None, help="run directory (default runs/<env>/<algo>/seed_<seed>)")
    train.add_argument(
        "--hp",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="hyperparameter overrides, e.g. learning_starts=1000 policy_kwargs.hidden_size=64",
    )
    train.add_argument("--env-kwargs", nargs="*", default=[], metavar="KEY=VALUE", help="gymnasium.make arguments")
    train.add_argument("--eval-freq", type=int, default=None, help="env steps between evaluations")
    train.add_argument("--eval-episodes", type=int, default=10, help="greedy episodes per evaluation")
    train.add_argument("--device", default="auto")
    train.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    train.add_argument("--verbose", type=int, default=0)
    train.set_defaults(func=_train)

    plot = subparsers.add_parser(
        "plot",
        help="learning curves (mean ± SEM over seeds) and the maze latent PCA, as PNG",
        description="Read every run (config.json + evaluations.npz) below the given directories and draw one "
        "learning-curve PNG per env; --pca adds the maze latent PCA coloured by distance to the goal (Fig. 2C).",
    )
    plot.add_argument("dirs", nargs="+", help="run directories or their parents")
    plot.add_argument("--out", default="plots", help="where to write the PNG files")
    plot.add_argument("--metric", choices=["return", "success"], default="return")
    plot.add_argument("--normalize-by", default=None, help="divide returns by this method's final return (e.g. oracle)")
    plot.add_argument("--pca", action="store_true", help="also draw the maze latent PCA (needs maze runs' model.zip)")
    plot.set_defaults(func=_plot)


def _train(args: argparse.Namespace) -> int:
    from sb3_vlog.experiments.runner import run_experiment

    out = args.out or str(Path("runs") / args.env.replace("/", "_") / args.algo / f"seed_{args.seed}")
    result = run_experiment(
        env_id=args.env,
        algo=args.algo,
        seed=args.seed,
        steps=args.steps,
        out_dir=out,
        hyperparams=parse_assignments(args.hp),
        env_kwargs=parse_assignments(args.env_kwargs),
        teacher=args.teacher,
        eval_freq=args.eval_freq,
        n_eval_episodes=args.eval_episodes,
        progress_bar=not args.no_progress,
        verbose=args.verbose,
        device=args.device,
    )
    success = f", success {result.success_rates[-1]:.2f}" if result.success_rates else ""
    beta = f", beta {result.final_beta:.3g}" if result.final_beta is not None else ""
    print(
        f"{result.algo} on {result.env_id} (seed {result.seed}, {result.steps} steps): final return "
        f"{result.final_return:.3f}{success}, mean over evaluations {result.auc_return:.3f}{beta}; "
        f"{result.wall_time_s:.0f} s; written to {out}"
    )
    return 0


def _plot(args: argparse.Namespace) -> int:
    from sb3_vlog.experiments.plotting import find_runs, plot_learning_curves, plot_maze_pca

    runs = find_runs(args.dirs)
    written = plot_learning_curves(runs, args.out, metric=args.metric, normalize_by=args.normalize_by)
    if args.pca:
        written += plot_maze_pca(runs, args.out)
    for path in written:
        print(path)
    return 0
