"""The maze report's numbers (sb3_vlog.experiments.summary) and figures, on run directories with known curves."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from sb3_vlog.experiments.plotting import find_runs, maze_cell_map, moving_average, success_panels_figure
from sb3_vlog.experiments.summary import (
    EPSILON,
    GREEDY_ARGMAX,
    GREEDY_PRIOR_MEAN,
    GREEDY_SAMPLED,
    check_one_run_per_seed,
    first_success,
    paired_test,
    paired_tests,
    relapse_counts,
    seed_figures,
    sign_flip_p_value,
    smallest_sign_flip_p,
    summary_table,
    write_summary_csv,
)

EVERY = 20_000


def episodes(rates: list[float]) -> np.ndarray:
    """10 evaluation episodes per evaluation whose success rates are ``rates`` (multiples of 0.1)."""
    hits = np.round(np.asarray(rates) * 10).astype(int)
    return (np.arange(10)[None, :] < hits[:, None]).astype(float)


def fake_run(
    run_dir: Path,
    algo: str,
    seed: int,
    greedy: list[float],
    eps: list[float] | None = None,
    prior_mean: list[float] | None = None,
) -> Path:
    """
    A maze run directory with these success rates per evaluation (one every 20,000 env steps); a
    run with ``prior_mean`` samples its latent when greedy (``deterministic_latent="sample"``).
    """
    run_dir.mkdir(parents=True)
    hyperparams = {"policy_kwargs": {"deterministic_latent": "sample"}} if prior_mean is not None else {}
    config = {"env_id": "sb3_vlog/Maze-v0", "algo": algo, "seed": seed, "hyperparams": hyperparams}
    (run_dir / "config.json").write_text(json.dumps(config))
    arrays = {
        "timesteps": EVERY * np.arange(1, len(greedy) + 1),
        "results": episodes(greedy),
        "successes": episodes(greedy),
        "eps_successes": episodes(eps if eps is not None else greedy),
    }
    if prior_mean is not None:
        arrays["mean_successes"] = episodes(prior_mean)
    np.savez(run_dir / "evaluations.npz", **arrays)
    (run_dir / "monitor.csv").write_text('#{"t_start": 0}\nr,l,t\n1,100,0\n-5,5000,0\n')
    return run_dir


def grouped(root: Path) -> dict[str, list]:
    groups: dict[str, list] = {}
    for run in sorted(find_runs([root]), key=lambda r: (r.algo != "vlog", r.seed)):  # VLOG first
        groups.setdefault({"vlog": "VLOG", "baseline": "Baseline"}[run.algo], []).append(run)
    return groups


def test_first_success_and_relapses_count_from_the_first_evaluation_at_the_level() -> None:
    rates = np.array([0.0, 0.5, 0.9, 1.0, 0.3, 1.0, 0.8])
    assert first_success(rates) == 2
    assert relapse_counts(rates) == (2, 4)  # after 0.9: 1.0, 0.3, 1.0, 0.8 -> 0.3 and 0.8 below
    assert relapse_counts(np.array([0.0, 1.0])) == (0, 0)
    assert first_success(np.array([0.0, 0.8])) is None and relapse_counts(np.array([0.8])) is None


def test_seed_figures_read_only_the_evaluations_up_to_the_horizon() -> None:
    steps = EVERY * np.arange(1, 9)
    rates = np.array([0.0, 0.5, 0.9, 1.0, 0.3, 1.0, 0.8, 0.0])
    figures = seed_figures(3, steps, rates, horizon=7 * EVERY, window=2)
    assert figures.seed == 3 and figures.reached == 8 * EVERY  # the whole run's reach
    assert figures.solved_at == 3 * EVERY
    assert figures.relapses == (2, 4)  # the last evaluation, past the horizon, is not counted
    assert figures.mean_success == pytest.approx(4.5 / 7)
    assert figures.final_success == pytest.approx(0.9)  # the mean of the last 2 up to the horizon: 1.0, 0.8
    # the final success is the last point of the smoothed curve the figures draw
    assert figures.final_success == pytest.approx(moving_average(rates[:7], 2)[-1])
    with pytest.raises(ValueError, match="no evaluation at or before"):
        seed_figures(0, steps, rates, horizon=EVERY - 1, window=2)


def test_moving_average_is_trailing_and_uses_the_points_there_are() -> None:
    np.testing.assert_allclose(moving_average(np.array([1.0, 2.0, 3.0, 4.0]), 2), [1.0, 1.5, 2.5, 3.5])
    np.testing.assert_allclose(moving_average(np.array([1.0, 2.0, 6.0]), 5), [1.0, 1.5, 3.0])
    np.testing.assert_allclose(moving_average(np.array([0.2, 0.4]), 1), [0.2, 0.4])
    with pytest.raises(ValueError, match="at least 1 evaluation"):
        moving_average(np.array([1.0]), 0)


def make_two_methods(root: Path) -> None:
    """VLOG (3 seeds, greedy on a prior sample, prior mean evaluated) and the Baseline (3 seeds, seed 2 never solves)."""
    vlog = {
        0: ([0.0, 0.9, 1.0, 0.5, 1.0], [0.0, 1.0, 0.8, 0.7, 1.0], [0.0, 0.5, 1.0, 1.0, 1.0]),
        1: ([0.0, 0.0, 0.9, 0.9, 1.0], [0.0, 0.0, 1.0, 1.0, 1.0], [0.0, 0.0, 0.0, 0.9, 1.0]),
        2: ([0.0, 1.0, 1.0, 1.0, 1.0, 0.0], [0.2, 0.9, 0.9, 0.9, 0.9, 0.0], [0.0, 1.0, 1.0, 1.0, 1.0, 0.0]),
    }
    for seed, (greedy, eps, mean) in vlog.items():
        fake_run(root / "vlog" / f"seed_{seed}", "vlog", seed, greedy, eps, mean)
    baseline = {0: [0.0, 0.0, 0.0, 1.0, 0.2], 1: [0.0, 0.0, 0.9, 0.0, 0.0], 2: [0.0, 0.1, 0.0, 0.2, 0.5]}
    for seed, greedy in baseline.items():
        fake_run(root / "baseline" / f"seed_{seed}", "baseline", seed, greedy)


def test_the_table_has_the_known_numbers_of_each_method_and_policy(tmp_path: Path) -> None:
    make_two_methods(tmp_path)
    table = summary_table(grouped(tmp_path), window=2)
    assert table.horizon == 5 * EVERY  # VLOG seed 2 reached 6 evaluations; every other run 5
    assert table.shortest in {f"{g} seed {s}" for g in ("VLOG", "Baseline") for s in (0, 1)}
    eps, greedy = table.blocks
    assert [(r.group, r.policy) for r in eps.rows] == [("VLOG", EPSILON), ("Baseline", EPSILON)]
    assert [(r.group, r.policy, r.comparable) for r in greedy.rows] == [
        ("VLOG", GREEDY_PRIOR_MEAN, True),
        ("Baseline", GREEDY_ARGMAX, True),
        ("VLOG", GREEDY_SAMPLED, False),
    ]
    prior_mean, argmax, sampled = greedy.rows
    assert [s.solved_at for s in prior_mean.seeds] == [3 * EVERY, 4 * EVERY, 2 * EVERY]
    assert [s.relapses for s in prior_mean.seeds] == [(0, 2), (0, 1), (0, 3)]  # seed 2's 0.0 is past the horizon
    assert [s.solved_at for s in sampled.seeds] == [2 * EVERY, 3 * EVERY, 2 * EVERY]
    assert [s.relapses for s in sampled.seeds] == [(1, 3), (0, 2), (0, 3)]
    assert [s.solved_at for s in argmax.seeds] == [4 * EVERY, 3 * EVERY, None]
    assert len(argmax.solved) == 2
    assert [s.relapses for s in argmax.seeds] == [(1, 1), (2, 2), None]
    assert [s.mean_success for s in argmax.seeds] == pytest.approx([0.24, 0.18, 0.16])
    assert [s.final_success for s in argmax.seeds] == pytest.approx([0.6, 0.0, 0.35])
    assert [s.relapses for s in eps.rows[0].seeds] == [(2, 3), (0, 2), (0, 3)]


def test_the_text_table_reads_first_success_solved_and_relapses(tmp_path: Path) -> None:
    from sb3_vlog.experiments.summary import format_summary, row_cells

    make_two_methods(tmp_path)
    table = summary_table(grouped(tmp_path), window=2)
    argmax = table.blocks[1].rows[1]
    # seeds, evaluated to, solved, first >= 0.9 median (range) over the seeds that solved, relapses summed
    assert row_cells(argmax) == [
        "Baseline",
        GREEDY_ARGMAX,
        "3",
        "100k",
        "2/3",
        "70k (60k-80k)",
        "3/3",
        "0.19 ± 0.02",
        "0.32 ± 0.17",
    ]
    assert row_cells(table.blocks[1].rows[0])[3:7] == ["100k-120k", "3/3", "60k (40k-80k)", "0/6"]
    text = " ".join(format_summary(table, paired_tests(table, "VLOG")).split())  # unwrapped
    assert "Up to 100,000 env steps" in text and "not solved" not in text
    assert "too few pairs for a test: with 3 pairs that differ, the smallest possible p is 0.25" in text


def test_sign_flip_p_value_matches_a_hand_count() -> None:
    # d = (1, 2, 3, 4, 5, -1), sum 14; flipping the signs of a subset S gives 14 - 2 * sum(S), as far
    # from 0 as 14 when sum(S) <= 0 ({}, {-1}, {1, -1}) or sum(S) >= 14 (their complements): 6 of 64
    assert sign_flip_p_value(np.array([1.0, 2.0, 3.0, 4.0, 5.0, -1.0])) == pytest.approx(6 / 64)
    # every difference positive: only the observed signs and their mirror are as extreme
    assert sign_flip_p_value(np.array([0.1, 0.3, 0.2, 0.5, 0.4, 0.6])) == pytest.approx(2 / 64)
    assert sign_flip_p_value(np.array([0.0, 0.0])) == 1.0
    assert smallest_sign_flip_p(5) == pytest.approx(1 / 16) and smallest_sign_flip_p(6) == pytest.approx(1 / 32)
    with pytest.raises(ValueError, match="1 to 20 differences"):
        sign_flip_p_value(np.zeros(21))


def test_sign_flip_p_value_is_scipys_exact_paired_permutation_test() -> None:
    stats = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(0)
    for n in (6, 8):
        a, b = rng.random(n), rng.random(n)
        exact = stats.permutation_test(
            (a, b), lambda x, y: np.mean(x - y), permutation_type="samples", n_resamples=np.inf, alternative="two-sided"
        )
        assert sign_flip_p_value(a - b) == pytest.approx(exact.pvalue)


def eight_seeds(root: Path, vlog_gain: list[float]) -> dict[str, list]:
    """VLOG and the Baseline over seeds 0-7, VLOG's epsilon-greedy success higher by ``vlog_gain[k]`` on seed k."""
    for seed, gain in enumerate(vlog_gain):
        base = [0.3, 0.5, 0.6]
        fake_run(root / "baseline" / f"seed_{seed}", "baseline", seed, base)
        fake_run(root / "vlog" / f"seed_{seed}", "vlog", seed, base, [round(r + gain, 1) for r in base], base)
    return grouped(root)


