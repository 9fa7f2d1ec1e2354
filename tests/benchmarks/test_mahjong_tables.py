"""benchmarks/mahjong_tables.py: the study's plan, its commands, and a tiny study end to end."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest


def test_plan_and_commands(load_script, tmp_path: Path) -> None:
    bench = load_script("benchmarks/mahjong_tables.py")
    runs = bench.plan(["bc", "cql"], [0, 1, 2], [0])
    names = [r.name for r in runs]
    assert len(names) == len(set(names)) == 2 * (2 * 3 + 2) + 1  # VLOG, Baseline x3; Oracle, Suphx x1; OPD (CQL)
    assert names[-1] == "opd_cql_s0" and runs[-1].teacher.name == "oracle_cql_s0"
    assert names.index("oracle_cql_s0") < names.index("opd_cql_s0")
    args = argparse.Namespace(
        out=tmp_path, dataset=tmp_path / "ds", steps=100, eval_freq=10, eval_records=0, early_stop_patience=5,
        hp=["batch_size=32"], device="cpu", threads=1,
    )  # fmt: skip
    opd = bench.train_command(args, runs[-1])
    assert opd[opd.index("--teacher") + 1] == str(tmp_path / "oracle_cql_s0" / "model.zip")  # no best model kept
    assert opd[opd.index("--checkpoint-freq") + 1] == "10" and "--overwrite" not in opd
    (tmp_path / "oracle_cql_s0").mkdir()
    (tmp_path / "oracle_cql_s0" / "best_model.zip").write_bytes(b"")
    opd = bench.train_command(args, runs[-1])
    assert opd[opd.index("--teacher") + 1] == str(tmp_path / "oracle_cql_s0" / "best_model.zip")
    vlog = bench.Run("vlog", "bc", 0)
    (tmp_path / vlog.name).mkdir()
    assert bench.train_command(args, vlog)[-1] == "--overwrite"  # killed before its first checkpoint: start again
    (tmp_path / vlog.name / "checkpoint").mkdir()
    (tmp_path / vlog.name / "checkpoint" / "state.pkl").write_bytes(b"")
    cmd = bench.train_command(args, vlog)
    assert cmd[:5] == ["sb3-vlog", "mahjong", "train", "--resume", str(tmp_path / vlog.name)] and "--algo" not in cmd
    assert bench.table2_methods("cql") == ["oracle", "suphx", "opd", "vlog"]
    assert "opd" not in bench.table2_methods("bc")


def test_methods_restrict_the_runs_and_the_tables(load_script, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bench = load_script("benchmarks/mahjong_tables.py")
    runs = bench.plan(["cql"], [0, 1, 2], [0], ["vlog", "baseline"])
    assert [r.name for r in runs] == [f"{a}_cql_s{s}" for a in ("vlog", "baseline") for s in (0, 1, 2)]
    assert [r.name for r in bench.plan(["bc", "cql"], [0], [0], ["opd"])] == ["opd_cql_s0"]
    args = bench.build_parser().parse_args(
        ["--dataset", str(tmp_path), "--out", str(tmp_path), "--objectives", "cql", "--methods", "vlog", "baseline"]
    )
    assert args.methods == ["vlog", "baseline"]
    cmds = bench.table_commands(args, runs)
    kinds = [cmd[2] for cmd in cmds]
    assert kinds == ["accuracy-table", "accuracy-table", "curves", "table1"]
    table1 = cmds[-1]
    assert table1.count("--tested") == 1 and len(table1[table1.index("--tested") + 1 : table1.index("--reference")]) == 3
    assert "Table 2 CQL skipped: it needs Oracle, Suphx, OPD, VLOG in --methods" in capsys.readouterr().out
    cmds = bench.table_commands(args, bench.plan(["cql"], [0], [0], ["vlog", "oracle", "suphx", "opd"]))
    assert [cmd[2] for cmd in cmds][3:] == ["table2"]  # no Baseline: no Table 1
    assert "Table 1 CQL skipped" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        bench.build_parser().parse_args(["--dataset", "d", "--out", "o", "--methods", "dqn"])


def test_tiny_study(load_script, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from sb3_vlog.mahjong.selfplay import generate_selfplay_dataset

    bench = load_script("benchmarks/mahjong_tables.py")
    dataset = tmp_path / "ds"
    generate_selfplay_dataset(dataset, n_games=3, hands_per_game=2, seed=3, validation_fraction=0.34)
    out = tmp_path / "study"
    args = [
        "--dataset", str(dataset), "--out", str(out), "--objectives", "bc", "--seeds", "0", "--steps", "4",
        "--eval-freq", "2", "--hp", "batch_size=32", "policy_kwargs.hidden_size=32", "--jobs", "2",
        "--table1-deals", "1", "--table2-deals", "1", "--hands", "1",
    ]  # fmt: skip
    assert bench.main(args) == 0, capsys.readouterr().err
    printed = capsys.readouterr().out
    assert "0 of 4 runs finished; training 4" in printed
    for name in ("vlog_bc_s0", "baseline_bc_s0", "oracle_bc_s0", "suphx_bc_s0"):
        assert (out / name / "best_model.zip").is_file() and (out / name / "result.json").is_file()
        assert f"{name} finished" in printed
    for path in ("accuracy_best.md", "accuracy_final.csv", "curves.png", "table1_bc/table1.md", "table2_bc/table2.md"):
        assert (out / path).is_file(), path
    assert "6 matches" in printed and "24 matches" in printed  # 1 deal in 6 seatings (Table 1) and 24 (Table 2)
    # run again: nothing to train, the tables again
    assert bench.main([*args, "--stage", "train"]) == 0
    assert "4 of 4 runs finished; training 0" in capsys.readouterr().out
