"""AsymmetricPPO learns the noisy point mass (continuous actions) from the executor alone."""

import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_vlog.envs.point_mass import NoisyPointMassEnv
from sb3_vlog.ppo import AsymmetricPPO

# the benchmark's settings (benchmarks/asym_ppo.py), at a budget of 6 rollouts
HYPERPARAMS = dict(n_steps=256, batch_size=256, n_epochs=10, learning_rate=1e-3, gamma=0.98, gae_lambda=0.95)


@pytest.mark.slow
def test_asymmetric_ppo_steers_the_point_mass_from_the_noisy_sensor() -> None:
    env = make_vec_env(NoisyPointMassEnv, n_envs=4, seed=0)
    model = AsymmetricPPO("MultiInputPolicy", env, seed=0, device="cpu", **HYPERPARAMS)
    eval_env = make_vec_env(NoisyPointMassEnv, n_envs=1, seed=1_000)
    untrained, _ = evaluate_policy(model, eval_env, n_eval_episodes=20, deterministic=True)
    model.learn(6 * 1024)
    # the actor never sees the oracle: evaluate it on executor-only observations
    returns, successes = [], []
    for seed in range(20):
        single = NoisyPointMassEnv()
        obs, _ = single.reset(seed=2_000 + seed)
        total, truncated = 0.0, False
        while not truncated:
            action, _ = model.predict({"observation": obs["observation"]}, deterministic=True)
            obs, reward, _, truncated, info = single.step(action)
            total += reward
        returns.append(total)
        successes.append(info["is_success"])
    # a random policy scores about -82, a hand-tuned controller on the noisy sensor about -13
    assert untrained < -25.0  # it barely moves: about -38
    assert np.mean(returns) > -20.0, (untrained, np.mean(returns))
    assert np.mean(successes) > 0.1  # about 3% for a policy that does not move
