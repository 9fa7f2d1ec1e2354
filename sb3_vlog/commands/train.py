"""``sb3-vlog train`` and ``sb3-vlog plot``: runs of the paper's online experiments, and their plots."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from sb3_vlog.commands.parsing import (
    add_command,
    add_device,
    add_env,
    add_eval_episodes,
    add_jobs,
    add_progress,
    add_seed,
    add_seeds,
    add_threads,
    add_verbose,
    method_name,
    positive_int,
    runs_to_resume,
    set_command,
)
from sb3_vlog.common.settings import parse_assignments
from sb3_vlog.registry import method_names

if TYPE_CHECKING:
    from sb3_vlog.experiments.parallel import RunRequest


EXIT_NOTES = (
    "Exit status: 0 when every run finished; 1 when some run did not (interrupted or failed: each is named, "
    "with how to resume it); 2 when nothing ran because of a bad argument or an existing run directory (one line "
    "on stderr names the problem)."
)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``train`` and ``plot`` commands to the ``sb3-vlog`` parser."""
    train = add_command(
        subparsers,
        "train",
        help="train methods on an env over seeds with the paper's defaults (parallel processes, resumable)",
        description="Train one or more methods over one or more seeds with the paper's defaults (overridable "
        "with --hp), evaluating with the paper's protocol (greedy and epsilon-greedy episodes every "
        "max(steps/200, 5000) env steps). Each run writes config.json, monitor.csv, evaluations.npz, "
        "train_stats.csv, tb/, checkpoint/ and, once finished, model.zip and result.json into its directory.",
        examples=[
            "sb3-vlog train --env sb3_vlog/Maze-v0 --algo vlog --steps 3000",
            "sb3-vlog train --env sb3_vlog/Maze-v0 --algo vlog baseline --seeds 0-1 --jobs 2 --steps 4000000 --out runs/maze",
            "sb3-vlog train --resume runs/maze --jobs 2",
            "sb3-vlog train --env sb3_vlog/Maze-v0 --algo vlog --seeds 0-3 --seed-batch 4 --steps 4000000",
        ],
        notes=EXIT_NOTES,
    )
    add_env(train, help="Gymnasium env id, e.g. sb3_vlog/Maze-v0 (needed unless --resume)")
    train.add_argument(
        "--algo",
        nargs="+",
        metavar="ALGO",
        type=method_name(),
        help=f"method(s), one or more of: {', '.join(method_names())} (needed unless --resume)",
    )
    add_seed(train, None, help="one seed (default: 0); --seeds runs several")
    add_seeds(train, None, what="several seeds, one run of each method per seed")
    train.add_argument(
        "--steps",
        type=int,
        help="training budget in env steps, >= 1 (needed unless --resume; with --resume: extend the unfinished runs' "
        "budget to this many env steps)",
    )
    train.add_argument("--teacher", default=None, metavar="PATH", help="path of a trained OracleDQN model .zip (opd only)")
    train.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="run directory for a single run (default: runs/<env>/<algo>/seed_<seed>); with several runs, "
        "their parent (each run in <out>/<algo>/seed_<seed>)",
    )
    train.add_argument("--overwrite", action="store_true", help="replace existing run directories (only their run files)")
    train.add_argument(
        "--resume",
        nargs="+",
        default=None,
        metavar="DIR",
        help="continue interrupted runs from their last checkpoint: run directories, or a parent of several",
    )
    train.add_argument(
        "--trust-module",
        action="append",
        default=[],
        metavar="NAME",
        help="with --resume: a module outside sb3_vlog whose classes the checkpoint may name (e.g. your env's, "
        "imported when it does); by default only sb3_vlog's, SB3's, gymnasium's, MinAtar's, NumPy's and torch's. "
        "--resume reads the checkpoint without running code from it (see sb3_vlog.common.safe_load)",
    )
    train.add_argument(
        "--hp",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="hyperparameter overrides, e.g. learning_starts=1000 policy_kwargs.hidden_size=64",
    )
    train.add_argument("--env-kwargs", nargs="*", default=[], metavar="KEY=VALUE", help="keyword arguments of gymnasium.make")
    train.add_argument(
        "--eval-freq",
        type=int,
        default=None,
        metavar="STEPS",
        help="env steps between evaluations (default: max(steps/200, 5000))",
    )
    add_eval_episodes(train, help="greedy and epsilon-greedy episodes per evaluation (default: 10)", default=None)
    train.add_argument(
        "--checkpoint-freq",
        type=int,
        default=None,
        metavar="STEPS",
        help="env steps between checkpoints (default: the evaluation interval; 0: none)",
    )
    add_jobs(train, 1, what="parallel runs, one process each; one per core is fastest")
    train.add_argument(
        "--seed-batch",
        type=positive_int,
        default=1,
        metavar="K",
        help="train up to K seeds of a method in one process as one batched computation (vlog, vlog-no-oracle, "
        "baseline; MLP encoders or the MinAtar and Mahjong CNNs, fp32); each seed still writes its own run directory "
        "(see docs/performance.md)",
    )
    add_threads(train, what="each run")
    add_device(train)
    add_progress(train, True)
    add_verbose(train)
    set_command(train, _train)

    plot = add_command(
        subparsers,
        "plot",
        help="learning curves (mean ± SEM over seeds) and the maze latent PCA, as PNG",
        description="Read every run (config.json + evaluations.npz) below the given directories and draw one "
        "learning-curve PNG per env; --pca adds the maze latent PCA coloured by distance to the goal (Fig. 2C). "
        "Prints the path of each PNG written.",
        examples=[
            "sb3-vlog plot runs/maze --out plots",
            "sb3-vlog plot runs --metric success --pca",
            "sb3-vlog plot runs/minatar --normalize-by oracle",
        ],
        notes="Exit status: 0 when the plots are written (a run whose config.json or evaluations.npz cannot be read "
        "is named on stderr and left out); 2 when no run is found or an argument is bad (one line on stderr names the "
        "problem).",
    )
    plot.add_argument("dirs", nargs="+", metavar="DIR", help="run directories or their parents")
    plot.add_argument("--out", default="plots", metavar="DIR", help="directory of the PNG files")
    plot.add_argument(
        "--metric",
        choices=["return", "success", "eps_success"],
        default="return",
        help="evaluation return, greedy success rate or epsilon-greedy success rate",
    )
    plot.add_argument(
        "--normalize-by", default=None, metavar="ALGO", help="divide returns by this method's final return (e.g. oracle)"
    )
    plot.add_argument("--pca", action="store_true", help="also draw the maze latent PCA (needs maze runs' model.zip)")
    set_command(plot, _plot)


