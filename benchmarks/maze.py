"""The paper's maze (Fig. 2): methods x seeds x T env steps, as parallel processes, and their report.

Runs every (method, seed) with the paper's settings (replay of the whole run, epsilon 0.1, the
paper's evaluation: 10 greedy and 10 epsilon-greedy episodes every max(T/200, 5000) steps) as
``--jobs`` processes of one torch thread each, then reports them. Every run writes as it goes, so
``--report`` summarises runs that are still going or were cut short, and ``--resume`` continues them.

The report: the main methods (VLOG, VLOG-no-oracle, Baseline, by method below ``--out``) and each
variant (another method below ``--out``, or each method below a ``--variants`` directory) beside
VLOG, each set in a table up to the env steps all its runs reached (seeds, first greedy success >=
0.9, seeds that solved, relapses after it, mean and final success; an epsilon-greedy block and a
greedy block, VLOG's prior mean beside the others' argmax; a paired test by seed against VLOG),
printed and written to ``maze_tables.md`` and ``maze_tables.csv``; and the figures, as PNG: Fig. 2B
(``maze_success_main_methods.png``, ``maze_success_variants.png``: success against env steps,
mean ± SEM over seeds of a moving average over ``--smooth`` evaluations, greedy and
epsilon-greedy), Fig. 2D (``maze_latent_map_*.png``: each cell coloured by the principal
components of the prior's and the posterior's mean), Fig. 2C (``maze_latent_pca.png``), both for
each group's median seed, and each run's curves, KL and beta.

    python benchmarks/maze.py --seeds 0 1 --steps 4000000 --algos vlog baseline vlog-no-oracle --jobs 2
    python benchmarks/maze.py --report --out runs/maze4m        # the tables and figures of those runs
    python benchmarks/maze.py --report --out runs/maze4m --variants runs/maze4m-beta   # and a variant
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
import textwrap
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from sb3_vlog.commands.parsing import CommandParser, add_jobs, add_seeds, add_threads, positive_int
from sb3_vlog.common.settings import parse_assignments
from sb3_vlog.experiments.archive import archive_runs, open_monitor
from sb3_vlog.experiments.checkpoint import has_checkpoint
from sb3_vlog.experiments.parallel import RunRequest, run_many
from sb3_vlog.experiments.plotting import (
    RunCurve,
    find_runs,
    group_colors,
    method_label,
    plot_learning_curves,
    plot_maze_latent_map,
    plot_maze_pca,
    plot_success_panels,
    plot_train_stats,
)
from sb3_vlog.experiments.summary import (
    SOLVED_LEVEL,
    SummaryTable,
    check_one_run_per_seed,
    columns_legend,
    first_success,
    format_steps,
    format_summary,
    paired_tests,
    relapse_counts,
    summary_table,
    write_summary_csv,
)
from sb3_vlog.registry import get_method

MAZE_ID = "sb3_vlog/Maze-v0"

ON_POLICY_SETTINGS = {"gamma": 0.995}
"""The on-policy methods' settings: SB3's PPO defaults (rollouts of 2,048 steps, 10 epochs of
minibatches of 64, lr 3e-4) with the paper's maze discount, that of the DQN methods."""


MAIN_METHODS: tuple[str, ...] = ("vlog", "vlog-no-oracle", "baseline")
"""The methods of the main figure and table (Fig. 2B and the VLOG-no-oracle ablation), in their order;
the other methods below ``--out`` (AsymmetricPPO, ...) are drawn with the ``--variants``."""

SMOOTHING = 5
"""The evaluations the figures' moving average and the tables' final success span (the paper does not
say how it smoothed Fig. 2B): 5, or 100,000 env steps at the paper's evaluation interval for 4M steps."""


def episode_lengths(run_dir: Path) -> list[int]:
    """The lengths of a run's training episodes, from its monitor.csv (or an archived monitor.csv.gz)."""
    with open_monitor(run_dir) as f:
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


def first_solved(timesteps: np.ndarray, rates: np.ndarray, level: float = SOLVED_LEVEL) -> str:
    """The env steps of the first evaluation whose success rate reaches ``level`` (``-`` if none), as ``760k``."""
    first = first_success(rates, level)
    return "-" if first is None else format_steps(int(timesteps[first]))


