"""Success curves as numbers over seeds: when each seed solved the task, how often it lost it again,
and a paired test of two methods by seed.

Definitions (every figure reads the raw evaluations, each the success rate of ``n_eval_episodes``
episodes, up to a table's *horizon*, the fewest env steps any of its runs reached, so that every
method is measured over the same steps):

- a seed *solved* the task at its first evaluation whose success rate is at least ``level``
  (:data:`SOLVED_LEVEL`, 0.9);
- its *relapses* are the evaluations after that one whose success rate is below ``level``, out of
  the evaluations after it (``below/after``; a seed that never solved has none);
- *mean success* is the mean of its evaluations, the area under its curve divided by its length
  (the evaluations are equally spaced);
- *final success* is the mean of its last ``window`` evaluations: the last point of its curve
  smoothed by :func:`~sb3_vlog.experiments.plotting.moving_average` over ``window`` evaluations.

Seed ``k`` of one method and seed ``k`` of another are a pair: :func:`paired_test` compares them
with the exact paired permutation (sign-flip) test of the mean difference.
"""

from __future__ import annotations

import csv
import itertools
import textwrap
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sb3_vlog.experiments.plotting import RunCurve

SOLVED_LEVEL = 0.9
"""The success rate at which an evaluation counts as solving the task."""

ALPHA = 0.05
"""The significance level of the paired tests."""

TEST_NAME = "the exact paired permutation (sign-flip) test of the mean difference, two-sided"
"""The paired test of :func:`paired_test`, as the reports name it."""

MAX_EXACT_PAIRS = 20
"""The most pairs :func:`sign_flip_p_value` enumerates (2^20 sign patterns)."""

EPSILON = "epsilon-greedy"
GREEDY_PRIOR_MEAN = "greedy, prior mean"
GREEDY_ARGMAX = "greedy argmax"
GREEDY_SAMPLED = "greedy, sampled latent (authors')"
POLICIES: tuple[str, ...] = (EPSILON, GREEDY_PRIOR_MEAN, GREEDY_ARGMAX, GREEDY_SAMPLED)
"""The policies a table row can measure: every method's epsilon-greedy policy; the deterministic
greedy policies (VLOG's on its prior mean, another method's argmax); VLOG's greedy policy on a
sample of its prior, the authors' evaluation (``deterministic_latent="sample"``)."""


def first_success(rates: np.ndarray, level: float = SOLVED_LEVEL) -> int | None:
    """The index of the first evaluation whose success rate is at least ``level`` (None if none is)."""
    hits = np.flatnonzero(np.asarray(rates) >= level)
    return int(hits[0]) if hits.size else None


def relapse_counts(rates: np.ndarray, level: float = SOLVED_LEVEL) -> tuple[int, int] | None:
    """
    After the first evaluation whose success rate is at least ``level``: how many of the later
    evaluations fall below ``level``, and how many later evaluations there are.

    :return: ``(below, after)``, or None if no evaluation reached ``level``
    """
    rates = np.asarray(rates)
    first = first_success(rates, level)
    if first is None:
        return None
    later = rates[first + 1 :]
    return int((later < level).sum()), int(later.size)


def deterministic_policy(run: RunCurve) -> str:
    """The run's deterministic greedy policy: the prior mean's for a VLOG method, else the argmax."""
    from sb3_vlog.registry import get_method

    return GREEDY_PRIOR_MEAN if get_method(run.algo).vlog else GREEDY_ARGMAX


def policy_rates(run: RunCurve, policy: str) -> np.ndarray | None:
    """
    The run's success curve under ``policy`` (one of :data:`POLICIES`), or None if the run has no
    such evaluation (another method's policy, or an older run without the prior-mean protocol).
    """
    if policy not in POLICIES:
        raise ValueError(f"policy must be one of {POLICIES}, got {policy!r}.")
    if policy == EPSILON:
        return run.eps_success_rates
    if policy == GREEDY_SAMPLED:
        return run.success_rates if run.greedy_samples_latent else None
    return run.deterministic_success_rates if deterministic_policy(run) == policy else None


@dataclass(frozen=True)
class SeedFigures:
    """One seed's figures under one policy, up to a horizon (see the module's definitions)."""

    seed: int
    reached: int
    """The env steps of the run's last evaluation (the whole run, not only up to the horizon)."""
    solved_at: int | None
    """The env steps of the first evaluation with success >= the level, up to the horizon (None: not solved)."""
    relapses: tuple[int, int] | None
    """``(below, after)``: :func:`relapse_counts` up to the horizon (None: not solved)."""
    mean_success: float
    final_success: float


