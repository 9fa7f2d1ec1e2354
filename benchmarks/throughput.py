"""Training throughput (env steps/s): SB3's DQN vs VLOGDQN vs BaselineDQN on noisy MinAtar Breakout.

All of them run in this one process, one after another, with the same settings: the paper's
MinAtar CNN (:class:`~sb3_vlog.MinAtarCNN`, the same class, so its fast forward pass serves SB3's
DQN too) with hidden size 256, batch 128, one gradient step every 4 env steps, one torch thread, the
same replay-buffer size, target update interval, learning rate, gamma and epsilon. SB3's ``DQN``
cannot read a Dict observation, so it gets the executor frame only (a wrapper drops the oracle)
and a ``[256, 256]`` Q head on the CNN; it stays SB3's DQN (max-target, gradient clipping at 10),
while VLOGDQN and BaselineDQN compute the paper's double-DQN target. ``--algos ... dqn-plain`` adds
SB3's DQN on the plain ``nn.Sequential`` of the same layers (how one would write the CNN for SB3).
``--precision bf16`` builds VLOGDQN and BaselineDQN with ``precision="bf16"`` (the forward and
backward passes of their gradient steps under bf16 autocast, see :mod:`sb3_vlog.common.precision`;
SB3's DQN stays fp32, as it is); ``--algos ... vlog-fp32`` adds VLOGDQN in fp32 beside them.

Each algorithm first fills its buffer with ``--warmup`` random-action steps (``learning_starts``);
the clock starts after the warm-up and runs over the next ``--steps`` env steps, which include the
gradient steps (one per 4 env steps) and everything SB3's collect loop does per step. On CUDA the
device is synchronised at both ends of the clock. With ``--rounds R`` the timed steps are run in R
chunks, the algorithms taking turns, so that a change of load on a shared machine hits all alike.

Each line gives env steps per wall-clock second and, beside it, per CPU-second of this process.
The last line is ``vlog/dqn speed ratio: X`` (VLOGDQN's wall-clock env steps/s over DQN's); with
``--env maze`` a line ``vlog maze env steps/s: X`` follows. With ``--precision bf16`` and
``vlog-fp32`` a line ``vlog bf16/fp32 speed ratio: X`` comes before it.

``--seed-batch K`` measures instead one seed against K seeds trained as one
:class:`~sb3_vlog.common.seed_batch.SeedBatch` (VLOGDQN and BaselineDQN, fp32 and bf16, taking
turns in ``--rounds`` chunks), on MinAtar (the CNN) or with ``--env maze`` (the MLP); its last line
is ``vlog <env> seed-batch speedup: X``, the batch's total env steps/s over the single run's (fp32).

Usage::

    python benchmarks/throughput.py                      # 2,000 warm-up + 4,000 timed steps each
    python benchmarks/throughput.py --steps 8000 --device cuda
    python benchmarks/throughput.py --algos vlog dqn     # a subset, in this order
    python benchmarks/throughput.py --rounds 4           # round-robin chunks on a busy machine
    python benchmarks/throughput.py --env maze --algos vlog baseline   # last line: vlog maze env steps/s: X
    python benchmarks/throughput.py --precision bf16 --algos dqn vlog vlog-fp32 --rounds 4   # VLOGDQN in bf16
    python benchmarks/throughput.py --env maze --seed-batch 8 --rounds 4   # last line: vlog maze seed-batch speedup: X
    python benchmarks/throughput.py --seed-batch 4 --rounds 4   # the MinAtar CNN: vlog minatar seed-batch speedup: X
"""

from __future__ import annotations

import argparse
import time
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import DQN
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from tqdm import tqdm

import sb3_vlog.envs  # noqa: F401  (registers the env ids)
from sb3_vlog import VLOGDQN, BaselineDQN, MinAtarCNN
from sb3_vlog.commands.parsing import CommandParser, add_threads, positive_int
from sb3_vlog.common.precision import PRECISIONS
from sb3_vlog.registry import env_defaults

