"""The accuracy table over runs: mean ± SEM over seeds per decision type, the random-legal row, skipped runs, errors."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from sb3_vlog.commands import main
from sb3_vlog.mahjong.actions import DECISION_TYPE_NAMES
from sb3_vlog.offline.accuracy import AccuracyReport
from sb3_vlog.offline.accuracy_table import accuracy_table, accuracy_table_markdown, find_offline_runs, format_accuracy_table

# records and sum of 1/|legal| per type (kyushukyuhai: none); the same validation records in every run
RECORDS = {"discard": (100, 10.0), "riichi": (10, 5.0), "chi/pon/kan": (20, 6.0), "ron/tsumo": (5, 2.0), "pass": (40, 13.0)}


def report(correct: dict[str, int]) -> dict:
    per_type = {
        name: {
            "records": RECORDS.get(name, (0, 0.0))[0],
            "correct": correct.get(name, 0),
            "random_legal": RECORDS.get(name, (0, 0.0))[1],
        }
        for name in DECISION_TYPE_NAMES
    }
    total = sum(r["records"] for r in per_type.values())
    rnd = sum(r["random_legal"] for r in per_type.values())
    return AccuracyReport("validation", total, sum(correct.values()), rnd, per_type).to_dict()


def make_run(path: Path, algo: str, objective: str, seed: int, correct: dict[str, int], best: dict | None = None) -> Path:
    path.mkdir(parents=True)
    (path / "config.json").write_text(json.dumps({"algo": algo, "objective": objective, "seed": seed}))
    best_entry = (
        {"metric": "accuracy", "step": 10, "value": 0.5, "records": 175, "path": None, "accuracy": report(best)}
        if best
        else None
    )
    (path / "result.json").write_text(json.dumps({"accuracy": report(correct), "best": best_entry}))
    return path


def test_mean_sem_over_seeds_and_the_random_legal_row(tmp_path: Path) -> None:
    make_run(tmp_path / "vlog" / "s0", "vlog", "cql", 0, {"discard": 40, "riichi": 2, "pass": 30}, best={"discard": 50})
    make_run(tmp_path / "vlog" / "s1", "vlog", "cql", 1, {"discard": 50, "riichi": 4, "pass": 30})
    make_run(tmp_path / "baseline" / "s0", "baseline", "cql", 0, {"discard": 30, "ron/tsumo": 5})
    (tmp_path / "running").mkdir()  # a run still going: config.json, no result.json
    (tmp_path / "running" / "config.json").write_text(json.dumps({"algo": "vlog", "objective": "bc", "seed": 0}))
    skipped: list[str] = []
    runs = find_offline_runs([tmp_path], skipped)
    assert len(runs) == 3 and len(skipped) == 1 and "no result.json" in skipped[0]
    table = accuracy_table(runs, skipped=skipped)
    assert table.columns == ["overall", "discard", "riichi", "chi/pon/kan", "ron/tsumo", "pass"]  # no kyushukyuhai record
    rows = {row["label"]: row for row in table.rows}
    assert rows["vlog cql"]["n"] == 2 and rows["vlog cql"]["seeds"] == [0, 1]
    mean, sem = rows["vlog cql"]["discard"]
    assert mean == pytest.approx(0.45) and sem == pytest.approx(np.std([0.4, 0.5], ddof=1) / np.sqrt(2))
    assert rows["vlog cql"]["riichi"] == pytest.approx((0.3, 0.1))
    assert rows["vlog cql"]["overall"][0] == pytest.approx((72 / 175 + 84 / 175) / 2)
    assert rows["baseline cql"]["ron/tsumo"] == (1.0, 0.0)  # one seed: SEM 0
    assert table.random_legal["riichi"] == pytest.approx(0.5) and table.random_legal["overall"] == pytest.approx(36 / 175)
    assert table.records["pass"] == 40 and table.records["overall"] == 175
    text = format_accuracy_table(table)
    assert "45.0 ± 5.0" in text and "random legal action" in text and "50.0" in text
    markdown = accuracy_table_markdown(table)
    assert markdown.startswith("| model | n | overall | discard |") and "| vlog cql | 2 | " in markdown
    best = accuracy_table(runs, model="best")
    assert [row["label"] for row in best.rows] == ["vlog cql"] and best.rows[0]["discard"] == (0.5, 0.0)
    assert len(best.skipped) == 2 and all("no best model" in line for line in best.skipped)


def test_refuses_mixed_records_and_duplicate_seeds(tmp_path: Path) -> None:
    a = make_run(tmp_path / "a", "vlog", "cql", 0, {"discard": 40})
    b = make_run(tmp_path / "b", "vlog", "cql", 0, {"discard": 41})
    with pytest.raises(ValueError, match="two runs of seed 0"):
        accuracy_table(find_offline_runs([a, b], []))
    result = json.loads((b / "result.json").read_text())
    result["accuracy"]["per_type"]["discard"]["records"] = 99
    (b / "result.json").write_text(json.dumps(result))
    with pytest.raises(ValueError, match="different validation records"):
        accuracy_table(find_offline_runs([a, b], []))
    with pytest.raises(ValueError, match="no run has a final model's accuracy report"):
        accuracy_table([])


def test_accuracy_table_and_curves_commands(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for seed in (0, 1):
        run = make_run(tmp_path / f"vlog{seed}", "vlog", "bc", seed, {"discard": 40 + 10 * seed})
        (run / "evaluations.csv").write_text("step,records,loss,accuracy\n10,175,2.0,0.3\n20,175,1.5,0.4\n")
    make_run(tmp_path / "nocurve", "baseline", "bc", 0, {"discard": 30})
    md, table_csv, figure = tmp_path / "t.md", tmp_path / "t.csv", tmp_path / "curves.png"
    assert main(["mahjong", "accuracy-table", str(tmp_path), "--markdown", str(md), "--csv", str(table_csv)]) == 0
    text = capsys.readouterr().out
    assert "vlog bc" in text and "baseline bc" in text and "45.0 ± 5.0" in text
    assert "| vlog bc | 2 |" in md.read_text()
    rows = list(csv.DictReader(table_csv.read_text().splitlines()))
    vlog = next(row for row in rows if row["model"] == "vlog bc")
    assert vlog["n"] == "2" and float(vlog["discard_mean"]) == pytest.approx(0.45)
    assert rows[-2]["model"] == "random legal action" and float(rows[-2]["riichi_mean"]) == pytest.approx(0.5)
    assert main(["mahjong", "curves", str(tmp_path), "--figure", str(figure)]) == 0
    text = capsys.readouterr().out
    assert "vlog bc: 2 run(s)" in text and "no evaluations.csv" in text and figure.stat().st_size > 0
    assert main(["mahjong", "accuracy-table", str(tmp_path / "missing")]) == 2
    assert "does not exist" in capsys.readouterr().err
