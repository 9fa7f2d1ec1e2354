"""Seed-batch runs: K ordinary run directories, checkpoints that resume bit for bit, and the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch as th

from sb3_vlog import VLOGDQN, BaselineDQN
from sb3_vlog.experiments.checkpoint import CHECKPOINT_DIR, load_checkpoint_state
from sb3_vlog.experiments.run_lock import RUN_LOCK_FILE, RunLock, RunLockedError
from sb3_vlog.experiments.runner import RUN_FILES, resume_seed_batch, run_seed_batch

from .test_evaluation import StopAt, monitor_rows

MAZE = "sb3_vlog/Maze-v0"
MINATAR = "sb3_vlog/NoisyMinAtar-Breakout-v0"
SHORT_EPISODES = {"max_episode_steps": 60}  # the maze's and MinAtar's
SMALL = {"learning_starts": 200, "policy_kwargs": {"hidden_size": 32}, "target_update_interval": 200}
CLASSES = {"vlog": VLOGDQN, "baseline": BaselineDQN}


SIZES = {MAZE: (1_200, 500, 850), MINATAR: (600, 240, 420)}
"""The runs' env steps, the checkpoint interval (a multiple of train_freq) and where the cut run stops (past
its last checkpoint), per env."""


@pytest.mark.parametrize(("env_id", "algo"), [(MAZE, "vlog"), (MAZE, "baseline"), (MINATAR, "vlog")])
def test_a_resumed_seed_batch_equals_one_uninterrupted_batch(tmp_path: Path, env_id: str, algo: str) -> None:
    hyperparams = SMALL
    if env_id == MINATAR:  # the MinAtar CNN batched, the noisy env checkpointed mid-episode; shorter, smaller batches
        pytest.importorskip("minatar")
        hyperparams = {**SMALL, "learning_starts": 100, "batch_size": 32}
    steps, every, stop = SIZES[env_id]
    settings = dict(
        steps=steps,
        hyperparams=hyperparams,
        eval_freq=400,
        n_eval_episodes=2,
        checkpoint_freq=every,
        env_kwargs=SHORT_EPISODES,
    )
    seeds = [1, 2]
    whole = run_seed_batch(env_id, algo, seeds, out_dirs=[tmp_path / "whole" / str(s) for s in seeds], **settings)
    cut_dirs = [tmp_path / "cut" / str(s) for s in seeds]
    cut = run_seed_batch(env_id, algo, seeds, out_dirs=cut_dirs, callbacks=[[StopAt(stop)], [StopAt(stop)]], **settings)
    assert not any(r.completed for r in cut) and not any((d / "result.json").exists() for d in cut_dirs)
    assert {load_checkpoint_state(d)["num_timesteps"] for d in cut_dirs} == {every}
    # a resume reads every file of every run before it changes any: a missing one in the second run
    # leaves the first run's files (which a resume cuts back to the checkpoint) as they were
    before = {
        d / name: (d / name).read_bytes() for d in cut_dirs for name in ("monitor.csv", "train_stats.csv", "config.json")
    }
    buffer = cut_dirs[1] / CHECKPOINT_DIR / "replay_buffer.pkl"
    buffer.rename(buffer.with_suffix(".aside"))
    with pytest.raises(FileNotFoundError, match=r"replay_buffer\.pkl"):
        resume_seed_batch(cut_dirs)
    assert {path: path.read_bytes() for path in before} == before
    buffer.with_suffix(".aside").rename(buffer)
    resumed = run_seed_batch(env_id, algo, seeds, out_dirs=cut_dirs, resume=True, **settings)
    cls = CLASSES[algo]
    for seed, w, r in zip(seeds, whole, resumed, strict=True):
        assert r.completed and r.seed == seed
        a, b = cls.load(tmp_path / "whole" / str(seed) / "model.zip"), cls.load(tmp_path / "cut" / str(seed) / "model.zip")
        for (name, x), (_, y) in zip(a.policy.state_dict().items(), b.policy.state_dict().items(), strict=True):
            assert th.equal(x, y), name
        assert a.num_timesteps == b.num_timesteps == steps and a._n_updates == b._n_updates
        eval_a = np.load(tmp_path / "whole" / str(seed) / "evaluations.npz")
        eval_b = np.load(tmp_path / "cut" / str(seed) / "evaluations.npz")
        for key in ("timesteps", "results", "ep_lengths", "eps_results", "eps_ep_lengths"):
            np.testing.assert_array_equal(eval_a[key], eval_b[key], err_msg=key)
        assert r.mean_returns == w.mean_returns
        assert monitor_rows(tmp_path / "whole" / str(seed)) == monitor_rows(tmp_path / "cut" / str(seed))
        if algo == "vlog":
            assert a.beta == b.beta
    # the two seeds are two runs, not one run twice
    one, two = (cls.load(tmp_path / "whole" / str(s) / "model.zip") for s in seeds)
    assert not th.equal(next(iter(one.policy.parameters())), next(iter(two.policy.parameters())))


def test_a_seed_batch_locks_its_run_directories_and_a_failed_start_leaves_nothing(tmp_path: Path) -> None:
    settings = dict(steps=1_200, hyperparams=SMALL, eval_freq=400, n_eval_episodes=2, env_kwargs=SHORT_EPISODES)
    dirs = [tmp_path / "batch" / str(s) for s in (1, 2)]
    dirs[1].mkdir(parents=True)
    with RunLock(dirs[1]), pytest.raises(RunLockedError, match="is in use by"):  # another writer holds seed 2's
        run_seed_batch(MAZE, "vlog", [1, 2], out_dirs=dirs, **settings)
    assert not dirs[0].exists() and [p.name for p in dirs[1].iterdir()] == [RUN_LOCK_FILE]
    fresh = [tmp_path / "new" / "batch" / str(s) for s in (1, 2)]
    clipped = {**SMALL, "max_grad_norm": 10.0}  # the batch refuses it once the models are built
    with pytest.raises(ValueError, match="does not clip"):
        run_seed_batch(MAZE, "vlog", [1, 2], out_dirs=fresh, **{**settings, "hyperparams": clipped})
    assert not (tmp_path / "new").exists()


def check_run_dir(run_dir: Path, algo: str, seed: int, steps: int) -> dict:
    """What a finished run directory holds, whatever trained it; returns its config."""
    for name in RUN_FILES:
        assert (run_dir / name).is_file(), f"{run_dir} lacks {name}"
    config = json.loads((run_dir / "config.json").read_text())
    assert (config["algo"], config["seed"], config["steps"]) == (algo, seed, steps)
    result = json.loads((run_dir / "result.json").read_text())
    assert result["completed"] and result["seed"] == seed and result["steps"] == steps
    evaluations = np.load(run_dir / "evaluations.npz")
    assert evaluations["timesteps"][-1] == steps
    assert len(monitor_rows(run_dir)) > 1 and (run_dir / "train_stats.csv").read_text().count("\n") > 1
    model = CLASSES[algo].load(run_dir / "model.zip")
    assert model.num_timesteps == steps
    obs = model.observation_space.sample()
    action, _ = model.predict(obs, deterministic=True)
    assert model.action_space.contains(int(action))
    config.pop("seed")
    return {"config": config, "evaluations": sorted(evaluations.files), "result": sorted(result)}


@pytest.mark.parametrize("algo", ["vlog"])
def test_a_cli_maze_seed_batch_writes_two_ordinary_runs(tmp_path: Path, algo: str) -> None:
    from sb3_vlog.commands import main

    common = [
        "--env", MAZE, "--algo", algo, "--steps", "3000", "--eval-episodes", "2", "--no-progress",
        "--env-kwargs", "max_episode_steps=200", "--hp", "learning_starts=1000", "policy_kwargs.hidden_size=32",
    ]  # fmt: skip
    assert main(["train", *common, "--seeds", "0", "1", "--seed-batch", "2", "--out", str(tmp_path / "batch")]) == 0
    assert main(["train", *common, "--seed", "0", "--out", str(tmp_path / "alone")]) == 0
    alone = check_run_dir(tmp_path / "alone", algo, 0, 3000)
    for seed in (0, 1):
        assert check_run_dir(tmp_path / "batch" / algo / f"seed_{seed}", algo, seed, 3000) == alone


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--algo", "oracle"], "--seed-batch runs vlog, vlog-no-oracle and baseline only, not oracle"),
        (
            ["--algo", "vlog", "--hp", "max_grad_norm=10"],
            "--seed-batch with --algo vlog on sb3_vlog/Maze-v0: SeedBatch does not clip",
        ),
        (["--algo", "vlog", "--seed-batch", "0"], "argument --seed-batch: expected an integer >= 1"),
    ],
)
def test_what_the_seed_batch_cannot_run_is_one_line_before_any_run(
    extra: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from sb3_vlog.commands import main

    argv = ["train", "--env", MAZE, "--seeds", "0", "1", "--seed-batch", "2", "--steps", "100", "--out", str(tmp_path)]
    assert main([*argv, *extra]) == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(errors) == 1 and message in errors[0], errors
    assert not any(tmp_path.iterdir())  # nothing ran