ENV_IDS = {"minatar": "sb3_vlog/NoisyMinAtar-Breakout-v0", "maze": "sb3_vlog/Maze-v0"}
EXECUTOR_KEY = "observation"
ALGOS = ("dqn", "vlog", "baseline", "dqn-plain", "vlog-fp32")
DEFAULT_ALGOS = ("dqn", "vlog", "baseline")
LABELS = {
    "dqn": "SB3 DQN",
    "vlog": "VLOGDQN",
    "baseline": "BaselineDQN",
    "dqn-plain": "SB3 DQN (plain CNN)",
    "vlog-fp32": "VLOGDQN (fp32)",
}


def label(algo: str, args: argparse.Namespace) -> str:
    """The printed name of ``algo``: with ``--precision bf16``, VLOGDQN and BaselineDQN say so."""
    return f"{LABELS[algo]} (bf16)" if algo in ("vlog", "baseline") and args.precision == "bf16" else LABELS[algo]


class PlainMinAtarCNN(MinAtarCNN):
    """
    The paper's MinAtar CNN run as the plain ``nn.Sequential`` of its layers (as a user of SB3
    would write it, and as ``vlog-facts`` section 9 measured SB3's DQN), without the faster
    forward pass of :class:`~sb3_vlog.MinAtarCNN`: same layers, same weights, same outputs.
    """

    def __init__(self, observation_space: gym.Space) -> None:
        super().__init__(observation_space)
        self._last_is_linear = False


