"""VLOG on the paper's 10x10 maze with the paper's network, then the latent PCA.

python examples/maze.py [--steps 3000] [--out maze_example]
"""

import argparse
from pathlib import Path

import gymnasium as gym
from stable_baselines3.common.evaluation import evaluate_policy

import sb3_vlog.envs  # noqa: F401  (registers sb3_vlog/Maze-v0)
from sb3_vlog import VLOGDQN, paper_policy_kwargs


def main(steps: int, out: str) -> None:
    env = gym.make("sb3_vlog/Maze-v0", max_episode_steps=500)
    model = VLOGDQN(
        "MultiInputPolicy",
        env,
        learning_starts=min(50_000, steps // 5),
        policy_kwargs=paper_policy_kwargs(env),  # the paper's MLP, hidden 256
        seed=0,
    )
    model.learn(steps, progress_bar=True)
    mean_return, _ = evaluate_policy(model, env, n_eval_episodes=3)
    print(f"mean return after {steps} steps: {mean_return:.3f}, beta {model.beta:.2e}")
    Path(out).mkdir(parents=True, exist_ok=True)
    model.save(Path(out) / "vlog_maze.zip")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sb3_vlog.experiments.plotting import maze_latents, pca_2d

    z, distance = maze_latents(model)
    xy = pca_2d(z)
    fig, ax = plt.subplots(figsize=(4.5, 3.6), constrained_layout=True)
    points = ax.scatter(xy[:, 0], xy[:, 1], c=distance, s=4)
    fig.colorbar(points, label="distance to goal")
    ax.set(title="prior mean of z (PCA)", xlabel="PC 1", ylabel="PC 2")
    fig.savefig(Path(out) / "latent_pca.png", dpi=120)
    print(f"wrote {Path(out) / 'latent_pca.png'}")


def build_parser() -> argparse.ArgumentParser:
    """The example's options."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3_000)
    parser.add_argument(
        "--out",
        default="maze_example",
        metavar="DIR",
        help="directory of the model and the figure",
    )
    return parser


if __name__ == "__main__":
    args = build_parser().parse_args()
    main(args.steps, args.out)