def _train(args: argparse.Namespace) -> int:
    requests = _train_requests(args)  # bad arguments: one line and exit status 2 (run_command)
    from sb3_vlog.experiments.checkpoint import has_checkpoint
    from sb3_vlog.experiments.parallel import RunOutcome, run_batch_in_process, run_in_process, run_many, seed_batches

    batches = seed_batches(requests, args.seed_batch) if args.seed_batch > 1 else [[i] for i in range(len(requests))]
    if len(batches) == 1 and args.jobs == 1:
        if len(requests) == 1:
            outcomes: list[RunOutcome] = [
                run_in_process(requests[0], threads=args.threads, progress_bar=args.progress, verbose=args.verbose)
            ]
        else:
            outcomes = run_batch_in_process(requests, threads=args.threads)
    else:
        outcomes = run_many(
            requests, jobs=args.jobs, threads=args.threads, progress_bar=args.progress, seed_batch=args.seed_batch
        )
    failed = 0
    for outcome in outcomes:
        request, result = outcome.request, outcome.result
        if result is None:
            failed += 1
            hint = ""
            if outcome.error == "interrupted":
                hint = (
                    f"; continue it with: sb3-vlog train --resume {request.out_dir}"
                    if has_checkpoint(request.out_dir)
                    else "; it had no checkpoint yet: run the command again"
                )
            print(f"{request.label} on {request.env_id}: not finished ({outcome.error}){hint}")
            continue
        success = f", success {result.success_rates[-1]:.2f}" if result.success_rates else ""
        beta = f", beta {result.final_beta:.3g}" if result.final_beta is not None else ""
        print(
            f"{result.algo} on {result.env_id} (seed {result.seed}, {result.steps} steps): final return "
            f"{result.final_return:.3f}{success}, mean over evaluations {result.auc_return:.3f}{beta}; "
            f"{result.wall_time_s:.0f} s ({result.eval_wall_time_s:.0f} s evaluating); written to {result.out_dir}"
        )
    return 1 if failed else 0


