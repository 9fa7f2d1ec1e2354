"""The paper's evaluation protocol run in parallel, checkpoints and resumed runs."""

import csv
import json
import pickle
import time
from pathlib import Path

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_vlog import VLOGDQN, AsymmetricPPO, BaselineDQN, MaskableAsymmetricPPO
from sb3_vlog.experiments.checkpoint import checkpoint_state_path, load_checkpoint_state
from sb3_vlog.experiments.evaluation import (
    PaperEvalCallback,
    acting_on_prior_mean,
    eval_protocols,
    evaluate_episodes,
    make_eval_vec_env,
    paper_eval_freq,
)
from sb3_vlog.experiments.runner import make_env, resume_experiment, run_experiment

MAZE = "sb3_vlog/Maze-v0"
SHORT_MAZE = {"max_episode_steps": 60}
SMALL = {"learning_starts": 200, "policy_kwargs": {"hidden_size": 32}, "target_update_interval": 200}
SMALL_PPO = {"n_steps": 120, "batch_size": 60, "n_epochs": 2, "policy_kwargs": {"net_arch": [32]}}


BANDIT = "sb3_vlog/OracleHintBandit-v0"


def sequential_episode(model: VLOGDQN | BaselineDQN, env_id: str, env_kwargs: dict, seed: int) -> tuple[float, int]:
    """One greedy episode on a fresh env seeded ``seed``, one ``predict`` at a time."""
    env = make_env(env_id, env_kwargs)
    obs, _ = env.reset(seed=seed)
    total, length, done = 0.0, 0, False
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, _ = env.step(int(action))
        total += float(reward)
        length += 1
        done = terminated or truncated
    return total, length


def test_paper_eval_interval() -> None:
    assert paper_eval_freq(4_000_000) == 20_000
    assert paper_eval_freq(100_000) == 5_000
    assert paper_eval_freq(3_000) == 5_000


@pytest.mark.parametrize("algo", [VLOGDQN, BaselineDQN])
@pytest.mark.parametrize(("env_id", "env_kwargs"), [(BANDIT, {}), (MAZE, SHORT_MAZE)])
def test_parallel_evaluation_returns_the_sequential_episodes(algo: type[VLOGDQN], env_id: str, env_kwargs: dict) -> None:
    model = algo(
        "MultiInputPolicy",
        make_env(env_id, env_kwargs),
        learning_starts=100,
        train_freq=1,
        learning_rate=1e-3,
        seed=3,
        policy_kwargs={"hidden_size": 32},
    )
    model.learn(800)
    n = 16
    vec = make_eval_vec_env(lambda: make_env(env_id, env_kwargs), n)
    returns, lengths, successes = evaluate_episodes(model, vec, seed=100, deterministic=True)
    expected = [sequential_episode(model, env_id, env_kwargs, 100 + i) for i in range(n)]
    # the VecEnv sums rewards in float32, the sequential loop in float64
    np.testing.assert_allclose(returns, [r for r, _ in expected], rtol=1e-6)
    np.testing.assert_array_equal(lengths, [length for _, length in expected])
    assert set(successes) <= {0.0, 1.0}
    if env_id == BANDIT:
        assert 0 < np.sum(returns) < n  # the seeds draw different contexts: some right, some wrong
    # SB3's own evaluate_policy accepts the same VecEnv and plays the same episodes
    vec.seed(100)
    sb3_returns, _ = evaluate_policy(model, vec, n_eval_episodes=n, deterministic=True, return_episode_rewards=True)
    np.testing.assert_allclose(sorted(sb3_returns), sorted(returns), rtol=1e-6)


def test_greedy_and_epsilon_protocols_are_recorded(tmp_path: Path) -> None:
    model = VLOGDQN(
        "MultiInputPolicy", make_env(MAZE, SHORT_MAZE), learning_starts=50, seed=0, policy_kwargs={"hidden_size": 16}
    )
    vec = make_eval_vec_env(lambda: make_env(MAZE, SHORT_MAZE), 4)
    callback = PaperEvalCallback(vec, eval_freq=100, seed=7, log_path=tmp_path, total_timesteps=248)
    model.learn(248, callback=callback)
    data = np.load(tmp_path / "evaluations.npz")
    assert data["timesteps"].tolist() == [100, 200, 248]  # every eval_freq steps and at the end
    for key in ("results", "ep_lengths", "successes", "eps_results", "eps_ep_lengths", "eps_successes"):
        assert data[key].shape == (3, 4), key
    assert (data["eval_wall_s"] > 0).all()
    with pytest.raises(ValueError, match="eval_freq"):
        PaperEvalCallback(vec, eval_freq=0)
    with pytest.raises(ValueError, match="protocols"):
        PaperEvalCallback(vec, eval_freq=10, protocols=("sideways",))


