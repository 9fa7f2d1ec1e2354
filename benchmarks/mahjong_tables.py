"""Offline Mahjong, the paper's Tables 1 and 2 end to end: the training runs, then the held-out
accuracy, the validation curves and the two arena tables, each from the runs' best models.

The runs, every one ``sb3-vlog mahjong train`` with periodic evaluation, the best model kept by
validation accuracy, early stopping and checkpoints (so a killed run goes on with ``--resume``
where it stopped):

- for each objective of ``--objectives`` (BC and CQL): VLOG and the Baseline for every seed of
  ``--seeds``, the Oracle method and the Suphx-style method for ``--oracle-seeds``;
- with CQL, the OPD-style method for ``--oracle-seeds``, distilled from the Oracle CQL run of the
  same seed (so it starts once that run has finished).

``--jobs`` runs train at a time, one process of ``--threads`` torch threads each, each writing
``logs/<run>.log``; a finished run (``result.json``) is skipped, an interrupted one resumed from
its checkpoint, so running the same command again continues the study. Then, with the best
models (``best_model.zip``):

- ``accuracy_best.md`` / ``.csv`` and ``accuracy_final.md`` / ``.csv``: held-out accuracy per
  decision type of the best and the final models, mean ± SEM over seeds (``sb3-vlog mahjong
  accuracy-table``; the best model was chosen on those records, so its figure is optimistic),
  and ``curves.png`` (``sb3-vlog mahjong curves``);
- Table 1 per objective (``table1_<objective>/``): VLOG x2 against the Baseline x2, every
  pairing of their seeds, each of ``--table1-deals`` deals in its 6 seatings
  (``sb3-vlog mahjong table1``);
- Table 2 per objective (``table2_<objective>/``): four methods at one table, table k seating
  seed k of each, each of ``--table2-deals`` deals in its 24 seatings
  (``sb3-vlog mahjong table2``): with CQL the paper's Oracle, Suphx-style, OPD-style and VLOG;
  with BC (which OPD does not use) the Baseline in OPD's place.

Each step prints the command it runs, so the study can be redone by hand. ``--stage train``
trains only, ``--stage tables`` only makes the tables (every run must have finished);
``--methods`` keeps only some methods' runs and the tables that need no other.

    python benchmarks/mahjong_tables.py --dataset tenhou_ds --out runs/mahjong --jobs 2
    python benchmarks/mahjong_tables.py --dataset tenhou_ds --out runs/mahjong --jobs 2 \\
        --steps 2000000 --hp precision=bf16 --device cuda     # nearer the paper's budget
"""

from __future__ import annotations

import argparse
import shlex
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import NamedTuple

from sb3_vlog.commands.parsing import (
    CommandParser,
    SeedsAction,
    add_device,
    add_jobs,
    add_seeds,
    add_threads,
    positive_int,
    seed_list,
)

DEFAULT_HP = ("batch_size=256", "policy_kwargs.hidden_size=512")
"""The study's size (docs/mahjong.md, "The budget of the Table 1 runs"): half the paper's width, a quarter of its batch."""

NAMES = {"vlog": "VLOG", "baseline": "Baseline", "oracle": "Oracle", "suphx": "Suphx", "opd": "OPD"}
"""The methods' names in the tables."""


class Run(NamedTuple):
    """One training run of the study."""

    algo: str
    objective: str
    seed: int

    @property
    def name(self) -> str:
        return f"{self.algo}_{self.objective}_s{self.seed}"

    @property
    def teacher(self) -> Run | None:
        """The run an OPD-style student distils from (the Oracle of the same seed, CQL)."""
        return Run("oracle", "cql", self.seed) if self.algo == "opd" else None


def plan(objectives: list[str], seeds: list[int], oracle_seeds: list[int], methods: list[str] | None = None) -> list[Run]:
    """Every run of the study (of ``methods`` only, when given), teachers before their students."""
    runs = []
    for objective in objectives:
        runs += [Run(algo, objective, seed) for algo in ("vlog", "baseline") for seed in seeds]
        runs += [Run(algo, objective, seed) for algo in ("oracle", "suphx") for seed in oracle_seeds]
    if "cql" in objectives:
        runs += [Run("opd", "cql", seed) for seed in oracle_seeds]
    return [run for run in runs if methods is None or run.algo in methods]


def best_model(out: Path, run: Run) -> Path:
    """A finished run's best model (its final model when it kept none)."""
    best = out / run.name / "best_model.zip"
    return best if best.is_file() else out / run.name / "model.zip"


def finished(out: Path, run: Run) -> bool:
    return (out / run.name / "result.json").is_file()