def _train_requests(args: argparse.Namespace) -> list[RunRequest]:
    """The runs a ``train`` command asks for, checked before anything runs."""
    from sb3_vlog.experiments.parallel import RunRequest
    from sb3_vlog.experiments.run_lock import check_not_locked
    from sb3_vlog.registry import get_method

    if args.resume is not None:
        return _resume_requests(args)
    if args.env is None or args.algo is None or args.steps is None:
        raise ValueError("--env, --algo and --steps are required (or --resume DIR to continue runs).")
    if args.trust_module:
        raise ValueError("--trust-module is for --resume (the modules a checkpoint may name): a new run reads none.")
    if args.steps < 1:
        raise ValueError(f"--steps must be >= 1 env step, got {args.steps}.")
    if args.eval_episodes is None:
        args.eval_episodes = DEFAULT_EVAL_EPISODES
    if args.eval_episodes < 1:
        raise ValueError(f"--eval-episodes must be >= 1, got {args.eval_episodes}.")
    if args.seed is not None and args.seeds is not None:
        raise ValueError("give --seed or --seeds, not both.")
    seeds = args.seeds if args.seeds is not None else [args.seed if args.seed is not None else 0]
    for seed in seeds:
        _check_arguments(seed, args.device, "--seed")
    for algo in args.algo:
        get_method(algo)
        if args.seed_batch > 1:
            _check_seed_batch_method(algo)
    if args.seed_batch > 1 and args.teacher is not None:
        raise ValueError("--seed-batch does not run opd (a teacher): train its seeds as separate runs.")
    hyperparams = parse_assignments(args.hp)
    env_kwargs = parse_assignments(args.env_kwargs)
    if args.teacher is not None and not any(Path(p).is_file() for p in (args.teacher, f"{args.teacher}.zip")):
        raise FileNotFoundError(f"--teacher {args.teacher}: no such model file.")
    single = len(args.algo) * len(seeds) == 1
    requests = []
    replaced = []
    for algo in args.algo:
        for seed in seeds:
            if single and args.out is not None:
                out = Path(args.out)
            else:
                parent = Path(args.out) if args.out is not None else Path("runs") / args.env.replace("/", "_")
                out = parent / algo / f"seed_{seed}"
            if out.exists() and any(out.iterdir()):
                check_not_locked(out)  # a run going on there: name it, whatever the other flags say
                if not args.overwrite:
                    raise FileExistsError(
                        f"{out} already holds a run: pass --overwrite to replace it, --resume {out} to continue it, "
                        "or choose another --out."
                    )
                if not (out / "config.json").is_file():
                    raise FileExistsError(f"{out} is not empty and holds no run (config.json): refusing to overwrite it.")
                replaced.append(out)
            requests.append(
                RunRequest(
                    env_id=args.env,
                    algo=algo,
                    seed=seed,
                    steps=args.steps,
                    out_dir=str(out),
                    hyperparams=hyperparams,
                    env_kwargs=env_kwargs,
                    teacher=args.teacher,
                    eval_freq=args.eval_freq,
                    n_eval_episodes=args.eval_episodes,
                    device=args.device,
                    checkpoint_freq=args.checkpoint_freq,
                )
            )
    _check_runs_can_start(
        args.env, args.algo, env_kwargs, hyperparams, args.teacher, args.hp, args.env_kwargs, seed_batch=args.seed_batch > 1
    )
    for out in replaced:  # only once the new runs are known to start: a typo never costs the old run
        _remove_run(out)
    return requests


