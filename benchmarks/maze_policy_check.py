"""What a maze model has learnt, cell by cell: is its greedy action a shortest-path move?

For every cell of the maze and ``--draws`` noisy executor readings of it, the greedy action of a
trained (or checkpointed) model is compared with the moves that bring the robot one step closer to
the goal. VLOG models are read four ways: acting on the prior mean, on a prior sample (as the
paper's authors act), and, for comparison only, on the posterior mean and a posterior sample
(which read the oracle); the KL(q || p) between them is averaged over the same observations. The
Baseline is read from its executor observation.

    python benchmarks/maze_policy_check.py runs/maze4m/vlog/seed_0 runs/maze4m/baseline/seed_0

A model whose greedy action is a shortest-path move in every cell reaches the goal in 62 steps
from the start; the printed fraction of such cells (over all readings) says how far it is from that.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch as th

from sb3_vlog.commands.parsing import CommandParser
from sb3_vlog.common.latent import gaussian_kl
from sb3_vlog.envs.maze import GOAL, MAZE_CELLS, goal_distances, transition_table
from sb3_vlog.registry import get_method


def shortest_path_moves() -> np.ndarray:
    """``good[x, y, a]``: action ``a`` from cell (x, y) brings the robot one step closer to the goal."""
    dist = goal_distances(MAZE_CELLS, GOAL)
    table = transition_table(MAZE_CELLS)
    width, height = MAZE_CELLS.shape
    good = np.zeros((width, height, 4), dtype=bool)
    for x in range(width):
        for y in range(height):
            for a in range(4):
                nx, ny = table[x, y, a]
                good[x, y, a] = dist[nx, ny] < dist[x, y]
    return good


def observations(draws: int, seed: int) -> tuple[dict[str, th.Tensor], np.ndarray]:
    """Noisy executor readings and the oracle of every cell, ``draws`` each (the goal excluded)."""
    dist = goal_distances(MAZE_CELLS, GOAL)
    width, height = MAZE_CELLS.shape
    cells = np.array([(x, y) for x in range(width) for y in range(height) if (x, y) != GOAL] * draws)
    rng = np.random.default_rng(seed)
    noisy = cells + rng.uniform(-0.5, 0.5, size=cells.shape)
    oracle = np.column_stack([cells, dist[cells[:, 0], cells[:, 1]] / dist.max()])
    obs = {"observation": th.as_tensor(noisy, dtype=th.float32), "oracle": th.as_tensor(oracle, dtype=th.float32)}
    return obs, cells


def check(run_dir: Path, draws: int, seed: int) -> dict[str, float]:
    """The fractions of readings whose greedy action is a shortest-path move, per way of acting."""
    config = json.loads((run_dir / "config.json").read_text())
    path = run_dir / "model.zip" if (run_dir / "model.zip").is_file() else run_dir / "checkpoint" / "model.zip"
    model = get_method(config["algo"]).algo_class.load(path, device="cpu")
    obs, cells = observations(draws, seed)
    good = shortest_path_moves()[cells[:, 0], cells[:, 1]]
    net = model.policy.q_net
    th.manual_seed(seed)
    figures: dict[str, float] = {"env steps": float(model.num_timesteps)}
    with th.no_grad():
        if hasattr(net, "prior"):
            prior, posterior = net.prior(obs), net.posterior(obs)
            ways = {
                "prior mean": prior.mean,
                "prior sample": prior.rsample(),
                "posterior mean (reads the oracle)": posterior.mean,
                "posterior sample (reads the oracle)": posterior.rsample(),
            }
            for name, z in ways.items():
                actions = net.decoder(z).argmax(dim=1).numpy()
                figures[name] = float(good[np.arange(len(actions)), actions].mean())
            kl = gaussian_kl(posterior, prior).mean()
            figures["KL(q || p), mean"] = float(kl)
            figures["beta"] = model.beta
            agree = net.decoder(prior.mean).argmax(1) == net.decoder(posterior.mean).argmax(1)
            figures["prior-mean and posterior-mean actions agree"] = float(agree.float().mean())
            figures["prior sigma, mean"] = float(prior.log_std.exp().mean())
            figures["posterior sigma, mean"] = float(posterior.log_std.exp().mean())
            # the noise a prior sample puts on Q against the gap between the best two actions
            q_mean = net.decoder(prior.mean)
            top2 = q_mean.topk(2, dim=1).values
            samples = th.stack([net.decoder(prior.rsample()) for _ in range(16)])
            figures["Q gap best - second (prior mean), median"] = float((top2[:, 0] - top2[:, 1]).median())
            figures["Q std over prior samples, median"] = float(samples.std(dim=0).mean(dim=1).median())
        else:
            q = net.q_values(obs)
            actions = q.argmax(dim=1).numpy()
            figures["executor"] = float(good[np.arange(len(actions)), actions].mean())
            top2 = q.topk(2, dim=1).values
            figures["Q gap best - second, median"] = float((top2[:, 0] - top2[:, 1]).median())
    return figures


def build_parser() -> argparse.ArgumentParser:
    """The benchmark's options."""
    parser = CommandParser(
        prog="python benchmarks/maze_policy_check.py",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("runs", nargs="+", help="maze run directories (model.zip, else checkpoint/model.zip)")
    parser.add_argument("--draws", type=int, default=20, help="noisy readings per cell")
    parser.add_argument("--seed", type=int, default=0)
    return parser


def main() -> None:
    parser = build_parser()
    args = parser.parse_args()
    th.set_num_threads(1)
    for run in args.runs:
        figures = check(Path(run), args.draws, args.seed)
        print(f"{run} ({int(figures.pop('env steps')):,} env steps): greedy action is a shortest-path move in")
        for name, value in figures.items():
            unit = " of the readings" if name.startswith(("prior mean", "prior sample", "posterior", "executor")) else ""
            unit = "" if "sigma" in name else unit
            print(f"  {name:<46} {value:.3g}{unit}")


if __name__ == "__main__":
    main()