def train_command(args: argparse.Namespace, run: Run) -> list[str]:
    """The command that trains ``run``, or continues it from its checkpoint."""
    run_dir = args.out / run.name
    prefix = ["sb3-vlog", "mahjong", "train"]
    common = ["--threads", str(args.threads), "--device", args.device, "--no-progress"]
    if (run_dir / "checkpoint" / "state.pkl").is_file():
        return [*prefix, "--resume", str(run_dir), *common]
    cmd = [
        *prefix, "--dataset", str(args.dataset), "--algo", run.algo, "--objective", run.objective,
        "--steps", str(args.steps), "--seed", str(run.seed), "--out", str(run_dir),
        "--eval-freq", str(args.eval_freq), "--eval-records", str(args.eval_records), "--best-metric", "accuracy",
        "--early-stop-patience", str(args.early_stop_patience), "--checkpoint-freq", str(args.eval_freq),
        *common,
    ]  # fmt: skip
    if run.teacher is not None:
        cmd += ["--teacher", str(best_model(args.out, run.teacher))]
    if args.hp:
        cmd += ["--hp", *args.hp]
    if run_dir.exists():  # started but killed before its first checkpoint: start it again
        cmd.append("--overwrite")
    return cmd


def run_logged(cmd: list[str], log: Path) -> int:
    """Run ``cmd`` (``sb3-vlog`` is this Python's), its output appended to ``log``."""
    if cmd[0] == "sb3-vlog":
        cmd = [sys.executable, "-m", "sb3_vlog.commands", *cmd[1:]]
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "a") as f:
        f.write(f"\n$ {shlex.join(cmd)}\n")
        f.flush()
        return subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, check=False).returncode


def train(args: argparse.Namespace, runs: list[Run]) -> list[str]:
    """Train every unfinished run, ``--jobs`` at a time; a student waits for its teacher. Returns the failures."""
    failures: list[str] = []
    todo = [run for run in runs if not finished(args.out, run)]
    print(f"{len(runs) - len(todo)} of {len(runs)} runs finished; training {len(todo)}", flush=True)

    def one(run: Run) -> None:
        cmd = train_command(args, run)
        print(f"[{time.strftime('%H:%M:%S')}] {run.name}: {shlex.join(cmd)}", flush=True)
        rc = run_logged(cmd, args.out / "logs" / f"{run.name}.log")
        state = "finished" if rc == 0 and finished(args.out, run) else f"failed (exit status {rc})"
        if state != "finished":
            failures.append(f"{run.name} {state}: see {args.out / 'logs' / (run.name + '.log')}")
        print(f"[{time.strftime('%H:%M:%S')}] {run.name} {state}", flush=True)

    waves = [[r for r in todo if r.teacher is None], [r for r in todo if r.teacher is not None]]
    for wave in waves:
        ready = [r for r in wave if r.teacher is None or finished(args.out, r.teacher)]
        for r in wave:
            if r not in ready:
                failures.append(f"{r.name} not started: its teacher {r.teacher.name if r.teacher else ''} has not finished")
        with ThreadPoolExecutor(max_workers=args.jobs) as pool:
            list(pool.map(one, ready))
    return failures


def table2_methods(objective: str) -> list[str]:
    """The four methods at the Table 2 table of an objective."""
    return ["oracle", "suphx", "opd", "vlog"] if objective == "cql" else ["oracle", "suphx", "baseline", "vlog"]


def table_commands(args: argparse.Namespace, runs: list[Run]) -> list[list[str]]:
    """The commands of the accuracy table, the curves and Tables 1 and 2."""
    out = args.out
    run_dirs = [str(out / r.name) for r in runs]
    arena = ["--hands", str(args.hands), "--jobs", str(args.jobs), "--seed", str(args.arena_seed), "--no-progress"]
    cmds = [
        ["sb3-vlog", "mahjong", "accuracy-table", *run_dirs, "--model", which, "--markdown",
         str(out / f"accuracy_{which}.md"), "--csv", str(out / f"accuracy_{which}.csv")]
        for which in ("best", "final")
    ]  # fmt: skip
    cmds.append(["sb3-vlog", "mahjong", "curves", *run_dirs, "--figure", str(out / "curves.png")])
    for objective in args.objectives:
        models = {
            algo: [str(best_model(out, r)) for r in runs if r.algo == algo and r.objective == objective] for algo in NAMES
        }
        if not (models["vlog"] and models["baseline"]):
            print(f"Table 1 {objective.upper()} skipped: it needs VLOG and the Baseline in --methods", flush=True)
        else:
            cmds.append(
                ["sb3-vlog", "mahjong", "table1", "--tested", *models["vlog"], "--reference", *models["baseline"],
                 "--tested-name", f"VLOG {objective.upper()}", "--reference-name", f"Baseline {objective.upper()}",
                 "--deals", str(args.table1_deals), "--out", str(out / f"table1_{objective}"), *arena]
            )  # fmt: skip
        four = table2_methods(objective)
        n = min(len(models[algo]) for algo in four)
        if n == 0:
            names = ", ".join(NAMES[algo] for algo in four)
            print(f"Table 2 {objective.upper()} skipped: it needs {names} in --methods", flush=True)
            continue
        methods = [part for algo in four for part in ("--method", f"{NAMES[algo]} {objective.upper()}", *models[algo][:n])]
        cmds.append(
            ["sb3-vlog", "mahjong", "table2", *methods, "--deals", str(args.table2_deals),
             "--out", str(out / f"table2_{objective}"), *arena]
        )  # fmt: skip
    return cmds


