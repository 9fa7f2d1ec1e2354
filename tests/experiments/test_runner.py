"""The experiment runner, `sb3-vlog train` and `sb3-vlog plot`."""

import json
from pathlib import Path

import numpy as np
import pytest

from sb3_vlog.commands import main
from sb3_vlog.experiments import run_experiment
from sb3_vlog.experiments.algos import env_defaults, get_method, parse_assignments
from sb3_vlog.experiments.plotting import RunCurve, find_runs, mean_sem, seed_tails

SMALL = ["learning_starts=50", "policy_kwargs.hidden_size=16", "train_freq=1"]


def test_parse_assignments_nests_and_reads_literals() -> None:
    parsed = parse_assignments(["learning_starts=1000", "policy_kwargs.hidden_size=64", "target_kl=None", "name=abc"])
    assert parsed == {"learning_starts": 1000, "policy_kwargs": {"hidden_size": 64}, "target_kl": None, "name": "abc"}
    with pytest.raises(ValueError, match="key=value"):
        parse_assignments(["learning_starts"])


def test_unknown_method_and_teacher_errors() -> None:
    with pytest.raises(ValueError, match="unknown method 'dqn'"):
        get_method("dqn")
    with pytest.raises(ValueError, match="--teacher"):
        run_experiment("sb3_vlog/OracleHintBandit-v0", "opd", steps=10)
    with pytest.raises(ValueError, match="only used by the opd method"):
        run_experiment("sb3_vlog/OracleHintBandit-v0", "vlog", steps=10, teacher="x.zip")


def test_paper_architecture_per_env() -> None:
    assert env_defaults("sb3_vlog/Maze-v0")["features_extractor_class"].__name__ == "MLPEncoder"
    assert env_defaults("sb3_vlog/NoisyMinAtar-Breakout-v0")["features_extractor_class"].__name__ == "MinAtarCNN"
    assert env_defaults("sb3_vlog/Mahjong-v0")["hidden_size"] == 1024


def test_paper_policy_kwargs_builds_from_python_the_network_the_runner_builds() -> None:
    import gymnasium as gym

    import sb3_vlog.envs  # noqa: F401
    from sb3_vlog import VLOGDQN, paper_policy_kwargs
    from sb3_vlog.experiments.runner import build_model

    env = gym.make("sb3_vlog/Maze-v0")
    from_python = VLOGDQN("MultiInputPolicy", env, policy_kwargs=paper_policy_kwargs(env), seed=0)
    from_runner = build_model("sb3_vlog/Maze-v0", "vlog", env, seed=0)
    shapes = {k: v.shape for k, v in from_python.policy.state_dict().items()}
    assert shapes == {k: v.shape for k, v in from_runner.policy.state_dict().items()}
    assert type(from_python.q_net.prior_encoder).__name__ == "MLPEncoder"
    # without it, SB3's flatten extractor: a different network
    plain = VLOGDQN("MultiInputPolicy", env, seed=0)
    assert type(plain.q_net.prior_encoder).__name__ == "CombinedExtractor"
    assert paper_policy_kwargs("sb3_vlog/Mahjong-v0")["hidden_size"] == 1024
    with pytest.raises(ValueError, match="'sb3_vlog/OracleHintBandit-v0' is not one of the paper's envs"):
        paper_policy_kwargs("sb3_vlog/OracleHintBandit-v0")
    with pytest.raises(ValueError, match="has no spec"):
        paper_policy_kwargs(env.unwrapped.__class__())


def test_run_without_out_dir_still_reports_evaluations() -> None:
    result = run_experiment(
        "sb3_vlog/OracleHintBandit-v0",
        "vlog",
        steps=200,
        hyperparams=parse_assignments(SMALL),
        n_eval_episodes=3,
        eval_freq=20,
    )
    assert len(result.timesteps) == 10 and result.timesteps[-1] == 200
    assert np.isfinite(result.final_return) and result.final_beta is not None and result.final_kl is not None
    assert result.out_dir is None