class ExecutorOnly(gym.ObservationWrapper):
    """The executor frame of a Dict observation as a Box (what SB3's DQN can read)."""

    def __init__(self, env: gym.Env, key: str = EXECUTOR_KEY) -> None:
        super().__init__(env)
        assert isinstance(env.observation_space, gym.spaces.Dict)
        self.key = key
        self.observation_space = env.observation_space[key]

    def observation(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        return observation[self.key]


class Throughput(NamedTuple):
    """Env steps per second of wall-clock time, and per second of this process's CPU time."""

    wall: float
    cpu: float


class TimedSteps(BaseCallback):
    """
    Clocks (wall and process CPU time) the env steps after the first ``warmup`` ones, over one or
    several ``learn()`` calls; shows progress.

    :param warmup: env steps before the clock starts
    :param total: all env steps of the run (for the progress bar)
    :param label: the progress bar's label
    :param cuda: synchronise the GPU at both ends of the clock
    """

    def __init__(self, warmup: int, total: int, label: str, cuda: bool) -> None:
        super().__init__()
        self.warmup = warmup
        self.cuda = cuda
        self.wall = 0.0
        self.cpu = 0.0
        self.timed_steps = 0
        self._start: tuple[float, float, int] | None = None
        self._bar = tqdm(total=total, desc=label, unit="step", mininterval=1.0, leave=False)
        self._shown = 0

    def _clock(self) -> tuple[float, float, int]:
        if self.cuda:
            th.cuda.synchronize()
        return time.perf_counter(), time.process_time(), self.num_timesteps

    def _on_training_start(self) -> None:
        if self.num_timesteps >= self.warmup:  # a later learn() call: all of it is timed
            self._start = self._clock()

    def _on_step(self) -> bool:
        if self.num_timesteps == self.warmup:
            self._start = self._clock()
        if self.num_timesteps - self._shown >= 500:
            self._bar.update(self.num_timesteps - self._shown)
            self._shown = self.num_timesteps
        return True

    def _on_training_end(self) -> None:
        if self._start is not None:
            wall, cpu, steps = self._clock()
            self.wall += wall - self._start[0]
            self.cpu += cpu - self._start[1]
            self.timed_steps += steps - self._start[2]
            self._start = None

    def throughput(self) -> Throughput:
        """The timed env steps divided by the elapsed wall and CPU seconds."""
        assert self.timed_steps > 0, "no env step after the warm-up was timed"
        self._bar.close()
        return Throughput(self.timed_steps / self.wall, self.timed_steps / self.cpu)


def common_settings(args: argparse.Namespace) -> dict[str, Any]:
    """The hyperparameters every algorithm gets."""
    return dict(
        learning_rate=1e-4,
        buffer_size=args.buffer_size,
        learning_starts=args.warmup,
        batch_size=128,
        gamma=0.995,
        train_freq=4,
        gradient_steps=1,
        target_update_interval=4_000,
        exploration_fraction=0.1,
        exploration_initial_eps=0.1,
        exploration_final_eps=0.1,
        seed=args.seed,
        device=args.device,
        verbose=0,
    )


def make_model(algo: str, args: argparse.Namespace) -> BaseAlgorithm:
    """One freshly built algorithm on a fresh env."""
    settings = common_settings(args)
    env_id = ENV_IDS[args.env]
    if algo in ("dqn", "dqn-plain"):
        frames = ExecutorOnly(gym.make(env_id))
        if args.env == "maze":
            # the maze's 2-layer MLP encoder and the [256, 256] head, on the executor position
            mlp_kwargs = dict(net_arch=[256, 256, 256, 256])
            return DQN("MlpPolicy", frames, policy_kwargs=mlp_kwargs, **settings)
        extractor = MinAtarCNN if algo == "dqn" else PlainMinAtarCNN
        policy_kwargs = dict(features_extractor_class=extractor, net_arch=[256, 256])
        return DQN("CnnPolicy", frames, policy_kwargs=policy_kwargs, **settings)
    env = gym.make(env_id)
    if args.env == "maze":
        policy_kwargs = dict(env_defaults(env_id))
    else:
        policy_kwargs = dict(features_extractor_class=MinAtarCNN, hidden_size=256)
    if algo in ("vlog", "vlog-fp32"):
        precision = args.precision if algo == "vlog" else "fp32"
        return VLOGDQN("MultiInputPolicy", env, policy_kwargs=policy_kwargs, precision=precision, **settings)
    if algo == "baseline":
        return BaselineDQN("MultiInputPolicy", env, policy_kwargs=policy_kwargs, precision=args.precision, **settings)
    raise ValueError(f"unknown algorithm {algo!r}; choose from {list(ALGOS)}.")


class TimedRun:
    """
    One algorithm of the benchmark: built at the first :meth:`advance`, which runs the warm-up too.

    :param algo: one of :data:`ALGOS`
    :param args: the benchmark's arguments
    """

    def __init__(self, algo: str, args: argparse.Namespace) -> None:
        self.algo = algo
        self.args = args
        self.model: BaseAlgorithm | None = None
        self.timer: TimedSteps | None = None

    def advance(self, steps: int) -> None:
        """
        Run ``steps`` more timed env steps (after the warm-up, the first time). SB3 collects
        ``train_freq`` steps at a time, so up to 3 more may run; the timer counts those it ran.
        """
        if self.model is None:
            self.model = make_model(self.algo, self.args)
            total = self.args.warmup + self.args.steps
            cuda = self.model.device.type == "cuda"
            self.timer = TimedSteps(self.args.warmup, total, label(self.algo, self.args), cuda=cuda)
            self.model.learn(self.args.warmup + steps, callback=self.timer)
        else:
            self.model.learn(steps, callback=self.timer, reset_num_timesteps=False)

    def throughput(self) -> Throughput:
        assert self.timer is not None, "advance() was never called"
        return self.timer.throughput()


def build_parser() -> argparse.ArgumentParser:
    """The benchmark's options (the same names and meanings as the ``sb3-vlog`` commands')."""
    parser = CommandParser(prog="python benchmarks/throughput.py", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--env",
        choices=sorted(ENV_IDS),
        default="minatar",
        help="noisy MinAtar Breakout (the CNN) or the 10x10 maze (the 2-layer MLP)",
    )
    parser.add_argument("--steps", type=int, default=4_000, help="timed env steps per algorithm, after the warm-up")
    parser.add_argument("--warmup", type=int, default=2_000, help="random-action env steps first (learning_starts)")
    parser.add_argument("--buffer-size", type=int, default=100_000, help="replay-buffer size of every algorithm")
    parser.add_argument("--device", default="cpu", help="torch device: cpu or cuda")
    add_threads(parser, what="the benchmark")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--precision",
        choices=PRECISIONS,
        default="fp32",
        help="precision of VLOGDQN and BaselineDQN (bf16: their gradient steps under bf16 autocast); SB3's DQN stays fp32",
    )
    parser.add_argument(
        "--rounds",
        type=int,
        default=1,
        help="split the timed steps into this many chunks and run the algorithms round-robin "
        "(evens out changing load on a shared machine); 1: one algorithm after another",
    )
    parser.add_argument(
        "--algos",
        nargs="+",
        choices=ALGOS,
        default=list(DEFAULT_ALGOS),
        help="which to run, in this order (dqn-plain: SB3's DQN on the CNN's plain nn.Sequential; "
        "vlog-fp32: VLOGDQN in fp32 whatever --precision)",
    )
    parser.add_argument(
        "--seed-batch",
        type=positive_int,
        default=1,
        metavar="K",
        help="instead: 1 seed vs K seeds as one SeedBatch (VLOGDQN and BaselineDQN, fp32 and bf16); "
        "last line: vlog <env> seed-batch speedup: X",
    )
    return parser


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The options of ``argv``, checked."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.steps < 1 or args.warmup < 1:
        parser.error(f"--steps and --warmup must be >= 1, got {args.steps} and {args.warmup}")
    if not 1 <= args.rounds <= args.steps:
        parser.error(f"--rounds must be between 1 and --steps ({args.steps}), got {args.rounds}")
    if args.warmup < 128:
        parser.error(f"--warmup must be >= the batch size 128 (the first gradient step samples a batch), got {args.warmup}")
    if args.device.startswith("cuda") and not th.cuda.is_available():
        parser.error("--device cuda was asked for but torch sees no GPU")
    return args


