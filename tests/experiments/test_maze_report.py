"""benchmarks/maze.py --report on run directories with known curves (no training): groups, tables, figures."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from sb3_vlog import VLOGDQN, BaselineDQN
from sb3_vlog.experiments.plotting import (
    find_runs,
    load_run_model,
    maze_cell_map,
    maze_latent_map_figure,
    maze_latents,
    plot_maze_latent_map,
)
from sb3_vlog.experiments.runner import make_env

from .test_summary import fake_run

TINY = {"learning_starts": 10, "buffer_size": 1000, "policy_kwargs": {"hidden_size": 16}}


def make_runs(root: Path) -> None:
    """Main runs (VLOG, the Baseline, seeds 0-1; and AsymmetricPPO, seed 0) and a variant of VLOG."""
    for seed in (0, 1):
        fake_run(root / "main" / "vlog" / f"seed_{seed}", "vlog", seed, [0.0, 1.0, 1.0], [0.0, 0.9, 0.5], [0.0, 0.0, 1.0])
        fake_run(root / "main" / "baseline" / f"seed_{seed}", "baseline", seed, [0.0, 0.0, 0.9, 0.0])
        fake_run(root / "beta" / "vlog" / f"seed_{seed}", "vlog", seed, [0.0, 0.5], [0.0, 0.5], [0.0, 0.5])
    fake_run(root / "main" / "asym-ppo" / "seed_0", "asym-ppo", 0, [0.0, 0.0, 0.0])


def test_the_report_tables_main_methods_and_variants_by_their_names(
    tmp_path: Path, load_script, capsys: pytest.CaptureFixture[str]
) -> None:
    maze = load_script("benchmarks/maze.py")
    make_runs(tmp_path)
    out = tmp_path / "main"
    maze.report(out, 5000, variants=[tmp_path / "beta"])
    text = capsys.readouterr().out
    assert "== main methods: VLOG, Baseline ==" in text
    assert (
        "== variant AsymmetricPPO: VLOG, AsymmetricPPO ==" in text and "== variant VLOG (beta): VLOG, VLOG (beta) ==" in text
    )
    assert "Up to 60,000 env steps, the fewest any run of this table reached (VLOG seed 0)." in text  # main: 3 evaluations
    assert "Up to 40,000 env steps, the fewest any run of this table reached (VLOG (beta) seed 0)." in text
    # 2 paired seeds: no p-value, said so
    assert "epsilon-greedy: VLOG - Baseline, mean success" in text
    assert "too few pairs for a test" in " ".join(text.split())
    with open(out / "maze_tables.csv") as f:
        rows = list(csv.DictReader(f))
    assert {r["table"] for r in rows} == {"main methods", "variant AsymmetricPPO", "variant VLOG (beta)"}
    first = {(r["table"], r["method"], r["policy"], r["seed"]): r["solved_at"] for r in rows}
    assert first["main methods", "VLOG", "greedy, prior mean", "0"] == "60000"
    assert first["main methods", "VLOG", "greedy, sampled latent (authors')", "0"] == "40000"
    assert first["main methods", "Baseline", "greedy argmax", "1"] == "60000"
    assert first["variant VLOG (beta)", "VLOG (beta)", "epsilon-greedy", "1"] == ""
    assert "## variant VLOG (beta)" in (out / "maze_tables.md").read_text()
    for name in ("maze_success_main_methods.png", "maze_success_variants.png"):
        assert (out / name).stat().st_size > 1000, name
    assert "no run has a checkpoint or a saved model yet" in text
    # per seed, each run to its end: the Baseline's 0.0 after its 0.9 is a relapse
    assert "Baseline        seed 0: 60k (60k); 1/1 (1/1)" in text


def test_the_report_groups_by_directory_with_a_reference_given(
    tmp_path: Path, load_script, capsys: pytest.CaptureFixture[str]
) -> None:
    maze = load_script("benchmarks/maze.py")
    make_runs(tmp_path)
    main, others = maze.maze_groups(tmp_path, label_by="dir")
    assert sorted(main) == ["beta/vlog", "main/asym-ppo", "main/baseline", "main/vlog"] and not others
    assert maze.reference_group(main, others, None) is None  # two groups of VLOG runs: which one is not guessed
    assert maze.reference_group(main, others, "main/vlog") == "main/vlog"
    with pytest.raises(ValueError, match="--reference 'VLOG' is no group of the report"):
        maze.reference_group(main, others, "VLOG")
    # grouped by method, the two sets of VLOG runs would be mixed: refused, naming the runs
    with pytest.raises(ValueError, match="VLOG has 2 runs of seed 0"):
        maze.report(tmp_path, 5000)
    # the variants below --out are left out of its main runs
    main, others = maze.maze_groups(tmp_path, variants=[tmp_path / "beta"])
    assert list(main) == ["VLOG", "Baseline"] and list(others) == ["AsymmetricPPO", "VLOG (beta)"]
    assert {r.run_dir.parent.parent.name for r in main["VLOG"]} == {"main"}


def save_model(algo_class: type, run_dir: Path) -> None:
    model = algo_class("MultiInputPolicy", make_env("sb3_vlog/Maze-v0", {"max_episode_steps": 60}), seed=0, **TINY)
    model.save(run_dir / "model.zip")


def test_the_latent_map_draws_the_prior_and_posterior_of_the_median_seed(tmp_path: Path, load_script) -> None:
    import matplotlib.pyplot as plt

    from sb3_vlog.envs.maze import MAZE_CELLS

    maze = load_script("benchmarks/maze.py")
    for seed, top in enumerate((0.2, 0.5, 0.9)):  # mean epsilon-greedy success rising with the seed: seed 1 the median
        run = fake_run(tmp_path / "vlog" / f"seed_{seed}", "vlog", seed, [0.0, top], [0.0, top], [0.0, top])
        if seed:  # seed 0 has no model: the lower median of seeds 1 and 2 is seed 1
            save_model(VLOGDQN, run)
        save_model(BaselineDQN, fake_run(tmp_path / "baseline" / f"seed_{seed}", "baseline", seed, [0.0, top]))
    main, _ = maze.maze_groups(tmp_path)
    chosen = maze.median_runs(maze.summary_table(main), main)
    assert [(r.name, r.seed) for r in chosen] == [("VLOG", 1), ("Baseline", 1)]
    fig = maze_latent_map_figure(chosen, note=maze.MEDIAN_NOTE)
    vlog_row, baseline_row = [fig.axes[i : i + 4] for i in (0, 4)]  # the colour bars come after the 8 panels
    titles = [ax.get_title().split(" (")[0] for ax in vlog_row]
    assert titles == ["prior mean: PC1", "prior mean: PC2", "posterior mean: PC1", "posterior mean: PC2"]
    assert vlog_row[0].get_ylabel() == "VLOG\nseed 1" and baseline_row[0].get_ylabel() == "Baseline\nseed 1"
    assert [ax.get_title().split(" (")[0] for ax in baseline_row[:2]] == ["latent: PC1", "latent: PC2"]
    assert not baseline_row[2].axison  # no posterior
    # each panel shows the cell means of maze_cell_map on the model's latents, x across and y down
    model = load_run_model(chosen[0])
    for ax, posterior, k in ((vlog_row[0], False, 0), (vlog_row[3], True, 1)):
        z, dist, cells = maze_latents(model, return_cells=True, posterior=posterior)
        np.testing.assert_allclose(ax.images[0].get_array(), maze_cell_map(z, cells, dist, MAZE_CELLS.shape)[0][:, :, k].T)
    plt.close(fig)


def test_only_a_vlog_model_has_a_posterior_latent(tmp_path: Path) -> None:
    save_model(BaselineDQN, fake_run(tmp_path / "baseline" / "seed_0", "baseline", 0, [0.0]))
    (run,) = find_runs([tmp_path])
    with pytest.raises(ValueError, match="has no posterior latent"):
        maze_latents(load_run_model(run), posterior=True)
    path = plot_maze_latent_map([run], tmp_path / "map.png")  # its latent layer only
    assert path.stat().st_size > 1000


def test_an_archive_holds_no_weights_and_reports_what_the_runs_report(
    tmp_path: Path, load_script, capsys: pytest.CaptureFixture[str]
) -> None:
    from sb3_vlog.experiments.archive import archive_runs

    maze = load_script("benchmarks/maze.py")
    make_runs(tmp_path / "runs")
    src = tmp_path / "runs" / "main"
    weights = src / "vlog" / "seed_0" / "checkpoint"
    weights.mkdir()
    (weights / "replay_buffer.pkl").write_bytes(b"x" * 10_000)
    (src / "vlog" / "seed_0" / "result.json").write_text('{"wall_time_s": 7200.0}')
    with open(src / "baseline" / "seed_1" / "monitor.csv", "a") as f:  # more episodes: counts must follow
        f.write("2,40,0\n3,60,0\n")
    with pytest.raises(ValueError, match="lies inside the runs"):
        archive_runs(src, src / "archive")
    archived = archive_runs(src, tmp_path / "archive")
    assert len(archived) == 5  # VLOG and the Baseline, seeds 0-1, and AsymmetricPPO
    files = {p.relative_to(tmp_path / "archive").as_posix() for p in (tmp_path / "archive").rglob("*") if p.is_file()}
    assert "vlog/seed_0/result.json" in files and "baseline/seed_1/result.json" not in files
    assert not any("checkpoint" in f or f.endswith("monitor.csv") for f in files)
    assert maze.training_episodes(tmp_path / "archive" / "baseline" / "seed_1", 5000) == (3, 4, 5200)
    capsys.readouterr()
    maze.report(src, 5000)
    from_runs = (src / "maze_tables.csv").read_text()
    maze.report(tmp_path / "archive", 5000)
    assert (tmp_path / "archive" / "maze_tables.csv").read_text() == from_runs
    assert archive_runs(src, tmp_path / "archive") == archived  # again: the newer history replaces the old
    with pytest.raises(ValueError, match="no runs"):
        archive_runs(tmp_path / "archive" / "vlog" / "seed_0" / "nothing", tmp_path / "elsewhere")