def relapses(rates: np.ndarray, level: float = SOLVED_LEVEL) -> str:
    """After the first evaluation whose success rate reaches ``level``: how many of the later ones fall
    below it, as ``below/later`` (``-`` if none reached it). A policy that solved the maze and lost it."""
    counts = relapse_counts(rates, level)
    return "-" if counts is None else f"{counts[0]}/{counts[1]}"


def seed_cells(run: RunCurve, cell: Callable[[np.ndarray, np.ndarray], str]) -> str:
    """
    ``cell(timesteps, success rates)`` of one run as ``greedy (epsilon-greedy) [deterministic greedy]``;
    the last only where it is another policy than the greedy one (VLOG sampling its latent when
    greedy: the prior mean's greedy policy).
    """
    greedy = cell(run.timesteps, run.success_rates) if run.success_rates is not None else "-"
    eps = cell(run.timesteps, run.eps_success_rates) if run.eps_success_rates is not None else "-"
    text = f"{greedy} ({eps})"
    if run.greedy_samples_latent:
        rates = run.deterministic_success_rates
        text += f" [{cell(run.timesteps, rates) if rates is not None else 'not evaluated'}]"
    return text


def print_per_seed(groups: dict[str, list[RunCurve]], max_episode_steps: int) -> None:
    """Per run, to its end: when it first solved the maze and how often it lost it, per policy, and
    its training episodes that reached the goal per 100,000 env steps."""
    width = max(16, *(len(label) + 2 for label in groups))
    print(
        f"\nper seed, each run to its end: the first evaluation with success >= {SOLVED_LEVEL}, and the later evaluations "
        f"below {SOLVED_LEVEL} / later evaluations, greedy (epsilon-greedy) [prior-mean greedy]:"
    )
    for label, runs in groups.items():
        for run in runs:
            lost = seed_cells(run, lambda _, rates: relapses(rates))
            print(f"  {label:<{width}}seed {run.seed}: {seed_cells(run, first_solved)}; {lost}")
    window = 100_000
    print(f"training episodes that reached the goal per {window:,} env steps (reached/ended):")
    for label, runs in groups.items():
        for run in runs:
            windows = goal_rate_by_window(run.run_dir, max_episode_steps, window)
            print(f"  {label:<{width}}seed {run.seed}: " + " ".join(f"{g}/{n}" for g, n in windows))


def below(path: Path, roots: list[Path]) -> bool:
    """Whether ``path`` lies below one of ``roots``."""
    resolved = path.resolve()
    return any(resolved.is_relative_to(root.resolve()) for root in roots)


def maze_groups(
    out: Path, label_by: str = "algo", variants: list[Path] | None = None
) -> tuple[dict[str, list[RunCurve]], dict[str, list[RunCurve]]]:
    """
    The maze runs of the report, as groups of one run per seed, each run labelled by its group.

    :param out: the main runs: grouped by method (``label_by="algo"``), the :data:`MAIN_METHODS` the
        main groups, named as the paper names them (``VLOG``, ...), the other methods variants; or
        (``label_by="dir"``) grouped by their directory below ``out``, every group a main group
    :param variants: more directories of runs, each method in each a variant group named
        ``"<method> (<directory name>)"``; their runs are left out of ``out``'s if they lie below it
    :return: the main groups (in :data:`MAIN_METHODS` order) and the variant groups
    """
    variants = list(variants or [])
    main: dict[str, list[RunCurve]] = {}
    others: dict[str, list[RunCurve]] = {}
    order = {algo: i for i, algo in enumerate(MAIN_METHODS)}
    found = sorted(
        (r for r in find_runs([out], label_by=label_by) if r.env_id == MAZE_ID and not below(r.run_dir, variants)),
        key=lambda r: (order.get(r.algo, len(order)), r.name, r.seed),
    )
    for run in found:
        if label_by == "dir":
            main.setdefault(run.name, []).append(run)
            continue
        run.label = method_label(run.algo)
        (main if run.algo in order else others).setdefault(run.label, []).append(run)
    for root in variants:
        for run in sorted(find_runs([root]), key=lambda r: (r.algo, r.seed)):
            if run.env_id == MAZE_ID:
                run.label = f"{method_label(run.algo)} ({root.name})"
                others.setdefault(run.label, []).append(run)
    if not main and not others:
        raise ValueError(f"no maze ({MAZE_ID}) runs below {out}" + "".join(f" or {v}" for v in variants) + ".")
    check_one_run_per_seed(main)
    check_one_run_per_seed(others)
    clash = set(main) & set(others)
    if clash:
        raise ValueError(
            f"groups {sorted(clash)} are both main runs and variants: give the variants directories of other names."
        )
    return main, others