SEED_BATCH_ALGOS = ("vlog", "baseline")
"""The methods ``--seed-batch`` measures (those :class:`~sb3_vlog.common.seed_batch.SeedBatch` runs)."""


def seed_batch_main(args: argparse.Namespace) -> dict[str, float]:
    """
    ``--seed-batch K``: for VLOGDQN and BaselineDQN, in fp32 and bf16, one seed (``model.learn``)
    against K seeds as one :class:`~sb3_vlog.common.seed_batch.SeedBatch`, in this process, taking
    turns in ``--rounds`` chunks after each one's warm-up. The batch's figure is its total env
    steps/s (K seeds' steps). Prints one line per method and precision; the last line is
    ``vlog <env> seed-batch speedup: X`` (fp32 VLOGDQN: the precision whose learning is shown equal).

    :return: the speedups (batch's total env steps/s over the single run's), by ``algo/precision``
    """
    from sb3_vlog.common.seed_batch import SeedBatch, SeedStreams

    k = args.seed_batch
    chunks = [len(part) for part in np.array_split(np.arange(args.steps), args.rounds)]
    speedups: dict[str, float] = {}
    for precision in ("fp32", "bf16"):
        settings = argparse.Namespace(**{**vars(args), "precision": precision})
        for algo in SEED_BATCH_ALGOS:
            single = make_model(algo, settings)
            streams = SeedStreams(k)
            models = []
            for i in range(k):
                models.append(make_model(algo, argparse.Namespace(**{**vars(settings), "seed": args.seed + i})))
                streams.capture(i)
            batch = SeedBatch(models, streams, allow_bf16=True)  # type: ignore[arg-type]
            single.learn(args.warmup)
            batch.learn(args.warmup)
            clock = {"single": [0.0, 0.0], "batch": [0.0, 0.0]}  # wall, process CPU seconds
            for chunk in chunks:
                for name, trainer in (("single", single), ("batch", batch)):
                    started = time.perf_counter(), time.process_time()
                    trainer.learn(chunk, reset_num_timesteps=False)  # type: ignore[attr-defined]
                    clock[name][0] += time.perf_counter() - started[0]
                    clock[name][1] += time.process_time() - started[1]
            one, many = args.steps / clock["single"][0], k * args.steps / clock["batch"][0]
            one_cpu, many_cpu = args.steps / clock["single"][1], k * args.steps / clock["batch"][1]
            speedups[f"{algo}/{precision}"] = many / one
            ran = single.run_precision  # type: ignore[attr-defined]
            print(
                f"{LABELS[algo]:<12} {precision} (runs {ran}): 1 seed {one:7.1f} env steps/s, {k} seeds batched "
                f"{many:7.1f} in total ({many / k:.1f} per seed): speedup {many / one:.2f}; per CPU-second "
                f"{one_cpu:.1f} vs {many_cpu:.1f}: {many_cpu / one_cpu:.2f}"
            )
    print(f"vlog {args.env} seed-batch speedup: {speedups['vlog/fp32']:.2f}")
    return speedups


