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
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    cell = 48
    env = MazeEnv(render_mode="rgb_array", cell_pixels=cell)
    env.reset(seed=seed)
    img = env.render()
    fig, ax = plt.subplots(figsize=(6.4, 7.0))
    ax.imshow(img)
    for x in range(env.width):
        for y in range(env.height):
            ax.text((x + 0.5) * cell, (y + 0.82) * cell, str(env.distances[x, y]), ha="center", va="center", fontsize=9)
    ax.set_xticks([(i + 0.5) * cell for i in range(env.width)], [str(i) for i in range(env.width)], fontsize=9)
    ax.set_yticks([(i + 0.5) * cell for i in range(env.height)], [str(i) for i in range(env.height)], fontsize=9)
    ax.set_xlabel("x (east)", fontsize=10)
    ax.set_ylabel("y (south)", fontsize=10)
    ax.set_title("sb3_vlog/Maze-v0: distance to the goal in every cell", fontsize=11)
    key = [
        Patch(facecolor=np.array(img[int((START[1] + 0.1) * cell), int((START[0] + 0.1) * cell)]) / 255, label="start cell"),
        Patch(facecolor=np.array(img[int((GOAL[1] + 0.1) * cell), int((GOAL[0] + 0.1) * cell)]) / 255, label="goal cell"),
        Line2D([], [], marker="o", color="none", markerfacecolor="#d62728", markersize=11, label="robot (true position)"),
        Line2D([], [], marker="o", color="none", markerfacecolor="black", markersize=6, label="executor reading (noisy)"),
    ]
    fig.legend(handles=key, loc="lower center", ncol=2, fontsize=9, frameon=False)
    path = out / "maze.png"
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def render_minatar(out: Path, seed: int) -> Path:
    from matplotlib.patches import Patch

    from sb3_vlog.envs.minatar import channel_colors

    fig, axes = plt.subplots(len(MINATAR_GAMES), 3, figsize=(7.2, 2.5 * len(MINATAR_GAMES)), width_ratios=[1, 1, 0.9])
    rng = np.random.default_rng(seed)
    for row, game in enumerate(MINATAR_GAMES):
        env = NoisyMinAtarEnv(game)
        obs, _ = env.reset(seed=seed)
        for _ in range(30):  # a few steps in, so that the frame shows some objects
            obs, _, terminated, truncated, _ = env.step(int(rng.integers(env.action_space.n)))
            if terminated or truncated:
                obs, _ = env.reset()
        for col, (key, title) in enumerate([("observation", "executor"), ("oracle", "oracle (clean)")]):
            ax = axes[row, col]
            ax.imshow(frame_to_rgb(obs[key], scale=1), interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"{game}: {title}", fontsize=9)
        # the colour key: one colour per object channel of the game, grey for a broken pixel
        channels = sorted(env.game.env.channels.items(), key=lambda item: item[1])
        colors = channel_colors(len(channels)) / 255
        handles = [Patch(facecolor=colors[i], edgecolor="black", label=name.replace("_", " ")) for name, i in channels]
        handles.append(Patch(facecolor=(0.5, 0.5, 0.5), edgecolor="black", label="broken pixel"))
        axes[row, 2].axis("off")
        axes[row, 2].legend(handles=handles, loc="center left", fontsize=9, frameon=False)
    fig.suptitle("sb3_vlog/NoisyMinAtar-*-v0: each pixel broken with probability 1/8", fontsize=11)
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
    fig, axes = plt.subplots(2, 1, figsize=(8, 12), gridspec_kw={"height_ratios": [93, 18]})
    for ax, key, first in [(axes[0], "observation", 0), (axes[1], "oracle", EXECUTOR_CHANNELS)]:
        planes = obs[key]
        ax.imshow(planes, cmap="Greys", aspect="auto", interpolation="nearest", vmin=0, vmax=1)
        ax.set_xticks(range(34), TILE_LABELS, fontsize=9, rotation=90)
        ticks = list(range(0, planes.shape[0], 6 if key == "observation" else 3))
        ax.set_yticks(ticks, [str(first + t) for t in ticks], fontsize=9)
        ax.set_ylabel("feature (index in the paper's Table 4)", fontsize=10)
        name = "executor, 93 x 34" if key == "observation" else "oracle: the opponents' hands, 18 x 34"
        ax.set_title(f"{name}", fontsize=11)
    fig.suptitle("sb3_vlog/Mahjong-v0: one decision of seat 0 (black = 1)", fontsize=12)
    path = out / "mahjong.png"
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def build_parser() -> argparse.ArgumentParser:
    """The script's options: ``--out`` the directory of the PNG files."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "_static" / "envs", metavar="DIR")
    parser.add_argument("--seed", type=int, default=0)
    return parser


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for render in (render_maze, render_minatar, render_mahjong):
        print("wrote", render(args.out, args.seed))


if __name__ == "__main__":
    main()