def test_paired_tests_pair_seed_k_with_seed_k_and_say_what_they_show(tmp_path: Path) -> None:
    # VLOG higher on all 8 seeds: p = 2 / 2^8
    table = summary_table(eight_seeds(tmp_path / "a", [0.1, 0.2, 0.1, 0.3, 0.2, 0.1, 0.4, 0.1]))
    eps_test, greedy_test = paired_tests(table, "VLOG")
    assert (eps_test.reference.policy, eps_test.other.policy) == (EPSILON, EPSILON)
    assert (greedy_test.reference.policy, greedy_test.other.policy) == (GREEDY_PRIOR_MEAN, GREEDY_ARGMAX)
    assert eps_test.seeds == tuple(range(8))
    assert eps_test.differences == pytest.approx((0.1, 0.2, 0.1, 0.3, 0.2, 0.1, 0.4, 0.1))
    assert eps_test.p_value == pytest.approx(2 / 256)
    assert eps_test.verdict() == "p = 0.00781: a difference (p < 0.05)"
    assert greedy_test.p_value is None and greedy_test.verdict() == "no paired seed differs: no test"  # equal curves
    # mixed signs
    table = summary_table(eight_seeds(tmp_path / "b", [0.1, -0.1, 0.2, -0.2, 0.1, -0.1, 0.1, 0.0]))
    eps_test = paired_tests(table, "VLOG")[0]
    assert eps_test.p_value is not None and eps_test.p_value >= 0.05
    assert eps_test.verdict().endswith("no difference shown")