def main(argv: list[str] | None = None) -> dict[str, Throughput]:
    """
    Run the benchmark and print the figures: env steps/s (wall clock) of each algorithm, with the
    steps per CPU-second of this process beside them (less sensitive to other load on the machine;
    GPU time is not in it), and the ratios of the wall-clock figures, the last line being
    ``vlog/dqn speed ratio: X``.

    :param argv: command-line arguments (default: ``sys.argv``)
    :return: the throughput of each algorithm
    """
    args = parse_args(argv)
    th.set_num_threads(args.threads)
    if args.seed_batch > 1:
        print(
            f"{ENV_IDS[args.env]}, device={args.device}, torch threads={args.threads}, warm-up {args.warmup:,} steps, "
            f"timed {args.steps:,} steps per seed in {args.rounds} round(s): 1 seed vs {args.seed_batch} batched seeds"
        )
        seed_batch_main(args)
        return {}
    print(
        f"{ENV_IDS[args.env]}, device={args.device}, torch threads={args.threads}, warm-up {args.warmup:,} steps, "
        f"timed {args.steps:,} steps in {args.rounds} round(s), batch 128, train_freq 4, buffer {args.buffer_size:,}, "
        f"precision {args.precision}"
    )
    runs = {algo: TimedRun(algo, args) for algo in args.algos}
    chunks = [len(part) for part in np.array_split(np.arange(args.steps), args.rounds)]
    results: dict[str, Throughput] = {}
    for i, chunk in enumerate(chunks):
        for algo, run in runs.items():
            run.advance(chunk)
            if i == len(chunks) - 1:
                results[algo] = run.throughput()
                name = label(algo, args)
                print(f"{name:<20} {results[algo].wall:8.1f} env steps/s   ({results[algo].cpu:.1f} per CPU-second)")
    if "vlog" in results and "dqn-plain" in results:
        print(f"vlog/dqn(plain CNN) speed ratio: {results['vlog'].wall / results['dqn-plain'].wall:.2f}")
    if args.precision == "bf16" and "vlog" in results and "vlog-fp32" in results:
        print(f"vlog bf16/fp32 speed ratio: {results['vlog'].wall / results['vlog-fp32'].wall:.2f}")
    if "vlog" in results and "dqn" in results:
        print(f"vlog/dqn speed ratio: {results['vlog'].wall / results['dqn'].wall:.2f}")
    if args.env == "maze" and "vlog" in results:
        print(f"vlog maze env steps/s: {results['vlog'].wall:.1f}")
    return results


if __name__ == "__main__":
    main()