def reference_group(main: dict[str, list[RunCurve]], others: dict[str, list[RunCurve]], reference: str | None) -> str | None:
    """
    The group the others are tested against: ``reference``, else the one main group of VLOG runs
    (None if there is not exactly one).

    :raises ValueError: if ``reference`` names no group
    """
    if reference is not None:
        if reference not in main and reference not in others:
            raise ValueError(f"--reference {reference!r} is no group of the report; the groups: {sorted({**main, **others})}.")
        return reference
    vlog = [label for label, runs in main.items() if all(r.algo == "vlog" for r in runs)]
    return vlog[0] if len(vlog) == 1 else None


def print_runs_table(groups: dict[str, list[RunCurve]], max_episode_steps: int) -> None:
    """Per group: seeds, env steps trained (monitor.csv), training episodes that reached the goal, wall hours."""
    width = max(16, *(len(label) + 2 for label in groups))
    header = "training episodes that reached the goal"
    print(f"{'method':<{width}}{'seeds':>6}{'env steps trained':>22}{header:>42}{'wall h/run':>12}")
    for label, runs in groups.items():
        reached, episodes, steps, walls = 0, 0, [], []
        for run in runs:
            goal, n, s = training_episodes(run.run_dir, max_episode_steps)
            reached, episodes = reached + goal, episodes + n
            steps.append(s)
            result = run.run_dir / "result.json"
            if result.is_file():
                walls.append(json.loads(result.read_text())["wall_time_s"] / 3600)
        wall = f"{np.mean(walls):.2f}" if walls else "running"
        trained = f"{min(steps):,}-{max(steps):,}"
        print(f"{label:<{width}}{len(runs):>6}{trained:>22}{f'{reached}/{episodes}':>42}{wall:>12}")


def table_sets(
    main: dict[str, list[RunCurve]], others: dict[str, list[RunCurve]], reference: str | None
) -> dict[str, dict[str, list[RunCurve]]]:
    """
    The groups of each table: the main methods, then each variant beside the reference group (so
    that each table's horizon is that of the runs it compares, not of the shortest variant's).
    """
    sets = {"main methods": main} if main else {}
    beside = {reference: main[reference]} if reference in main else {}
    for label, runs in others.items():
        sets[f"variant {label}"] = {**beside, label: runs}
    return sets


def report_tables(
    sets: dict[str, dict[str, list[RunCurve]]], reference: str | None, out: Path, smooth: int
) -> dict[str, SummaryTable]:
    """Print the summary table of each set with its paired tests against ``reference``, and write them
    all to ``maze_tables.md`` and ``maze_tables.csv`` (the figures per seed) in ``out``."""
    tables, sections = {}, []
    legend = columns_legend(SOLVED_LEVEL, smooth)
    print("\n" + textwrap.fill(f"The tables below: success of {EVAL_NOTE}. {legend}", 120))
    for name, groups in sets.items():
        table = tables[name] = summary_table(groups, window=smooth)
        tests = paired_tests(table, reference) if reference in groups else []
        print(f"\n== {name}: {', '.join(groups)} ==")
        print(format_summary(table, tests))
        if reference not in groups:
            print("no paired tests: no reference group to test against (give --reference GROUP)")
        elif not tests:
            print(f"no paired tests: no other group to test {reference} against")
        sections.append(f"## {name}\n\n{format_summary(table, tests, markdown=True)}\n")
    markdown = out / "maze_tables.md"
    markdown.write_text(f"# Maze runs\n\nSuccess of {EVAL_NOTE}. {legend}\n\n" + "\n".join(sections))
    for path in (markdown, write_summary_csv(tables, out / "maze_tables.csv")):
        print(f"wrote {path}")
    return tables


EVAL_NOTE = "the evaluation episodes (10 each at the paper's settings) of every evaluation"
"""What a success rate of the tables is."""

MEDIAN_NOTE = "Each row: the group's seed of the median mean epsilon-greedy success over training (the lower of two)."
"""How the latent figures choose a group's run, as their captions say it."""


