"""The trial-eval callback: it reports every evaluation and a median pruner stops a run worse than earlier trials."""

from __future__ import annotations

import optuna
import pytest
from optuna.trial import TrialState

from sb3_vlog import VLOGDQN
from sb3_vlog.envs.toy import OracleHintBandit
from sb3_vlog.tune.callbacks import TrialEvalCallback
from sb3_vlog.tune.objective import run_seeds
from sb3_vlog.tune.study import PRUNE_REASON_ATTR, SearchConfig, run_trial


def study_after(value: float) -> optuna.Study:
    """A study whose one earlier trial returned ``value`` at steps 50 and 100, with a median pruner."""
    study = optuna.create_study(direction="maximize", pruner=optuna.pruners.MedianPruner(n_startup_trials=1, n_warmup_steps=0))
    dist = optuna.distributions.FloatDistribution(0, 1)
    study.add_trial(
        optuna.trial.create_trial(
            value=value, params={"x": 0.5}, distributions={"x": dist}, intermediate_values={50: value, 100: value}
        )
    )
    return study


def model() -> VLOGDQN:
    # learning never starts: the policy stays random (a mean return near 1/8 on the bandit)
    return VLOGDQN("MultiInputPolicy", OracleHintBandit(), learning_starts=10_000, seed=0, policy_kwargs=dict(hidden_size=16))


@pytest.mark.parametrize("earlier, pruned", [(1.0, True), (0.0, False)])
def test_a_run_below_the_median_is_pruned_at_its_first_evaluation(earlier: float, pruned: bool) -> None:
    study = study_after(earlier)
    trial = study.ask()
    callback = TrialEvalCallback(trial, OracleHintBandit(), eval_freq=50, n_eval_episodes=20)
    agent = model().learn(100, callback=callback)
    assert callback.is_pruned is pruned
    if pruned:  # stopped right after the first evaluation, which scored below the earlier 1.0
        assert agent.num_timesteps == 50 and callback.timesteps == [50] and callback.pruned_at == 50
        assert callback.mean_returns[0] < 1.0
    else:
        assert agent.num_timesteps == 100 and callback.timesteps == [50, 100]
    frozen = study._storage.get_trial(trial._trial_id)
    assert frozen.intermediate_values == dict(zip(callback.timesteps, callback.mean_returns, strict=True))


def test_a_pruned_search_trial_is_recorded_as_pruned_with_its_reason() -> None:
    study = study_after(1.0)
    config = SearchConfig(env_id="sb3_vlog/OracleHintBandit-v0", algo="vlog", steps=100, seeds=[0, 1], eval_freq=50)
    hyperparams = {"learning_starts": 10_000, "policy_kwargs": {"hidden_size": 16}}
    seeds_run: list[int] = []

    def objective(trial: optuna.Trial) -> float:
        def runner(*args, **kwargs):
            seeds_run.append(kwargs["seed"])
            from sb3_vlog.experiments import run_experiment

            return run_experiment(*args, **kwargs)

        run_seeds(trial, config, hyperparams, prune=True, run_fn=runner)
        raise AssertionError("not pruned")

    frozen = run_trial(study, objective, study.ask())
    assert frozen.state == TrialState.PRUNED
    assert seeds_run == [0]  # the second seed never ran
    assert "below the pruner's threshold" in frozen.user_attrs[PRUNE_REASON_ATTR]
    assert frozen.value == pytest.approx(frozen.intermediate_values[50])  # Optuna keeps the last report
