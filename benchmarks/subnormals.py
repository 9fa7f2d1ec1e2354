"""Subnormal floats in a long run: how much of its Adam state is subnormal, and what flushing them saves.

Takes a run directory with a checkpoint (``benchmarks/maze.py --checkpoint-freq``, ``sb3-vlog
train --checkpoint-freq``), best one far into a long run, and measures, in this one process with
one torch thread:

1. **The optimizer state.** The share of the checkpoint's Adam moments (``exp_avg``,
   ``exp_avg_sq``) that are subnormal (nonzero and below 1.18e-38), and the time of
   ``optimizer.step()`` on a copy of that state, with torch's default float mode and with
   subnormals flushed to zero (``torch.set_flush_denormal(True)``), in ``--rounds`` interleaved
   rounds.
2. **Training.** The run resumed from its checkpoint, in a temporary copy, for ``--steps`` env
   steps, once with each mode (also interleaved): env steps per wall-clock second and per
   CPU-second of this process. The copies are deleted; the run directory is only read.

The last line is ``flushed/default env steps/s ratio: X`` (wall clock). Usage::

    python benchmarks/subnormals.py runs/maze4m/vlog/seed_1 --steps 4000 --rounds 2
"""

from __future__ import annotations

import argparse
import copy
import shutil
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.save_util import load_from_zip_file

from sb3_vlog.commands.parsing import CommandParser
from sb3_vlog.common.subnormals import flush_subnormals
from sb3_vlog.experiments.checkpoint import checkpoint_state_path, has_checkpoint
from sb3_vlog.experiments.runner import resume_experiment

TINY = th.finfo(th.float32).tiny
MODES = {"default": False, "flushed": True}
"""The two float modes compared: torch's default (subnormals computed) and flush-to-zero."""


def subnormal_share(optimizer_state: dict[str, Any]) -> tuple[int, int]:
    """(subnormal values, values) over the Adam moments of an optimizer's ``state_dict()``."""
    subnormal = total = 0
    for state in optimizer_state["state"].values():
        for name in ("exp_avg", "exp_avg_sq"):
            if name in state:
                values = state[name]
                subnormal += int(((values != 0) & (values.abs() < TINY)).sum())
                total += values.numel()
    return subnormal, total


def optimizer_step_ms(optimizer_state: dict[str, Any], flush: bool, n_steps: int) -> float:
    """Milliseconds per ``Adam.step()`` on a copy of the state, its gradients of the scale of its first moments."""
    shapes = [state["exp_avg"].shape for _, state in sorted(optimizer_state["state"].items())]
    params = [th.zeros(shape, requires_grad=True) for shape in shapes]
    group = optimizer_state["param_groups"][0]
    optimizer = th.optim.Adam(params, lr=group["lr"], eps=group["eps"], fused=bool(group.get("fused")))
    optimizer.load_state_dict(copy.deepcopy(optimizer_state))  # load_state_dict keeps the tensors, and step() changes them
    for param, (_, state) in zip(params, sorted(optimizer_state["state"].items()), strict=True):
        param.grad = state["exp_avg"].clone()  # subnormal where the run's gradients were zero
    with flush_subnormals(flush):  # False: torch's default mode, as outside learn()
        optimizer.step()
        start = time.perf_counter()
        for _ in range(n_steps):
            optimizer.step()
        return (time.perf_counter() - start) / n_steps * 1e3


class FloatMode(BaseCallback):
    """Sets the CPU float mode when training starts (inside ``learn()``, after the model's own
    ``flush_denormal`` took effect), and stops after ``steps`` env steps, timing them."""

    def __init__(self, flush: bool, steps: int) -> None:
        super().__init__()
        self.flush, self.steps = flush, steps
        self.wall = self.cpu = 0.0

    def _on_training_start(self) -> None:
        th.set_flush_denormal(self.flush)
        self.start_step = self.num_timesteps
        self.start_wall, self.start_cpu = time.perf_counter(), time.process_time()

    def _on_step(self) -> bool:
        if self.num_timesteps - self.start_step < self.steps:
            return True
        self.wall = time.perf_counter() - self.start_wall
        self.cpu = time.process_time() - self.start_cpu
        return False


def resumed_speed(run_dir: Path, flush: bool, steps: int) -> tuple[float, float]:
    """(env steps per wall second, per CPU-second) of ``steps`` steps of the run resumed in a temporary copy."""
    with tempfile.TemporaryDirectory(prefix="subnormals-") as tmp:
        copy = Path(tmp) / run_dir.name
        shutil.copytree(run_dir, copy, ignore=shutil.ignore_patterns("tb", "result.json"))
        timer = FloatMode(flush, steps)
        resume_experiment(copy, device="cpu", callbacks=[timer])
    if timer.wall == 0.0:
        raise RuntimeError(f"{run_dir}: the resumed run ended before {steps} env steps; pass a smaller --steps.")
    return steps / timer.wall, steps / timer.cpu


def build_parser() -> argparse.ArgumentParser:
    """The benchmark's options."""
    parser = CommandParser(
        prog="python benchmarks/subnormals.py", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("run_dir", type=Path, help="a run directory with a checkpoint/")
    parser.add_argument("--steps", type=int, default=4000, help="env steps of each resumed training round")
    parser.add_argument("--optimizer-steps", type=int, default=200, help="Adam steps timed in each round")
    parser.add_argument("--rounds", type=int, default=2, help="interleaved rounds of each mode")
    return parser


def main(argv: list[str] | None = None) -> None:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not has_checkpoint(args.run_dir):
        parser.error(f"{args.run_dir} has no checkpoint ({checkpoint_state_path(args.run_dir)} is missing)")
    th.set_num_threads(1)
    _, params, _ = load_from_zip_file(args.run_dir / "checkpoint" / "model.zip", device="cpu")
    state: dict[str, Any] = params["policy.optimizer"]  # type: ignore[assignment]  # SB3 types it a Tensor
    subnormal, total = subnormal_share(state)
    print(f"{args.run_dir}: Adam state {total:,} values, {subnormal:,} subnormal ({subnormal / total:.1%})")
    step_ms: dict[str, list[float]] = {mode: [] for mode in MODES}
    speeds: dict[str, list[tuple[float, float]]] = {mode: [] for mode in MODES}
    for _ in range(args.rounds):
        for mode, flush in MODES.items():
            step_ms[mode].append(optimizer_step_ms(state, flush, args.optimizer_steps))
    for mode in MODES:
        print(f"{mode:8s} Adam step {statistics.median(step_ms[mode]):8.3f} ms")
    for _ in range(args.rounds):
        for mode, flush in MODES.items():
            speeds[mode].append(resumed_speed(args.run_dir, flush, args.steps))
    wall = {mode: statistics.median(speed[0] for speed in speeds[mode]) for mode in MODES}
    cpu = {mode: statistics.median(speed[1] for speed in speeds[mode]) for mode in MODES}
    for mode in MODES:
        print(f"{mode:8s} training {wall[mode]:8.1f} env steps/s   ({cpu[mode]:.1f} per CPU-second)")
    step_ratio = statistics.median(step_ms["flushed"]) / statistics.median(step_ms["default"])
    print(f"flushed/default Adam step time ratio: {step_ratio:.3f}")
    print(
        f"flushed/default env steps/s ratio: {wall['flushed'] / wall['default']:.2f} "
        f"(per CPU-second: {cpu['flushed'] / cpu['default']:.2f})"
    )


if __name__ == "__main__":
    main()