def _check_seed_batch_method(algo: str) -> None:
    """:raises ValueError: in one line, when ``--seed-batch`` cannot run the method ``algo``"""
    from sb3_vlog.common.seed_batch import SEED_BATCH_ATTR
    from sb3_vlog.registry import get_method

    if not get_method(algo).algo_class.__dict__.get(SEED_BATCH_ATTR, False):
        raise ValueError(
            f"--seed-batch runs vlog, vlog-no-oracle and baseline only, not {algo} (its update has not been shown to "
            "batch the same); leave --seed-batch out for it."
        )


DEFAULT_EVAL_EPISODES = 10
"""Greedy and epsilon-greedy episodes per evaluation of a new run (the paper's)."""

RESUME_FLAGS = {
    "env": ("--env", "env_id"),
    "seed": ("--seed", "seed"),
    "teacher": ("--teacher", "teacher"),
    "eval_freq": ("--eval-freq", "eval_freq"),
    "eval_episodes": ("--eval-episodes", "n_eval_episodes"),
    "checkpoint_freq": ("--checkpoint-freq", "checkpoint_freq"),
}
"""The ``train`` flags a resume compares with each run's ``config.json`` (flag name, config entry)."""


def _check_arguments(seed: int, device: str, flag: str) -> None:
    from sb3_vlog.experiments.runner import check_run_arguments

    try:
        check_run_arguments(seed, device)
    except ValueError as err:
        raise ValueError(f"{flag if 'seed' in str(err) else '--device'}: {err}") from None


def _setting_differences(args: argparse.Namespace, config: dict) -> list[str]:
    """What the flags given with ``--resume`` would change in a run (``--steps`` aside): one line each."""
    from sb3_vlog.common.save_util import canonical

    diffs = []
    for attr, (flag, key) in RESUME_FLAGS.items():
        given = getattr(args, attr)
        if given is not None and canonical(given) != canonical(config.get(key)):
            diffs.append(f"{flag}: the run has {config.get(key)!r}, given {given!r}")
    if args.seeds is not None and config["seed"] not in args.seeds:
        diffs.append(f"--seeds: the run has seed {config['seed']!r}, given {args.seeds}")
    if args.algo is not None and config["algo"] not in args.algo:
        diffs.append(f"--algo: the run has {config['algo']!r}, given {args.algo}")
    for flag, given, stored in (
        ("--hp", parse_assignments(args.hp), config["hyperparams"]),
        ("--env-kwargs", parse_assignments(args.env_kwargs), config["env_kwargs"]),
    ):
        for key, value in _flatten(given).items():
            flat = _flatten(stored)
            if key not in flat:
                diffs.append(f"{flag} {key}: the run has the default, given {value!r}")
            elif canonical(value) != canonical(flat[key]):
                diffs.append(f"{flag} {key}: the run has {flat[key]!r}, given {value!r}")
    return diffs