def test_train_and_plot_commands(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    for algo in ("vlog", "baseline"):
        for seed in (0, 1):
            out = tmp_path / "runs" / algo / str(seed)
            code = main(
                [
                    *("train", "--env", "sb3_vlog/OracleHintBandit-v0", "--algo", algo, "--seed", str(seed)),
                    *("--steps", "150", "--out", str(out), "--eval-episodes", "2", "--no-progress", "--hp", *SMALL),
                ]
            )
            assert code == 0
            for name in ("config.json", "monitor.csv", "evaluations.npz", "model.zip", "result.json"):
                assert (out / name).exists(), name
            assert list((out / "tb").iterdir())
            config = json.loads((out / "config.json").read_text())
            assert config["hyperparams"]["learning_starts"] == 50
            # every setting the model ran with, the package defaults included, and the versions
            resolved = config["resolved"]["hyperparams"]
            assert resolved["learning_starts"] == 50 and resolved["gamma"] == 0.995
            assert resolved["train_freq"]["unit"] == "step" and isinstance(resolved["train_freq"]["frequency"], int)
            assert resolved.get("prior_kl_scale") == ("beta" if algo == "vlog" else None)
            assert config["resolved"]["optimizer"]["class"] == "Adam"
            assert config["resolved"]["optimizer"]["eps"] == 1e-8
            assert set(config["versions"]) == {"sb3_vlog", "stable_baselines3", "torch", "gymnasium", "numpy"}
    assert "vlog on sb3_vlog/OracleHintBandit-v0 (seed 1, 150 steps): final return" in capsys.readouterr().out
    runs = find_runs([tmp_path / "runs"])
    assert sorted((r.algo, r.seed) for r in runs) == [("baseline", 0), ("baseline", 1), ("vlog", 0), ("vlog", 1)]
    assert main(["plot", str(tmp_path / "runs"), "--out", str(tmp_path / "plots"), "--metric", "success"]) == 0
    assert (tmp_path / "plots" / "sb3_vlog_OracleHintBandit-v0_success.png").stat().st_size > 1000
    with pytest.raises(ValueError, match="no runs"):
        find_runs([tmp_path / "plots"])


def test_mean_sem() -> None:
    mean, sem = mean_sem([np.array([1.0, 2.0, 3.0]), np.array([3.0, 4.0])])
    np.testing.assert_allclose(mean, [2.0, 3.0])
    np.testing.assert_allclose(sem, [np.std([1, 3], ddof=1) / np.sqrt(2)] * 2)


def test_the_longer_runs_go_on_past_the_mean_as_their_own_curves() -> None:
    steps = np.array([10, 20, 30, 40, 50])
    curves = [np.array([0.0, 0.5]), np.array([0.0, 1.0, 1.0, 0.5]), np.array([1.0, 1.0])]
    runs = [RunCurve(Path("r"), "env", "vlog", seed, steps[: len(c)], c, c) for seed, c in enumerate(curves)]
    mean, _ = mean_sem(curves)
    tails = seed_tails(runs, curves, len(mean))
    assert len(tails) == 1  # only seed 1 is longer than the mean
    seed, tail_steps, values = tails[0]
    assert seed == 1
    np.testing.assert_array_equal(tail_steps, [20, 30, 40])  # joins the mean at its last point
    np.testing.assert_array_equal(values, [1.0, 1.0, 0.5])


def test_train_runs_seeds_in_parallel_refuses_to_overwrite_and_resumes(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "runs"
    args = ["train", "--env", "sb3_vlog/OracleHintBandit-v0", "--steps", "120", "--eval-episodes", "2", "--no-progress"]
    assert (
        main([*args, "--algo", "vlog", "baseline", "--seeds", "0", "1", "--jobs", "2", "--out", str(out), "--hp", *SMALL]) == 0
    )
    printed = capsys.readouterr().out
    for algo in ("vlog", "baseline"):
        for seed in (0, 1):
            assert (out / algo / f"seed_{seed}" / "result.json").is_file()
            assert f"{algo} on sb3_vlog/OracleHintBandit-v0 (seed {seed}, 120 steps)" in printed
    # an existing run is never silently replaced
    assert main([*args, "--algo", "vlog", "--seeds", "0", "1", "--out", str(out), "--hp", *SMALL]) == 2
    assert "already holds a run: pass --overwrite" in capsys.readouterr().err
    (out / "vlog" / "seed_0" / "notes.txt").write_text("mine")
    assert (
        main([*args, "--algo", "vlog", "--seed", "0", "--out", str(out / "vlog" / "seed_0"), "--overwrite", "--hp", *SMALL])
        == 0
    )
    assert (out / "vlog" / "seed_0" / "notes.txt").read_text() == "mine"  # --overwrite removes only the run's files
    # finished runs have nothing to resume; bad arguments are one line and exit 2
    assert main(["train", "--resume", str(out)]) == 2
    assert "already finished" in capsys.readouterr().err
    assert main([*args[:3], "--algo", "vlog", "--steps", "0"]) == 2
    assert "--steps must be >= 1" in capsys.readouterr().err
    assert main(["train", "--env", "sb3_vlog/OracleHintBandit-v0", "--algo", "dqn", "--steps", "10"]) == 2
    assert "unknown method 'dqn'" in capsys.readouterr().err


def test_train_resume_continues_an_interrupted_run(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from sb3_vlog.experiments.checkpoint import CHECKPOINT_DIR

    run = tmp_path / "run"
    hp = [*SMALL, "target_update_interval=50"]
    common = ["--env", "sb3_vlog/OracleHintBandit-v0", "--algo", "vlog", "--eval-episodes", "2", "--no-progress"]
    assert main(["train", *common, "--steps", "300", "--out", str(run), "--eval-freq", "100", "--hp", *hp]) == 0
    # make it look interrupted after its checkpoint at step 200: the budget was 300, result.json is gone
    assert (run / CHECKPOINT_DIR / "state.pkl").is_file()
    (run / "result.json").unlink()
    assert main(["train", "--resume", str(run), "--no-progress"]) == 0
    result = json.loads((run / "result.json").read_text())
    assert result["completed"] and result["timesteps"] == [100, 200, 300]