def test_two_paired_seeds_give_no_p_value(tmp_path: Path) -> None:
    groups = eight_seeds(tmp_path, [0.1, 0.2])
    table = summary_table(groups)
    test = paired_test("eps", table.blocks[0].rows[0], table.blocks[0].rows[1])
    assert test.reference.group == "VLOG" and test.seeds == (0, 1) and test.p_value is None
    assert "smallest possible p is 0.5 >= 0.05" in test.verdict()


def test_a_group_with_two_runs_of_one_seed_is_refused(tmp_path: Path) -> None:
    fake_run(tmp_path / "a" / "vlog" / "seed_0", "vlog", 0, [0.0])
    fake_run(tmp_path / "b" / "vlog" / "seed_0", "vlog", 0, [1.0])
    with pytest.raises(ValueError, match="VLOG has 2 runs of seed 0"):
        check_one_run_per_seed({"VLOG": find_runs([tmp_path])})


def test_the_csv_has_one_line_per_table_block_row_and_seed(tmp_path: Path) -> None:
    import csv

    make_two_methods(tmp_path / "runs")
    table = summary_table(grouped(tmp_path / "runs"), window=2)
    path = write_summary_csv({"main": table}, tmp_path / "t.csv")
    with open(path) as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 3 * 5  # 5 rows of 3 seeds
    never = next(r for r in rows if r["method"] == "Baseline" and r["policy"] == GREEDY_ARGMAX and r["seed"] == "2")
    assert never["solved_at"] == "" and never["relapses_below"] == "" and never["horizon"] == str(5 * EVERY)


