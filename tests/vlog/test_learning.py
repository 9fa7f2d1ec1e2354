"""A small seeded learning run where the oracle matters: VLOG reaches the threshold, the no-oracle ablation does not."""

import pytest

from sb3_vlog import VLOGDQN
from sb3_vlog.envs.toy import OracleHintBandit

BUDGET = 1_200
THRESHOLD = 0.85


def success_rate(model: VLOGDQN, n: int = 400) -> float:
    env = OracleHintBandit()
    hits = 0
    for i in range(n):
        obs, info = env.reset(seed=10_000 + i)
        action, _ = model.predict({"observation": obs["observation"]}, deterministic=True)
        hits += int(action) == int(env.key[info["context"]])
    return hits / n


def make_model(seed: int, posterior_input: str = "oracle", precision: str = "fp32") -> VLOGDQN:
    """The bandit's learning settings, untrained."""
    return VLOGDQN(
        "MultiInputPolicy",
        OracleHintBandit(),
        learning_starts=200,
        train_freq=1,
        learning_rate=1e-3,
        batch_size=64,
        seed=seed,
        policy_kwargs=dict(hidden_size=64, posterior_input=posterior_input),
        precision=precision,
    )


def train(posterior_input: str, seed: int, precision: str = "fp32") -> VLOGDQN:
    return make_model(seed, posterior_input, precision).learn(BUDGET)


@pytest.mark.slow
@pytest.mark.parametrize("precision", ["fp32", "bf16"])  # bf16: learning stays intact (falls back to fp32 without bf16 units)
def test_vlog_beats_the_no_oracle_ablation_on_the_hint_bandit(precision: str) -> None:
    vlog = success_rate(train("oracle", seed=0, precision=precision))
    no_oracle = success_rate(train("executor", seed=0, precision=precision))
    assert vlog >= THRESHOLD, f"VLOG success {vlog:.3f} < {THRESHOLD} after {BUDGET} steps"
    assert no_oracle < THRESHOLD, (
        f"no-oracle ablation reached {no_oracle:.3f} >= {THRESHOLD}: the task no longer needs the oracle"
    )
    assert vlog - no_oracle > 0.2
