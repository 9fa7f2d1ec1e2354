"""AsymmetricPPO against SB3's PPO on the executor alone, on the noisy point mass (continuous actions).

Both methods train the same actor (two hidden layers of 64, Tanh) on the same executor
observation, the position seen through a noisy sensor (``sb3_vlog/NoisyPointMass-v0``), with the
same PPO hyperparameters; they differ in the critic only:

- ``asym-ppo``: :class:`~sb3_vlog.ppo.AsymmetricPPO`, whose critic also reads the oracle (true
  position and velocity);
- ``ppo-executor``: SB3's ``PPO`` on the env without its oracle key (``FilterObservation``), whose
  critic reads the noisy position like the actor.

Every ``--eval-every`` env steps, each model is evaluated on ``--episodes`` episodes (deterministic
actions, executor observations only, the same evaluation seeds for both). The table prints the
mean return over seeds ± its standard error (SEM = sample std / sqrt(seeds)), and the last line
the final difference asym - ppo with its SEM (paired by seed) and the areas under the curves.

Usage::

    python benchmarks/asym_ppo.py                                  # 5 seeds, 12,288 steps
    python benchmarks/asym_ppo.py --seeds 0-9 --steps 24576 --noise 1.0 --gae-lambda 0.8
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np
from gymnasium.wrappers import FilterObservation
from stable_baselines3 import PPO
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_util import make_vec_env

from sb3_vlog.commands.parsing import CommandParser, add_seeds, add_threads, set_threads
from sb3_vlog.envs.point_mass import NoisyPointMassEnv
from sb3_vlog.ppo import AsymmetricPPO

METHODS = ("asym-ppo", "ppo-executor")


def evaluate(model: BaseAlgorithm, env_kwargs: dict[str, Any], episodes: int, seed: int) -> float:
    """Mean return of deterministic actions from the executor observation, on ``episodes`` seeded episodes."""
    env = NoisyPointMassEnv(**env_kwargs)
    returns = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        total, truncated = 0.0, False
        while not truncated:
            action, _ = model.predict({"observation": obs["observation"]}, deterministic=True)
            obs, reward, _, truncated, _ = env.step(action)
            total += float(reward)
        returns.append(total)
    return float(np.mean(returns))


def make_model(method: str, seed: int, env_kwargs: dict[str, Any], n_envs: int, hyperparams: dict[str, Any]) -> BaseAlgorithm:
    """A model of ``method`` on ``n_envs`` seeded copies of the env."""
    if method == "asym-ppo":
        env = make_vec_env(NoisyPointMassEnv, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs)
        return AsymmetricPPO("MultiInputPolicy", env, seed=seed, device="cpu", **hyperparams)
    env = make_vec_env(lambda: FilterObservation(NoisyPointMassEnv(**env_kwargs), ["observation"]), n_envs=n_envs, seed=seed)
    return PPO("MultiInputPolicy", env, seed=seed, device="cpu", **hyperparams)


def sem(values: np.ndarray) -> float:
    """Standard error of the mean of a 1-D array (0 for one value)."""
    n = values.shape[0]
    return float(values.std(ddof=1) / np.sqrt(n)) if n > 1 else 0.0


def run(args: argparse.Namespace) -> dict[str, np.ndarray]:
    """Train and evaluate every method and seed; return method -> (seeds, evaluations) returns."""
    env_kwargs = {"obs_noise": args.noise}
    hyperparams = dict(
        n_steps=args.n_steps,
        batch_size=args.batch_size,
        n_epochs=args.n_epochs,
        learning_rate=args.learning_rate,
        gamma=args.gamma,
        gae_lambda=args.gae_lambda,
    )
    n_evals = args.steps // args.eval_every
    curves = {m: np.zeros((len(args.seeds), n_evals)) for m in METHODS}
    for method in METHODS:
        started = time.perf_counter()
        for row, seed in enumerate(args.seeds):
            model = make_model(method, seed, env_kwargs, args.n_envs, hyperparams)
            for i in range(n_evals):
                model.learn(args.eval_every, reset_num_timesteps=False)
                curves[method][row, i] = evaluate(model, env_kwargs, args.episodes, seed=100_000 + 1_000 * seed)
        print(f"# {method}: {len(args.seeds)} seeds in {time.perf_counter() - started:.0f} s", flush=True)
    return curves


def report(curves: dict[str, np.ndarray], eval_every: int) -> str:
    """The table of mean ± SEM per evaluation and the final comparison."""
    n_seeds, n_evals = curves[METHODS[0]].shape
    lines = [f"{'steps':>8}  " + "  ".join(f"{m:>16}" for m in METHODS)]
    for i in range(n_evals):
        cells = [f"{curves[m][:, i].mean():.2f} ± {sem(curves[m][:, i]):.2f}" for m in METHODS]
        lines.append(f"{(i + 1) * eval_every:>8}  " + "  ".join(f"{c:>16}" for c in cells))
    final = curves["asym-ppo"][:, -1] - curves["ppo-executor"][:, -1]
    auc = curves["asym-ppo"].mean(axis=1) - curves["ppo-executor"].mean(axis=1)
    lines.append(
        f"final asym-ppo - ppo-executor: {final.mean():+.2f} ± {sem(final):.2f} (paired SEM, {n_seeds} seeds); "
        f"area under the curve: {auc.mean():+.2f} ± {sem(auc):.2f}"
    )
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    """The benchmark's options (the same names and meanings as ``sb3-vlog train``'s)."""
    parser = CommandParser(prog="python benchmarks/asym_ppo.py", description=__doc__.splitlines()[0])
    add_seeds(parser, list(range(5)), what="the seeds of every method")
    parser.add_argument("--steps", type=int, default=12_288, help="env steps per run")
    parser.add_argument("--eval-every", type=int, default=2_048, help="env steps between evaluations")
    parser.add_argument("--episodes", type=int, default=20, help="evaluation episodes")
    parser.add_argument("--noise", type=float, default=0.5, help="the executor's sensor noise (obs_noise)")
    parser.add_argument("--n-envs", type=int, default=4)
    parser.add_argument("--n-steps", type=int, default=256, help="PPO rollout steps per env")
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--n-epochs", type=int, default=10)
    parser.add_argument("--learning-rate", type=float, default=1e-3)
    parser.add_argument("--gamma", type=float, default=0.98)
    parser.add_argument("--gae-lambda", type=float, default=0.95)
    add_threads(parser, what="the benchmark")
    return parser


def main(argv: list[str] | None = None) -> None:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.steps < args.eval_every:
        parser.error("--steps must be at least --eval-every")
    set_threads(args.threads)
    print(
        f"# noisy point mass, obs_noise={args.noise}, {len(args.seeds)} seeds, {args.steps} steps, "
        f"gae_lambda={args.gae_lambda}; mean return ± SEM over seeds ({args.episodes} episodes each)"
    )
    print(report(run(args), args.eval_every))


if __name__ == "__main__":
    main()