def seed_figures(
    seed: int, timesteps: np.ndarray, rates: np.ndarray, horizon: int, window: int, level: float = SOLVED_LEVEL
) -> SeedFigures:
    """
    One seed's figures from its evaluations at or before ``horizon`` env steps.

    :param window: the evaluations ``final_success`` averages (the figures' smoothing window)
    :raises ValueError: if ``window`` < 1 or no evaluation is at or before ``horizon``
    """
    if window < 1:
        raise ValueError(f"window must be at least 1 evaluation, got {window}.")
    timesteps, rates = np.asarray(timesteps), np.asarray(rates, dtype=float)
    keep = timesteps <= horizon
    if not keep.any():
        raise ValueError(f"seed {seed} has no evaluation at or before {horizon} env steps.")
    steps, kept = timesteps[keep], rates[keep]
    first = first_success(kept, level)
    return SeedFigures(
        seed=seed,
        reached=int(timesteps[-1]),
        solved_at=None if first is None else int(steps[first]),
        relapses=relapse_counts(kept, level),
        mean_success=float(kept.mean()),
        final_success=float(kept[-window:].mean()),
    )


@dataclass(frozen=True)
class PolicyRow:
    """One row of a table: the seeds of one group (a method or a variant) under one policy."""

    group: str
    policy: str
    seeds: tuple[SeedFigures, ...]
    comparable: bool
    """Whether the row takes part in its block's paired tests (the sampled-latent greedy row does not)."""

    @property
    def solved(self) -> list[SeedFigures]:
        """The seeds that solved the task up to the horizon."""
        return [s for s in self.seeds if s.solved_at is not None]

    def metric(self, name: str) -> dict[int, float]:
        """Seed -> ``name`` (``"mean_success"`` or ``"final_success"``)."""
        if name not in ("mean_success", "final_success"):
            raise ValueError(f"metric must be 'mean_success' or 'final_success', got {name!r}.")
        return {s.seed: getattr(s, name) for s in self.seeds}

    def median_seed(self, name: str = "mean_success", among: set[int] | None = None) -> int:
        """
        The seed of the median ``name`` (the lower median for an even number of seeds; ties: the lower seed).

        :param among: rank only these seeds (e.g. those with a saved model)
        :raises ValueError: if no seed is left to rank
        """
        ranked = sorted(((v, s) for s, v in self.metric(name).items() if among is None or s in among))
        if not ranked:
            raise ValueError(f"{self.group} has no seed to rank among {sorted(among or [])}.")
        return ranked[(len(ranked) - 1) // 2][1]


@dataclass(frozen=True)
class Block:
    """Rows that measure comparable policies, with what they measure."""

    name: str
    """``"epsilon-greedy"`` or ``"greedy"``."""
    title: str
    rows: tuple[PolicyRow, ...]


@dataclass(frozen=True)
class SummaryTable:
    """Every group's rows, in an epsilon-greedy and a greedy block, up to ``horizon`` env steps."""

    horizon: int
    shortest: str
    """The run that reached only ``horizon`` env steps (``"<group> seed <k>"``)."""
    window: int
    level: float
    blocks: tuple[Block, ...]


def policy_row(
    group: str, runs: list[RunCurve], policy: str, horizon: int, window: int, level: float, comparable: bool
) -> PolicyRow | None:
    """The row of ``group`` under ``policy``: its runs that have that curve (None if none has)."""
    seeds = []
    for run in sorted(runs, key=lambda r: r.seed):
        rates = policy_rates(run, policy)
        if rates is not None and rates.size:
            seeds.append(seed_figures(run.seed, run.timesteps, rates, horizon, window, level))
    return PolicyRow(group, policy, tuple(seeds), comparable) if seeds else None


def common_horizon(groups: dict[str, list[RunCurve]]) -> tuple[int, str]:
    """The fewest env steps any run of ``groups`` reached (its last evaluation), and that run (``"<group> seed <k>"``)."""
    reached = [
        (int(run.timesteps[-1]), label, run.seed) for label, runs in groups.items() for run in runs if run.timesteps.size
    ]
    if not reached:
        raise ValueError("no run has an evaluation yet.")
    steps, label, seed = min(reached)
    return steps, f"{label} seed {seed}"


def summary_table(groups: dict[str, list[RunCurve]], window: int = 5, level: float = SOLVED_LEVEL) -> SummaryTable:
    """
    The table of ``groups`` (label -> its runs, one per seed), up to their common horizon.

    The epsilon-greedy block has every group (all stochastic policies); the greedy block has each
    group's deterministic greedy policy (VLOG on its prior mean, the others' argmax), then, for the
    groups whose greedy evaluation samples the latent, that policy (the authors' evaluation),
    which its paired tests leave out.

    :param window: the evaluations of ``final_success`` (the figures' smoothing window)
    :raises ValueError: if a group has two runs of one seed, or no run has an evaluation
    """
    check_one_run_per_seed(groups)
    horizon, shortest = common_horizon(groups)

    def rows(policies: list[tuple[str, list[RunCurve], str, bool]]) -> tuple[PolicyRow, ...]:
        made = (policy_row(g, runs, p, horizon, window, level, c) for g, runs, p, c in policies)
        return tuple(row for row in made if row is not None)

    items = list(groups.items())
    eps = rows([(g, runs, EPSILON, True) for g, runs in items])
    deterministic = [(g, runs, deterministic_policy(runs[0]), True) for g, runs in items if runs]
    sampled = [(g, runs, GREEDY_SAMPLED, False) for g, runs in items]
    blocks = (
        Block(EPSILON, "epsilon-greedy (every method's policy is stochastic)", eps),
        Block(
            "greedy",
            "greedy: the deterministic policies (VLOG on its prior mean, the others' argmax), "
            "then VLOG on a prior sample (the authors' evaluation; not tested)",
            rows(deterministic + sampled),
        ),
    )
    return SummaryTable(horizon, shortest, window, level, blocks)


def check_one_run_per_seed(groups: dict[str, list[RunCurve]]) -> None:
    """:raises ValueError: naming the runs if a group holds two runs of one seed (two sets of runs mixed up)."""
    for label, runs in groups.items():
        by_seed: dict[int, list[str]] = {}
        for run in runs:
            by_seed.setdefault(run.seed, []).append(str(run.run_dir))
        twice = {seed: dirs for seed, dirs in by_seed.items() if len(dirs) > 1}
        if twice:
            seed, dirs = min(twice.items())
            raise ValueError(
                f"{label} has {len(dirs)} runs of seed {seed} ({', '.join(dirs)}): they are two sets of runs; "
                "group them apart (by directory, or as variants)."
            )


# ---------------------------------------------------------------------------------------------- paired tests


def sign_flip_p_value(differences: np.ndarray) -> float:
    """
    The exact two-sided p-value of the paired permutation (sign-flip) test of a zero mean difference:
    the fraction of the ``2^n`` ways to flip the signs of the ``n`` differences whose sum is at least
    as far from 0 as the observed sum.

    :raises ValueError: if there are no differences or more than :data:`MAX_EXACT_PAIRS`
    """
    diffs = np.asarray(differences, dtype=float)
    if not 0 < diffs.size <= MAX_EXACT_PAIRS:
        raise ValueError(f"the exact sign-flip test takes 1 to {MAX_EXACT_PAIRS} differences, got {diffs.size}.")
    sums = np.zeros(1)
    for d in diffs:
        sums = np.concatenate([sums + d, sums - d])
    observed = abs(diffs.sum())
    return float(np.mean(np.abs(sums) >= observed - 1e-12 * max(1.0, observed)))


def smallest_sign_flip_p(n_pairs: int) -> float:
    """The smallest p-value :func:`sign_flip_p_value` can give for ``n_pairs`` nonzero differences: ``2 / 2^n``."""
    return min(1.0, 2.0 / 2**n_pairs)


@dataclass(frozen=True)
class PairedTest:
    """A paired test by seed of ``reference`` against ``other`` on one metric."""

    block: str
    reference: PolicyRow
    other: PolicyRow
    metric: str
    seeds: tuple[int, ...]
    differences: tuple[float, ...]
    """``reference - other``, per paired seed."""
    p_value: float | None
    """None when too few pairs differ for any outcome to reach ``alpha`` (no test is made)."""
    alpha: float = ALPHA

    @property
    def mean_difference(self) -> float:
        return float(np.mean(self.differences)) if self.differences else float("nan")

    @property
    def nonzero_pairs(self) -> int:
        return sum(d != 0 for d in self.differences)

    def verdict(self) -> str:
        """What the test shows, in words."""
        n = len(self.seeds)
        if not n:
            return "no seed in common: no test"
        if not self.nonzero_pairs:
            return "no paired seed differs: no test"
        if self.p_value is None:
            smallest = smallest_sign_flip_p(self.nonzero_pairs)
            return (
                f"too few pairs for a test: with {self.nonzero_pairs} pairs that differ, the smallest possible "
                f"p is {smallest:.2g} >= {self.alpha}, so no outcome could show a difference"
            )
        shown = f"a difference (p < {self.alpha})" if self.p_value < self.alpha else "no difference shown"
        return f"p = {self.p_value:.3g}: {shown}"


def paired_test(
    block: str, reference: PolicyRow, other: PolicyRow, metric: str = "mean_success", alpha: float = ALPHA
) -> PairedTest:
    """
    Pair ``reference``'s and ``other``'s seeds (seed k with seed k) and test whether ``metric``
    differs between them, with :func:`sign_flip_p_value`; no p-value is computed when even the most
    extreme outcome of that many pairs could not reach ``alpha``.
    """
    ref, oth = reference.metric(metric), other.metric(metric)
    seeds = tuple(sorted(set(ref) & set(oth)))
    differences = tuple(ref[s] - oth[s] for s in seeds)
    nonzero = sum(d != 0 for d in differences)
    p_value = sign_flip_p_value(np.array(differences)) if seeds and smallest_sign_flip_p(nonzero) < alpha else None
    return PairedTest(block, reference, other, metric, seeds, differences, p_value, alpha)


def paired_tests(table: SummaryTable, reference: str, metric: str = "mean_success", alpha: float = ALPHA) -> list[PairedTest]:
    """``reference``'s comparable row against every other comparable row of the same block."""
    tests = []
    for block in table.blocks:
        comparable = [row for row in block.rows if row.comparable]
        refs = [row for row in comparable if row.group == reference]
        for ref in refs:
            tests += [paired_test(block.title, ref, row, metric, alpha) for row in comparable if row.group != reference]
    return tests


# ---------------------------------------------------------------------------------------------- formatting


def format_steps(steps: float) -> str:
    """Env steps, short: ``760k``, ``1.32M``."""
    return f"{steps / 1e6:.2f}M" if steps >= 1e6 else f"{steps / 1e3:.0f}k"


def format_mean_sem(values: list[float]) -> str:
    """``mean ± SEM`` over seeds (SEM 0 for one seed)."""
    arr = np.asarray(values, dtype=float)
    sem = arr.std(ddof=1) / np.sqrt(arr.size) if arr.size > 1 else 0.0
    return f"{arr.mean():.2f} ± {sem:.2f}"


TABLE_HEADER = (
    "method",
    "policy",
    "seeds",
    "evaluated to",
    "solved",
    "first >= 0.9",
    "relapses",
    "mean success",
    "final success",
)
"""The columns of a table row (:func:`row_cells`); :func:`columns_legend` says what they mean."""


def row_cells(row: PolicyRow) -> list[str]:
    """The cells of one row, under :data:`TABLE_HEADER`."""
    low, high = min(s.reached for s in row.seeds), max(s.reached for s in row.seeds)
    solved = row.solved
    if solved:
        steps = [s.solved_at for s in solved if s.solved_at is not None]
        first = format_steps(float(np.median(steps)))
        if len(steps) > 1:
            first += f" ({format_steps(min(steps))}-{format_steps(max(steps))})"
        below = sum(s.relapses[0] for s in solved if s.relapses is not None)
        after = sum(s.relapses[1] for s in solved if s.relapses is not None)
        relapses = f"{below}/{after}"
    else:
        first, relapses = "not solved", "-"
    return [
        row.group,
        row.policy,
        str(len(row.seeds)),
        format_steps(low) if low == high else f"{format_steps(low)}-{format_steps(high)}",
        f"{len(solved)}/{len(row.seeds)}",
        first,
        relapses,
        format_mean_sem([s.mean_success for s in row.seeds]),
        format_mean_sem([s.final_success for s in row.seeds]),
    ]


def columns_legend(level: float = SOLVED_LEVEL, window: int = 5) -> str:
    """What the columns of :func:`format_summary`'s tables mean."""
    return (
        f"solved: seeds with an evaluation of success >= {level:g}; "
        f"first >= {level:g}: the env steps of that evaluation, median (range) over the seeds that solved; "
        f"relapses: evaluations below {level:g} after it / evaluations after it, summed over those seeds; "
        "mean success: the mean of all evaluations; "
        f"final success: the mean of the last {window}; both mean ± SEM over seeds; "
        "evaluated to: each run's last evaluation (min-max over seeds), whatever the table's horizon."
    )


def format_test(test: PairedTest) -> str:
    """One paired test, in words: ``"<block>: A - B, <metric>: +0.12 over n paired seeds (A higher on k); <verdict>"``."""
    ref, other = test.reference, test.other
    if ref.policy == other.policy:
        what = f"{ref.policy}: {ref.group} - {other.group}"
    else:
        what = f"{ref.group} ({ref.policy}) - {other.group} ({other.policy})"
    what += f", {test.metric.replace('_', ' ')}"
    if not test.seeds:
        return f"{what}: {test.verdict()}"
    higher = sum(d > 0 for d in test.differences)
    unpaired = sorted({s.seed for s in (*ref.seeds, *other.seeds)} - set(test.seeds))
    left_out = f", seeds {', '.join(map(str, unpaired))} without a pair left out" if unpaired else ""
    return (
        f"{what}: {test.mean_difference:+.3f} over {len(test.seeds)} paired seeds ({ref.group} higher on {higher}"
        f"{left_out}); {test.verdict()}"
    )


def text_table(cells: list[list[str]]) -> str:
    """Rows of cells as aligned text columns (the first row is the header)."""
    widths = [max(len(row[i]) for row in cells) for i in range(len(cells[0]))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip() for row in cells)


def markdown_table(cells: list[list[str]]) -> str:
    """Rows of cells as a Markdown table (the first row is the header)."""
    lines = ["| " + " | ".join(cells[0]) + " |", "|" + "---|" * len(cells[0])]
    return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in cells[1:]])