def test_a_sampling_vlog_run_also_evaluates_its_greedy_policy_on_the_prior_mean(tmp_path: Path) -> None:
    """With deterministic_latent="sample" greedy acting is stochastic: "prior_mean" is the argmax at the prior mean."""
    sampling = {**SMALL, "policy_kwargs": {"hidden_size": 16, "deterministic_latent": "sample"}}
    run_experiment(MAZE, "vlog", seed=0, steps=600, out_dir=tmp_path / "s", hyperparams=sampling, eval_freq=300,
                   n_eval_episodes=3, env_kwargs=SHORT_MAZE)  # fmt: skip
    data = np.load(tmp_path / "s" / "evaluations.npz")
    for key in ("mean_results", "mean_ep_lengths", "mean_successes"):
        assert data[key].shape == (2, 3), key
    config = json.loads((tmp_path / "s" / "config.json").read_text())
    assert config["eval_protocols"] == ["greedy", "epsilon", "prior_mean"]
    model = VLOGDQN.load(tmp_path / "s" / "model.zip")
    assert eval_protocols(model) == ("greedy", "epsilon", "prior_mean")
    obs = {"observation": np.tile(model.observation_space["observation"].sample(), (64, 1))}
    with acting_on_prior_mean(model):  # deterministic: 64 copies of one state get one action
        assert len(set(model.predict(obs, deterministic=True)[0].tolist())) == 1
    assert model.q_net.deterministic_latent == "sample"  # restored after the block
    # a Baseline, or VLOG acting on its mean already, has a deterministic greedy policy: the paper's two protocols
    run_experiment(MAZE, "baseline", seed=0, steps=300, out_dir=tmp_path / "b", hyperparams=SMALL, eval_freq=300,
                   n_eval_episodes=2, env_kwargs=SHORT_MAZE)  # fmt: skip
    assert "mean_results" not in np.load(tmp_path / "b" / "evaluations.npz").files


def test_a_3000_step_maze_run_finishes_quickly(tmp_path: Path) -> None:
    result = run_experiment(MAZE, "vlog", steps=3_000, out_dir=tmp_path, hyperparams={"learning_starts": 1_000})
    assert result.completed and result.timesteps == [3_000]  # one evaluation: at the end (interval 5,000)
    assert len(result.success_rates) == len(result.eps_success_rates) == 1
    config = json.loads((tmp_path / "config.json").read_text())
    assert config["hyperparams"]["buffer_size"] == 3_000  # the replay holds the whole run
    assert config["eval_freq"] == 5_000
    assert result.eval_wall_time_s < result.wall_time_s
    for name in ("monitor.csv", "evaluations.npz", "train_stats.csv", "model.zip", "result.json"):
        assert (tmp_path / name).exists(), name


class StopAt(BaseCallback):
    """Stops training at an env step, as a killed process would (mid-rollout)."""

    def __init__(self, at: int) -> None:
        super().__init__()
        self.at = at

    def _on_step(self) -> bool:
        return self.num_timesteps < self.at


def monitor_rows(run_dir: Path) -> list[list[str]]:
    with open(run_dir / "monitor.csv") as f:
        return [row[:2] for row in csv.reader(f)][2:]  # reward and length; the wall-clock column differs