def tables(args: argparse.Namespace, runs: list[Run]) -> list[str]:
    """Make the tables and figures of the finished study; returns the failures."""
    missing = [r.name for r in runs if not finished(args.out, r)]
    if missing:
        return [f"the tables need every run finished; not finished: {', '.join(missing)}"]
    failures = []
    for cmd in table_commands(args, runs):
        name = cmd[2] + (f"_{cmd[cmd.index('--model') + 1]}" if "--model" in cmd else "")
        print(f"[{time.strftime('%H:%M:%S')}] {shlex.join(cmd)}", flush=True)
        log = args.out / "logs" / f"{name}.log"
        before = log.stat().st_size if log.exists() else 0
        rc = run_logged(cmd, log)
        with open(log) as f:
            f.seek(before)
            print(f.read(), end="", flush=True)
        if rc != 0:
            failures.append(f"{name} failed (exit status {rc}): see {log}")
    return failures


def build_parser() -> argparse.ArgumentParser:
    parser = CommandParser(
        prog="python benchmarks/mahjong_tables.py",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--dataset", type=Path, required=True, metavar="DIR", help="dataset (sb3-vlog mahjong build-dataset)")
    parser.add_argument(
        "--out", type=Path, required=True, metavar="DIR", help="directory of the runs, the logs and the tables"
    )
    parser.add_argument("--objectives", nargs="+", choices=["bc", "cql"], default=["bc", "cql"])
    add_seeds(parser, [0, 1, 2], what="seeds of VLOG and the Baseline")
    parser.add_argument(
        "--oracle-seeds",
        nargs="+",
        type=seed_list,
        action=SeedsAction,
        default=[0],
        metavar="SEED",
        help="seeds of the Oracle, Suphx-style and OPD-style methods",
    )
    parser.add_argument(
        "--methods",
        nargs="+",
        choices=list(NAMES),
        default=list(NAMES),
        metavar="METHOD",
        help=f"train and tabulate only these methods ({', '.join(NAMES)}); a table that needs another is skipped",
    )
    parser.add_argument(
        "--steps", type=positive_int, default=20_000, help="gradient steps per run, the ceiling of early stopping"
    )
    parser.add_argument(
        "--eval-freq", type=positive_int, default=1000, help="gradient steps between evaluations and checkpoints"
    )
    parser.add_argument("--eval-records", type=int, default=0, help="validation records per evaluation (0: all)")
    parser.add_argument("--early-stop-patience", type=int, default=5, help="evaluations without improvement (0: never stop)")
    parser.add_argument("--hp", nargs="*", default=list(DEFAULT_HP), metavar="KEY=VALUE", help="overrides of every run")
    add_device(parser, what="torch device of the training")
    add_threads(parser, what="each training process")
    add_jobs(parser, 2, what="training runs at a time, and arena processes")
    parser.add_argument("--table1-deals", type=positive_int, default=38, help="deals per Table 1 pairing (6 matches each)")
    parser.add_argument("--table2-deals", type=positive_int, default=84, help="deals per Table 2 table (24 matches each)")
    parser.add_argument("--hands", type=positive_int, default=8, help="hands per match (8 in the paper)")
    parser.add_argument("--arena-seed", type=int, default=0, help="seed of the deals")
    parser.add_argument("--stage", choices=["all", "train", "tables"], default="all")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not args.dataset.is_dir():
        parser.error(f"--dataset {args.dataset}: no such dataset directory (build it with sb3-vlog mahjong build-dataset)")
    runs = plan(args.objectives, args.seeds, args.oracle_seeds, args.methods)
    failures = train(args, runs) if args.stage in ("all", "train") else []
    if args.stage in ("all", "tables") and not failures:
        failures = tables(args, runs)
    for line in failures:
        print(f"error: {line}", file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
