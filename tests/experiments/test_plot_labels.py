"""find_runs(label_by="dir"): variants of one method below one folder are separate groups in figures."""

import json
from pathlib import Path

import numpy as np
import pytest

from sb3_vlog.experiments.plotting import find_runs, plot_learning_curves


def _fake_run(run_dir: Path, algo: str, seed: int, success: float) -> None:
    run_dir.mkdir(parents=True)
    (run_dir / "config.json").write_text(json.dumps({"env_id": "sb3_vlog/Maze-v0", "algo": algo, "seed": seed}))
    successes = np.full((3, 4), success)
    np.savez(run_dir / "evaluations.npz", timesteps=np.array([1, 2, 3]), results=successes, successes=successes)


def test_label_by_dir_splits_variants_of_one_method(tmp_path: Path) -> None:
    for seed in (0, 1):
        _fake_run(tmp_path / "paper_eps" / "vlog" / f"seed_{seed}", "vlog", seed, 0.0)
        _fake_run(tmp_path / "eps12" / "vlog" / f"seed_{seed}", "vlog", seed, 1.0)
    by_algo = find_runs([tmp_path])
    assert {r.name for r in by_algo} == {"vlog"}
    by_dir = find_runs([tmp_path], label_by="dir")
    assert sorted({r.name for r in by_dir}) == ["eps12/vlog", "paper_eps/vlog"]
    assert all(r.algo == "vlog" for r in by_dir)
    assert {r.name: float(r.success_rates[-1]) for r in by_dir} == {"eps12/vlog": 1.0, "paper_eps/vlog": 0.0}
    (path,) = plot_learning_curves(by_dir, tmp_path / "plots", metric="success")
    assert path.is_file() and path.stat().st_size > 0


def test_an_unknown_grouping_is_refused(tmp_path: Path) -> None:
    _fake_run(tmp_path / "vlog" / "seed_0", "vlog", 0, 0.5)
    with pytest.raises(ValueError, match="label_by must be 'algo' or 'dir'"):
        find_runs([tmp_path], label_by="seed")


@pytest.mark.parametrize("broken", ["evaluations.npz", "config.json"])
def test_plot_names_and_skips_a_broken_run_and_draws_the_rest(
    broken: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from sb3_vlog.commands import main

    runs = tmp_path / "runs"
    for seed in (0, 1, 2):
        _fake_run(runs / "vlog" / f"seed_{seed}", "vlog", seed, 0.5)
    bad = runs / "vlog" / "seed_1" / broken
    bad.write_bytes(bad.read_bytes()[: len(bad.read_bytes()) // 2])  # a half-downloaded copy
    with pytest.raises(ValueError, match=f"{bad} cannot be read"):
        find_runs([runs])  # the Python API refuses it by name
    skipped: list[str] = []
    assert sorted(r.seed for r in find_runs([runs], skipped=skipped)) == [0, 2]
    assert len(skipped) == 1 and skipped[0].startswith(f"{bad.parent}: {bad} cannot be read")
    assert main(["plot", str(runs), "--out", str(tmp_path / "plots")]) == 0
    captured = capsys.readouterr()
    assert f"skipped {bad.parent}: {bad} cannot be read" in captured.err
    assert "1 run(s) skipped, 2 drawn" in captured.err
    (png,) = [Path(line) for line in captured.out.splitlines() if line.strip()]
    assert png.is_file() and png.stat().st_size > 0
