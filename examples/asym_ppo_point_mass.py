"""AsymmetricPPO on the noisy point mass: the critic reads the oracle, the actor not.

python examples/asym_ppo_point_mass.py [--steps 8192]
"""

import argparse
import tempfile
from pathlib import Path

import numpy as np
from stable_baselines3.common.env_util import make_vec_env

from sb3_vlog import AsymmetricPPO
from sb3_vlog.envs.point_mass import NoisyPointMassEnv


def evaluate(model: AsymmetricPPO, episodes: int = 20) -> tuple[float, float]:
    """Mean return and success rate, acting on the noisy position alone."""
    env = NoisyPointMassEnv()
    returns, successes = [], []
    for episode in range(episodes):
        obs, _ = env.reset(seed=1_000 + episode)
        total, truncated = 0.0, False
        while not truncated:
            action, _ = model.predict(
                {"observation": obs["observation"]}, deterministic=True
            )
            obs, reward, _, truncated, info = env.step(action)
            total += reward
        returns.append(total)
        successes.append(info["is_success"])
    return float(np.mean(returns)), float(np.mean(successes))


def main(steps: int) -> float:
    env = make_vec_env(NoisyPointMassEnv, n_envs=4, seed=0)
    model = AsymmetricPPO(
        "MultiInputPolicy",
        env,
        n_steps=256,
        batch_size=256,
        learning_rate=1e-3,
        gamma=0.98,
        seed=0,
    )
    model.learn(steps)
    mean_return, success = evaluate(model)
    print(
        f"AsymmetricPPO after {steps} steps: return {mean_return:.1f} "
        f"(random actions: about -82), success {success:.0%}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        model.save(Path(tmp) / "asym_ppo.zip")
        loaded = AsymmetricPPO.load(Path(tmp) / "asym_ppo.zip")  # no env needed to act
    assert evaluate(loaded, episodes=2) == evaluate(model, episodes=2)
    return mean_return


def build_parser() -> argparse.ArgumentParser:
    """The example's options."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=8_192)
    return parser


if __name__ == "__main__":
    main(build_parser().parse_args().steps)