@pytest.mark.parametrize(
    ("algo", "env_id", "env_kwargs"),
    [
        ("vlog", MAZE, SHORT_MAZE),
        ("baseline", MAZE, SHORT_MAZE),
        ("asym-ppo", MAZE, SHORT_MAZE),
        ("asym-ppo-masked", "sb3_vlog/MaskedHint-v0", {}),  # raises on an action its mask forbids
    ],
)
def test_a_resumed_run_equals_one_uninterrupted_run(tmp_path: Path, algo: str, env_id: str, env_kwargs: dict) -> None:
    on_policy = algo.startswith("asym-ppo")  # its checkpoint has no replay buffer
    settings = dict(
        steps=2_400,
        hyperparams=SMALL_PPO if on_policy else SMALL,
        eval_freq=600,
        n_eval_episodes=3,
        checkpoint_freq=500,
        env_kwargs=env_kwargs,
    )
    whole = run_experiment(env_id, algo, seed=1, out_dir=tmp_path / "whole", **settings)
    cut = run_experiment(env_id, algo, seed=1, out_dir=tmp_path / "cut", callbacks=[StopAt(1_333)], **settings)
    assert not cut.completed and not (tmp_path / "cut" / "result.json").exists()
    earlier = load_checkpoint_state(tmp_path / "cut")["wall_time_s"]
    assert 0 < earlier <= cut.wall_time_s
    started = time.perf_counter()
    resumed = resume_experiment(tmp_path / "cut")
    session = time.perf_counter() - started
    assert resumed.completed
    # the run's training time adds this session to the earlier one, up to the checkpoint it resumed from
    assert earlier < resumed.wall_time_s <= earlier + session
    assert json.loads((tmp_path / "cut" / "result.json").read_text())["wall_time_s"] == resumed.wall_time_s
    # bit for bit: the parameters, the evaluations and the training episodes
    cls = {"vlog": VLOGDQN, "baseline": BaselineDQN, "asym-ppo": AsymmetricPPO, "asym-ppo-masked": MaskableAsymmetricPPO}[algo]
    a, b = cls.load(tmp_path / "whole" / "model.zip"), cls.load(tmp_path / "cut" / "model.zip")
    for (name, x), (_, y) in zip(a.policy.state_dict().items(), b.policy.state_dict().items(), strict=True):
        assert th.equal(x, y), name
    assert a.num_timesteps == b.num_timesteps == 2_400 and a._n_updates == b._n_updates
    eval_a, eval_b = np.load(tmp_path / "whole" / "evaluations.npz"), np.load(tmp_path / "cut" / "evaluations.npz")
    for key in ("timesteps", "results", "ep_lengths", "eps_results", "eps_ep_lengths"):
        np.testing.assert_array_equal(eval_a[key], eval_b[key], err_msg=key)
    assert resumed.mean_returns == whole.mean_returns
    assert monitor_rows(tmp_path / "whole") == monitor_rows(tmp_path / "cut")
    if algo == "vlog":
        assert a.beta == b.beta


def test_a_checkpoint_without_its_training_time_resumes_with_a_warning(tmp_path: Path) -> None:
    settings = dict(steps=900, hyperparams=SMALL, checkpoint_freq=300, eval_freq=450, n_eval_episodes=2, env_kwargs=SHORT_MAZE)
    run_experiment(MAZE, "baseline", out_dir=tmp_path, callbacks=[StopAt(400)], **settings)
    state_path = checkpoint_state_path(tmp_path)
    state = pickle.loads(state_path.read_bytes())
    del state["wall_time_s"]  # as sb3_vlog wrote checkpoints before it recorded the training time
    state_path.write_bytes(pickle.dumps(state))
    started = time.perf_counter()
    with pytest.warns(UserWarning, match="wall_time_s counts this session only"):
        resumed = resume_experiment(tmp_path)
    assert resumed.completed and 0 < resumed.wall_time_s <= time.perf_counter() - started


def test_a_kill_between_the_checkpoint_renames_resumes_from_the_previous_checkpoint(tmp_path: Path) -> None:
    settings = dict(steps=900, hyperparams=SMALL, checkpoint_freq=300, eval_freq=450, n_eval_episodes=2, env_kwargs=SHORT_MAZE)
    whole = run_experiment(MAZE, "baseline", out_dir=tmp_path / "whole", **settings)
    cut = tmp_path / "cut"
    run_experiment(MAZE, "baseline", out_dir=cut, callbacks=[StopAt(700)], **settings)
    # killed after "checkpoint -> checkpoint.old" and before "checkpoint.tmp -> checkpoint"
    (cut / "checkpoint").rename(cut / "checkpoint.old")
    (cut / "checkpoint.tmp").mkdir()
    (cut / "checkpoint.tmp" / "state.pkl").write_bytes(b"cut short")
    resumed = resume_experiment(cut)
    assert resumed.completed and not (cut / "checkpoint.old").exists()
    assert resumed.mean_returns == whole.mean_returns
    assert monitor_rows(tmp_path / "whole") == monitor_rows(cut)


def test_resume_needs_a_checkpoint(tmp_path: Path) -> None:
    run_experiment(MAZE, "baseline", steps=300, out_dir=tmp_path, hyperparams=SMALL, checkpoint_freq=0, env_kwargs=SHORT_MAZE)
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        resume_experiment(tmp_path)
    with pytest.raises(FileNotFoundError, match="not a run directory"):
        resume_experiment(tmp_path / "nothing")


def test_parallel_evaluation_honours_action_masks() -> None:
    # MaskedHint raises on an invalid action, so finishing every episode shows the masks were applied
    env_id = "sb3_vlog/MaskedHint-v0"
    model = VLOGDQN("MultiInputPolicy", make_env(env_id), learning_starts=50, seed=0, policy_kwargs={"hidden_size": 16})
    model.learn(100)
    vec = make_eval_vec_env(lambda: make_env(env_id), 8)
    for deterministic in (True, False):
        returns, lengths, _ = evaluate_episodes(model, vec, seed=5, deterministic=deterministic)
        assert np.isfinite(returns).all() and (lengths >= 1).all()
