"""Train VLOG on the oracle-hint bandit and act without the oracle.

python examples/quickstart.py [--steps 1200]
"""

import argparse

from sb3_vlog import VLOGDQN
from sb3_vlog.envs.toy import OracleHintBandit


def main(steps: int) -> float:
    env = OracleHintBandit()
    model = VLOGDQN(
        "MultiInputPolicy",
        env,
        learning_starts=200,
        train_freq=1,
        learning_rate=1e-3,
        batch_size=64,
        policy_kwargs=dict(hidden_size=64),
        seed=0,
    )
    model.learn(steps)
    hits = 0
    for episode in range(200):
        obs, info = env.reset(seed=1_000 + episode)
        executor = {"observation": obs["observation"]}  # no oracle when acting
        action, _ = model.predict(executor, deterministic=True)
        hits += int(action) == int(env.key[info["context"]])
    success = hits / 200
    print(
        f"VLOG after {steps} steps: right action in {success:.0%} of the contexts, "
        f"beta {model.beta:.2e}"
    )
    return success


def build_parser() -> argparse.ArgumentParser:
    """The example's options."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1_200)
    return parser


if __name__ == "__main__":
    main(build_parser().parse_args().steps)