def format_summary(table: SummaryTable, tests: list[PairedTest], markdown: bool = False) -> str:
    """
    The table's horizon, its blocks and its paired tests, as text (or Markdown); what the columns
    mean is :func:`columns_legend`.
    """

    def wrap(text: str, indent: str = "") -> str:
        return text if markdown else textwrap.fill(text, 120, initial_indent=indent, subsequent_indent=indent + "  ")

    parts = [wrap(f"Up to {table.horizon:,} env steps, the fewest any run of this table reached ({table.shortest}).")]
    for block in table.blocks:
        cells = [list(TABLE_HEADER), *(row_cells(row) for row in block.rows)]
        title = f"**{block.title}:**\n\n" if markdown else wrap(f"{block.title}:") + "\n"
        parts.append(title + (markdown_table(cells) if markdown else text_table(cells)))
    if tests:
        names = ", ".join(sorted({t.metric.replace("_", " ") for t in tests}))
        header = (
            f"Paired tests by seed (seed k against seed k) of the {names} up to {table.horizon:,} env steps: "
            f"{TEST_NAME}, alpha {tests[0].alpha}, not corrected for the {len(tests)} comparisons:"
        )
        lines = [wrap(header), *(("- " + format_test(t)) if markdown else wrap(format_test(t), "  ") for t in tests)]
        parts.append("\n".join(lines))
    return "\n\n".join(parts)


CSV_FIELDS = (
    "table",
    "block",
    "method",
    "policy",
    "seed",
    "reached",
    "horizon",
    "solved_at",
    "relapses_below",
    "relapses_after",
    "mean_success",
    "final_success",
)
"""The columns of :func:`write_summary_csv`: the figures of one seed (:class:`SeedFigures`) and where they belong."""


def write_summary_csv(tables: dict[str, SummaryTable], path: str | Path) -> Path:
    """
    The figures per seed of ``tables`` (name -> table) as CSV, one line per table, block, row and
    seed (columns :data:`CSV_FIELDS`; the relapse and ``solved_at`` cells empty where not solved).
    """
    path = Path(path)
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(CSV_FIELDS)
        for name, table in tables.items():
            for block, row in itertools.chain.from_iterable(((b, r) for r in b.rows) for b in table.blocks):
                for s in row.seeds:
                    below, after = s.relapses if s.relapses is not None else ("", "")
                    solved_at = "" if s.solved_at is None else s.solved_at
                    figures = (s.seed, s.reached, table.horizon, solved_at, below, after, f"{s.mean_success:.6g}")
                    writer.writerow([name, block.name, row.group, row.policy, *figures, f"{s.final_success:.6g}"])
    return path
