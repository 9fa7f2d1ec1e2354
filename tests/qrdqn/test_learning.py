"""VLOGQRDQN learns the oracle-hint bandit at VLOGDQN's budget and threshold (tests/vlog/test_learning.py).

VLOGDQN's settings with 8 quantiles and learning rate 3e-3 (success 0.98 / 0.90 on seeds 0 / 1).
Measured at VLOGDQN's learning rate 1e-3: 8 quantiles 0.93 / 0.85; 32 quantiles 0.71-0.76 and
sb3-contrib's default 200 quantiles 0.58-0.76 (seeds 0-2), and 200 quantiles cost about 0.2 s a
gradient step on this machine. VLOGDQN itself gets 0.91-0.96 (seeds 0-2).
"""

import pytest
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_vlog.envs.toy import OracleHintBandit
from sb3_vlog.qrdqn import VLOGQRDQN

BUDGET = 1_200
THRESHOLD = 0.85


@pytest.mark.slow
def test_vlog_qrdqn_solves_the_hint_bandit() -> None:
    model = VLOGQRDQN(
        "MultiInputPolicy",
        OracleHintBandit(),
        learning_starts=200,
        train_freq=1,
        learning_rate=3e-3,
        batch_size=64,
        seed=0,
        policy_kwargs=dict(hidden_size=64, n_quantiles=8),
    ).learn(BUDGET)
    # reward 1 for the right action, else 0: the mean greedy return is the success rate
    eval_env = make_vec_env(OracleHintBandit, n_envs=1, seed=10_000)
    success, _ = evaluate_policy(model, eval_env, n_eval_episodes=400, deterministic=True)
    assert success >= THRESHOLD, f"VLOGQRDQN success {success:.3f} < {THRESHOLD} after {BUDGET} steps"