def test_the_success_figure_names_the_methods_in_its_legends(tmp_path: Path) -> None:
    import matplotlib.pyplot as plt

    make_two_methods(tmp_path)
    groups = grouped(tmp_path)
    fig = success_panels_figure(groups, window=2)
    greedy, eps = fig.axes[:2]
    assert greedy.get_title() == "greedy" and eps.get_title() == "epsilon-greedy"
    assert greedy.get_legend_handles_labels()[1] == ["VLOG (n=3)", "VLOG, prior mean (n=3)", "Baseline (n=3)"]
    assert eps.get_legend_handles_labels()[1] == ["VLOG (n=3)", "Baseline (n=3)"]
    # the Baseline's line: the mean over seeds of each seed's curve smoothed over 2 evaluations
    line = next(line for line in eps.get_lines() if line.get_label() == "Baseline (n=3)")
    expected = np.mean([moving_average(r.eps_success_rates, 2) for r in groups["Baseline"]], axis=0)
    np.testing.assert_allclose(line.get_ydata(), expected)
    np.testing.assert_array_equal(line.get_xdata(), EVERY * np.arange(1, 6))
    assert "moving average over 2 evaluations (40,000 env steps)" in fig.get_supxlabel().replace("\n", " ")
    plt.close(fig)


def test_the_latent_map_is_each_cells_mean_score_on_the_principal_components() -> None:
    rng = np.random.default_rng(1)
    cells = np.array([(0, 0), (1, 0), (0, 1), (1, 1), (0, 0), (1, 0), (0, 1), (1, 1), (0, 0)])
    distances = np.array([3, 2, 2, 0, 3, 2, 2, 0, 3])
    z = rng.normal(size=(len(cells), 4)) + distances[:, None] * np.array([1.0, -0.5, 0.2, 0.0])
    scores, explained = maze_cell_map(z, cells, distances, (2, 3))
    # by hand: the eigenvectors of the covariance, signed so that the scores grow with the distance
    centered = z - z.mean(axis=0)
    values, vectors = np.linalg.eigh(centered.T @ centered)
    top = vectors[:, ::-1][:, :2]
    by_hand = centered @ top
    by_hand *= np.sign((distances - distances.mean()) @ by_hand)
    for x, y in {(0, 0), (1, 0), (0, 1), (1, 1)}:
        here = (cells[:, 0] == x) & (cells[:, 1] == y)
        np.testing.assert_allclose(scores[x, y], by_hand[here].mean(axis=0), atol=1e-10)
    assert np.isnan(scores[0, 2]).all() and np.isnan(scores[1, 2]).all()  # cells without a reading
    np.testing.assert_allclose(explained, values[::-1][:2] / values.sum())