def median_runs(table: SummaryTable, groups: dict[str, list[RunCurve]]) -> list[RunCurve]:
    """
    Per group with a model (the Oracle method left out: it acts on the oracle), its run of the
    median mean epsilon-greedy success over training (:meth:`PolicyRow.median_seed`, among its
    seeds with a model): the runs the latent figures draw.
    """
    rows = {row.group: row for row in table.blocks[0].rows}
    chosen = []
    for label, runs in groups.items():
        with_model = {r.seed: r for r in runs if r.model_path is not None and r.algo != "oracle"}
        if label in rows and with_model:
            chosen.append(with_model[rows[label].median_seed("mean_success", among=set(with_model))])
    return chosen


def report(
    out: Path,
    max_episode_steps: int,
    label_by: str = "algo",
    variants: list[Path] | None = None,
    reference: str | None = None,
    smooth: int = SMOOTHING,
) -> None:
    """
    Print the tables of every maze run below ``out`` (and ``variants``) and write the figures and
    tables there (groups: :func:`maze_groups`; tests against :func:`reference_group`).
    """
    main, others = maze_groups(out, label_by, variants)
    ref = reference_group(main, others, reference)
    groups = {**main, **others}
    print(f"\nmaze runs below {out}" + "".join(f", {v}" for v in variants or []) + ":")
    print_runs_table(groups, max_episode_steps)
    sets = table_sets(main, others, ref)
    tables = report_tables(sets, ref, out, smooth)
    print_per_seed(groups, max_episode_steps)
    runs = [run for group in groups.values() for run in group]
    written = [*plot_learning_curves(runs, out, metric="success"), *plot_learning_curves(runs, out, metric="eps_success")]
    picked: dict[str, RunCurve] = {}  # a group's run for the latent figures (the reference's from the main table)
    for name, set_groups in sets.items():
        for run in median_runs(tables[name], set_groups):
            picked.setdefault(run.name, run)
    # the figures: the main methods, and every variant beside the reference
    figures = {"main_methods": main, "variants": {**({ref: main[ref]} if ref in main else {}), **others} if others else {}}
    colors = group_colors(groups)
    for name, figure_groups in figures.items():
        if not figure_groups:
            continue
        title = f"maze, {name.replace('_', ' ')}: success rate"
        written.append(plot_success_panels(figure_groups, out / f"maze_success_{name}.png", smooth, colors, title))
        rows = [picked[label] for label in figure_groups if label in picked]
        if rows:
            written.append(plot_maze_latent_map(rows, out / f"maze_latent_map_{name}.png", MEDIAN_NOTE))
    if picked:
        written += plot_maze_pca(list(picked.values()), out)
    else:
        print("no run has a checkpoint or a saved model yet: the latent PCA and map are left out")
    written += plot_train_stats(runs, out)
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
    parser.add_argument(
        "--report", action="store_true", help="only print the tables and write the tables and figures of the runs below --out"
    )
    parser.add_argument("--resume", action="store_true", help="continue the unfinished runs below --out")
    parser.add_argument(
        "--archive",
        default=None,
        metavar="DIR",
        help="only copy the history of every run below --out (config, evaluations, train stats, monitor.csv "
        "gzipped; no weights or replay buffer) to the same place below DIR, which --report reads as it reads --out",
    )
    parser.add_argument(
        "--label-by",
        choices=("algo", "dir"),
        default="algo",
        help="--report groups the runs below --out by method (vlog, vlog-no-oracle and baseline the main figure "
        "and table, the other methods variants), or by their parent directory below --out, every one a main group",
    )
    parser.add_argument(
        "--variants",
        nargs="+",
        default=[],
        metavar="DIR",
        help="--report: more directories of runs, each method in each a variant group, '<method> (<DIR's name>)', "
        "each beside the reference in a table of its own, together in one figure",
    )
    parser.add_argument(
        "--reference",
        default=None,
        metavar="GROUP",
        help="--report: the group every other is tested against by seed (default: VLOG, the one group of vlog runs)",
    )
    parser.add_argument(
        "--smooth",
        type=positive_int,
        default=SMOOTHING,
        metavar="K",
        help="--report: the figures' moving average over K evaluations, and the tables' final success over the last K",
    )
    return parser


def main() -> None:
    args = build_parser().parse_args()
    out = Path(args.out)
    started = time.perf_counter()
    if args.report:
        variants = [Path(v) for v in args.variants]
        report(out, args.max_episode_steps, args.label_by, variants, args.reference, args.smooth)
        return
    if args.archive is not None:
        archived = archive_runs(out, args.archive)
        print(f"archived the history of {len(archived)} runs below {out} to {args.archive}")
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
