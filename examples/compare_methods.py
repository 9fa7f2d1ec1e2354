"""Every comparison method on the oracle-hint bandit, one API, the same hyperparameters.

python examples/compare_methods.py [--steps 1200]
"""

import argparse
import tempfile
from pathlib import Path

from sb3_vlog import OPDDQN, VLOGDQN, BaselineDQN, OracleDQN, SuphxDQN
from sb3_vlog.envs.toy import OracleHintBandit

COMMON = dict(
    learning_starts=200, train_freq=1, learning_rate=1e-3, batch_size=64, seed=0
)


def success_rate(model, needs_oracle: bool = False) -> float:
    env = OracleHintBandit()
    hits = 0
    for episode in range(200):
        obs, info = env.reset(seed=1_000 + episode)
        observation = obs if needs_oracle else {"observation": obs["observation"]}
        action, _ = model.predict(observation, deterministic=True)
        hits += int(action) == int(env.key[info["context"]])
    return hits / 200


def main(steps: int) -> dict[str, float]:
    results = {}
    policy_kwargs = dict(hidden_size=64)
    for name, cls, extra in [
        ("vlog", VLOGDQN, {}),
        (
            "vlog-no-oracle",
            VLOGDQN,
            {"policy_kwargs": dict(hidden_size=64, posterior_input="executor")},
        ),
        ("baseline", BaselineDQN, {}),
        ("suphx", SuphxDQN, {}),
    ]:
        model = cls(
            "MultiInputPolicy",
            OracleHintBandit(),
            **{"policy_kwargs": policy_kwargs, **COMMON, **extra},
        )
        results[name] = success_rate(model.learn(steps))
    teacher = OracleDQN(
        "MultiInputPolicy", OracleHintBandit(), policy_kwargs=policy_kwargs, **COMMON
    ).learn(steps)
    results["oracle (cheating)"] = success_rate(teacher, needs_oracle=True)
    with tempfile.TemporaryDirectory() as tmp:
        teacher.save(Path(tmp) / "teacher.zip")
        student = OPDDQN(
            "MultiInputPolicy",
            OracleHintBandit(),
            teacher=Path(tmp) / "teacher.zip",
            policy_kwargs=policy_kwargs,
            **COMMON,
        )
        results["opd"] = success_rate(student.learn(steps))
    for name, value in results.items():
        print(f"{name:>18}: {value:.0%}")
    return results


def build_parser() -> argparse.ArgumentParser:
    """The example's options."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1_200)
    return parser


if __name__ == "__main__":
    main(build_parser().parse_args().steps)
