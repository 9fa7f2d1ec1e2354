"""Regenerate the environment pictures of the docs (``docs/_static/envs/*.png``).

Usage::

    python docs/scripts/render_envs.py [--out docs/_static/envs] [--seed 0]

Writes ``maze.png`` (the maze with every cell's distance to the goal), ``noisy_minatar.png`` (a
noisy and a clean frame of each of the five games, side by side) and ``mahjong.png`` (the executor
and oracle planes of one Mahjong decision). Needs matplotlib and the ``envs`` extra.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from sb3_vlog.envs import MINATAR_GAMES
from sb3_vlog.envs.mahjong import EXECUTOR_CHANNELS, SingleSeatMahjongEnv
from sb3_vlog.envs.maze import GOAL, START, MazeEnv
from sb3_vlog.envs.minatar import NoisyMinAtarEnv, frame_to_rgb

TILE_LABELS = [f"{n}{s}" for s in "mps" for n in range(1, 10)] + ["E", "S", "W", "N", "Wh", "G", "R"]


def render_maze(out: Path, seed: int) -> Path:
    cell = 48
    env = MazeEnv(render_mode="rgb_array", cell_pixels=cell)
    env.reset(seed=seed)
    img = env.render()
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.imshow(img)
    for x in range(env.width):
        for y in range(env.height):
            ax.text((x + 0.5) * cell, (y + 0.8) * cell, str(env.distances[x, y]), ha="center", va="center", fontsize=7)
    ax.text((START[0] + 0.5) * cell, (START[1] + 0.2) * cell, "start", ha="center", va="center", fontsize=7)
    ax.text((GOAL[0] + 0.5) * cell, (GOAL[1] + 0.3) * cell, "goal", ha="center", va="center", fontsize=7)
    ax.set_xticks([(i + 0.5) * cell for i in range(env.width)], [str(i) for i in range(env.width)])
    ax.set_yticks([(i + 0.5) * cell for i in range(env.height)], [str(i) for i in range(env.height)])
    ax.set_xlabel("x (east)")
    ax.set_ylabel("y (south)")
    ax.set_title("sb3_vlog/Maze-v0: robot (red), executor reading (dot), distance to goal per cell", fontsize=9)
    path = out / "maze.png"
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def render_minatar(out: Path, seed: int) -> Path:
    fig, axes = plt.subplots(len(MINATAR_GAMES), 2, figsize=(5, 2.4 * len(MINATAR_GAMES)))
    rng = np.random.default_rng(seed)
    for row, game in enumerate(MINATAR_GAMES):
        env = NoisyMinAtarEnv(game)
        obs, _ = env.reset(seed=seed)
        for _ in range(30):  # a few steps in, so that the frame shows some objects
            obs, _, terminated, truncated, _ = env.step(int(rng.integers(env.action_space.n)))
            if terminated or truncated:
                obs, _ = env.reset()
        for col, (key, title) in enumerate([("observation", "executor (broken pixels grey)"), ("oracle", "oracle (clean)")]):
            ax = axes[row, col]
            ax.imshow(frame_to_rgb(obs[key], scale=1), interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"{game}: {title}", fontsize=8)
    fig.suptitle("sb3_vlog/NoisyMinAtar-*-v0, break probability 1/8", fontsize=9)
    path = out / "noisy_minatar.png"
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def render_mahjong(out: Path, seed: int) -> Path:
    env = SingleSeatMahjongEnv()
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(8):  # a few turns in, so that rivers are not empty
        obs, _, terminated, _, _ = env.step(int(rng.choice(np.flatnonzero(env.action_masks()))))
        if terminated:
            obs, _ = env.reset()
    fig, axes = plt.subplots(2, 1, figsize=(8, 10), gridspec_kw={"height_ratios": [93, 18]})
    for ax, key, first in [(axes[0], "observation", 0), (axes[1], "oracle", EXECUTOR_CHANNELS)]:
        planes = obs[key]
        ax.imshow(planes, cmap="Greys", aspect="auto", interpolation="nearest", vmin=0, vmax=1)
        ax.set_xticks(range(34), TILE_LABELS, fontsize=6, rotation=90)
        ticks = list(range(0, planes.shape[0], 6 if key == "observation" else 3))
        ax.set_yticks(ticks, [str(first + t) for t in ticks], fontsize=6)
        ax.set_ylabel("feature (pymahjong / paper Table 4 index)", fontsize=7)
        name = "executor, 93 x 34" if key == "observation" else "oracle: the opponents' hands, 18 x 34"
        ax.set_title(f"{name}", fontsize=9)
    fig.suptitle("sb3_vlog/Mahjong-v0: one decision of seat 0 (black = 1)", fontsize=10)
    path = out / "mahjong.png"
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "_static" / "envs")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for render in (render_maze, render_minatar, render_mahjong):
        print("wrote", render(args.out, args.seed))


if __name__ == "__main__":
    main()