def _flatten(values: dict, prefix: str = "") -> dict:
    flat: dict = {}
    for key, value in values.items():
        if isinstance(value, dict) and value:
            flat.update(_flatten(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def _resume_requests(args: argparse.Namespace) -> list[RunRequest]:
    """
    The runs ``--resume`` continues, every one checked before any is touched: not in use by another
    process, with a readable ``config.json`` and checkpoint, and no flag that would change its settings
    (the differences are listed). ``--steps N`` is the one setting a resume may change: it extends the
    budget of each unfinished run to ``N`` env steps (``N`` at least the run's budget).
    """
    from sb3_vlog.experiments.checkpoint import has_checkpoint, load_checkpoint_state
    from sb3_vlog.experiments.parallel import RunRequest
    from sb3_vlog.experiments.run_lock import check_not_locked
    from sb3_vlog.experiments.runner import read_run_config

    if args.overwrite:
        raise ValueError("--resume continues runs and --overwrite replaces them: give one of them.")
    dirs = runs_to_resume(args.resume)
    if args.steps is not None and args.steps < 1:
        raise ValueError(f"--steps must be >= 1 env step, got {args.steps}.")
    _check_arguments(0, args.device, "--seed")
    configs = {}
    for d in dirs:
        check_not_locked(d)
        configs[d] = read_run_config(d)
        diffs = _setting_differences(args, configs[d])
        if diffs:
            raise ValueError(
                f"--resume {d}: a resume continues the run with its own settings, and these flags would change them: "
                f"{'; '.join(diffs)}. Leave them out (only --steps may extend the budget), or start a new run with "
                "another --out."
            )
        if args.steps is not None and args.steps < configs[d]["steps"]:
            raise ValueError(
                f"--resume {d} --steps {args.steps}: the run's budget is {configs[d]['steps']} env steps; --steps "
                "can only extend it."
            )
    missing = [str(d) for d in dirs if not has_checkpoint(d)]
    if missing:
        raise FileNotFoundError(f"--resume: these runs have no checkpoint to continue from: {', '.join(missing)}.")
    trusted = tuple(args.trust_module)
    for d in dirs:
        load_checkpoint_state(d, trusted)  # a damaged or refused state.pkl is named now, before any run starts
    if args.seed_batch > 1:
        for algo in sorted({configs[d]["algo"] for d in dirs}):
            _check_seed_batch_method(algo)
    return [RunRequest.resume_of(d, args.device, steps=args.steps, trusted_modules=trusted) for d in dirs]


def _check_runs_can_start(
    env_id: str,
    algos: list[str],
    env_kwargs: dict,
    hyperparams: dict,
    teacher: str | None,
    hp_given: list[str] | None,
    env_kwargs_given: list[str] | None,
    seed_batch: bool = False,
) -> None:
    """
    Build the env and one model per method (on the CPU, nothing trained) before any run starts or
    any old run is replaced, so a misspelt env id, ``--env-kwargs`` or ``--hp`` name or value is one
    line and exit status 2, found once instead of by every run. With ``seed_batch``, what the seed
    batch refuses (gradient clipping, bf16, an encoder of one's own with convolutions, ...) is found here too.

    :raises ValueError: naming the flag and the constructor's message
    """
    import warnings

    import gymnasium as gym

    from sb3_vlog.experiments.runner import build_model, make_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # e.g. SB3's note on the replay buffer's size
        try:
            env = make_env(env_id, env_kwargs)
        except gym.error.Error as err:
            raise ValueError(f"--env {env_id!r} is not a Gymnasium env id that can be made: {err}") from None
        except (TypeError, ValueError) as err:
            raise ValueError(f"--env {env_id!r} with --env-kwargs {env_kwargs_given or []} does not build: {err}") from None
        try:
            for algo in algos:
                try:
                    model = build_model(env_id, algo, env, seed=0, hyperparams=hyperparams, teacher=teacher, device="cpu")
                except (TypeError, ValueError) as err:  # an unknown argument name, a value out of range
                    raise ValueError(f"--algo {algo} --hp {' '.join(hp_given or [])}: {err}") from None
                if seed_batch:
                    from sb3_vlog.common.seed_batch import check_seed_batch

                    try:
                        check_seed_batch([model])  # type: ignore[list-item]
                    except ValueError as err:
                        raise ValueError(f"--seed-batch with --algo {algo} on {env_id}: {err}") from None
        finally:
            env.close()


def _remove_run(out: Path) -> None:
    """Remove the files of a run (and only those) before ``--overwrite`` starts it afresh (refused while it runs)."""
    from sb3_vlog.experiments.run_lock import RunLock
    from sb3_vlog.experiments.runner import remove_run_files

    if not (out / "config.json").is_file():
        raise FileExistsError(f"{out} is not empty and holds no run (config.json): refusing to overwrite it.")
    with RunLock(out):
        remove_run_files(out)


def _plot(args: argparse.Namespace) -> int:
    from sb3_vlog.experiments.plotting import find_runs, plot_learning_curves, plot_maze_pca

    skipped: list[str] = []
    runs = find_runs(args.dirs, skipped=skipped)
    for line in skipped:
        print(f"sb3-vlog plot: skipped {line}", file=sys.stderr)
    if skipped:
        print(f"sb3-vlog plot: {len(skipped)} run(s) skipped, {len(runs)} drawn", file=sys.stderr)
    written = plot_learning_curves(runs, args.out, metric=args.metric, normalize_by=args.normalize_by)
    if args.pca:
        written += plot_maze_pca(runs, args.out)
    for path in written:
        print(path)
    return 0
