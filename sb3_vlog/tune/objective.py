"""Trial functions: train a method once per seed with :func:`~sb3_vlog.experiments.run_experiment` and score it."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import optuna
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_vlog.common.settings import merge, to_json_value
from sb3_vlog.experiments.runner import ExperimentResult, default_eval_freq, make_env, run_experiment
from sb3_vlog.tune.callbacks import TrialEvalCallback
from sb3_vlog.tune.envs import import_env_modules, register_toy_envs
from sb3_vlog.tune.hyperparams import get_sampler
from sb3_vlog.tune.study import PLAN_KEY_ATTR, BetaStudyConfig, RunSpec, SearchConfig

RunFn = Callable[..., ExperimentResult]


@dataclass
class SeedResult:
    """
    One seed of a trial.

    :param seed: the seed
    :param final_return: the last evaluation's mean return
    :param auc_return: the mean of all evaluations (area under the learning curve / its length)
    :param final_beta: beta at the end (VLOG methods), else None
    :param final_kl: the last logged KL (VLOG methods), else None
    :param timesteps: env steps of the evaluations
    :param mean_returns: mean return of each evaluation
    :param wall_time_s: seconds the run took
    """

    seed: int
    final_return: float
    auc_return: float
    final_beta: float | None
    final_kl: float | None
    timesteps: list[int]
    mean_returns: list[float]
    wall_time_s: float


def run_seeds(
    trial: optuna.Trial,
    spec: RunSpec,
    hyperparams: dict[str, Any],
    prune: bool,
    device: str = "auto",
    progress_bar: bool = False,
    run_fn: RunFn = run_experiment,
) -> list[SeedResult]:
    """
    Train ``spec.algo`` on ``spec.env_id`` once per seed (one after the other), evaluating every
    ``eval_freq`` env steps with :class:`~sb3_vlog.tune.callbacks.TrialEvalCallback` (greedy
    episodes on an env seeded ``seed + 10_000``, as the runner's own evaluation) and reporting each
    evaluation to ``trial``.

    :param trial: the running trial
    :param spec: what to train
    :param hyperparams: the method's arguments for this trial
    :param prune: stop and raise ``optuna.TrialPruned`` when the trial's pruner says so
    :param device: torch device
    :param progress_bar: SB3's progress bar for each run
    :param run_fn: the runner (``run_experiment``; tests may pass another with its signature)
    :return: one result per seed
    :raises optuna.TrialPruned: when pruned
    :raises FloatingPointError: when an evaluation return or the final KL is NaN/inf
    """
    register_toy_envs()
    import_env_modules(spec.env_modules)
    env_kwargs = spec.parsed_env_kwargs()
    eval_freq = spec.eval_freq or default_eval_freq(spec.steps)
    results: list[SeedResult] = []
    for index, seed in enumerate(spec.seeds):
        eval_env = DummyVecEnv([lambda: make_env(spec.env_id, env_kwargs)])
        eval_env.seed(seed + 10_000)
        evaluation = TrialEvalCallback(
            trial, eval_env, eval_freq, spec.n_eval_episodes, step_offset=index * spec.steps, prune=prune
        )
        start = time.perf_counter()
        try:
            result = run_fn(
                spec.env_id,
                spec.algo,
                seed=seed,
                steps=spec.steps,
                hyperparams=hyperparams,
                env_kwargs=env_kwargs,
                teacher=spec.teacher,
                eval_freq=eval_freq,
                evaluate=False,  # the runner's own evaluation is off: this callback evaluates
                n_eval_episodes=spec.n_eval_episodes,
                progress_bar=progress_bar,
                device=device,
                callbacks=[evaluation],
            )
        finally:
            eval_env.close()
        returns = evaluation.mean_returns
        if evaluation.is_pruned:
            raise optuna.TrialPruned(
                f"seed {seed}: mean return {returns[-1]:.4g} at step {evaluation.timesteps[-1]} is below the pruner's "
                "threshold (the median of earlier trials at that step)"
            )
        if not returns:
            raise RuntimeError(f"seed {seed}: no evaluation ran (eval_freq {eval_freq} > steps {spec.steps}).")
        bad = [r for r in returns if not math.isfinite(r)]
        if bad:
            raise FloatingPointError(f"seed {seed}: {len(bad)} of {len(returns)} evaluation returns are NaN/inf.")
        if result.final_kl is not None and not math.isfinite(result.final_kl):
            raise FloatingPointError(f"seed {seed}: the final KL is {result.final_kl} (the run diverged).")
        results.append(
            SeedResult(
                seed=seed,
                final_return=returns[-1],
                auc_return=float(np.mean(returns)),
                final_beta=result.final_beta,
                final_kl=result.final_kl,
                timesteps=list(evaluation.timesteps),
                mean_returns=list(returns),
                wall_time_s=time.perf_counter() - start,
            )
        )
    return results


def _mean(values: list[float | None]) -> float | None:
    present = [float(v) for v in values if v is not None]
    return float(np.mean(present)) if present else None


def record_results(trial: optuna.Trial, runs: list[SeedResult], metric: str) -> float:
    """
    Store the seeds' results as user attributes of ``trial`` (means and per-seed lists of the final
    and AUC returns, the final beta and KL, the mean learning curve) and return the objective:
    the mean over seeds of ``metric`` (``"final"`` or ``"auc"``).
    """
    finals = [r.final_return for r in runs]
    aucs = [r.auc_return for r in runs]
    attrs: dict[str, Any] = {
        "seeds": [r.seed for r in runs],
        "final_return": float(np.mean(finals)),
        "auc_return": float(np.mean(aucs)),
        "final_returns": finals,
        "auc_returns": aucs,
        "final_beta": _mean([r.final_beta for r in runs]),
        "final_betas": [r.final_beta for r in runs],
        "final_kl": _mean([r.final_kl for r in runs]),
        "final_kls": [r.final_kl for r in runs],
        "wall_time_s": float(sum(r.wall_time_s for r in runs)),
    }
    lengths = {len(r.mean_returns) for r in runs}
    if len(lengths) == 1:
        attrs["curve_timesteps"] = runs[0].timesteps
        attrs["curve_mean_returns"] = [float(v) for v in np.mean([r.mean_returns for r in runs], axis=0)]
    for key, value in attrs.items():
        trial.set_user_attr(key, value)
    return attrs["final_return"] if metric == "final" else attrs["auc_return"]


class BetaObjective:
    """
    A planned trial of a beta study: fixed beta (``target_kl=None``, ``beta_init=beta``) or the
    adaptive rule with a KL target, trained once per seed.

    :param config: the study's config
    :param device: torch device
    :param progress_bar: SB3's progress bar for each run
    :param run_fn: the runner
    """

    def __init__(
        self, config: BetaStudyConfig, device: str = "auto", progress_bar: bool = False, run_fn: RunFn = run_experiment
    ) -> None:
        self.config = config
        self.plan = {setting["key"]: setting for setting in config.plan()}
        self.device = device
        self.progress_bar = progress_bar
        self.run_fn = run_fn

    def __call__(self, trial: optuna.Trial) -> float:
        key = trial.user_attrs.get(PLAN_KEY_ATTR)
        if key not in self.plan:
            raise ValueError(f"trial {trial.number} is not a grid point of this study (plan_key={key!r}).")
        setting = self.plan[key]
        mode = trial.suggest_categorical("mode", ("fixed", "adaptive"))
        if mode != setting["mode"]:
            raise ValueError(f"trial {trial.number}: mode {mode!r} does not match its grid point {key!r}.")
        base = self.config.parsed_hyperparams()
        if mode == "fixed":
            betas = self.config.betas
            beta = trial.suggest_float("beta", min(betas), max(betas), log=True)
            hyperparams = merge(base, {"beta_init": beta, "target_kl": None})
        else:
            targets = self.config.target_kls
            target = trial.suggest_float("target_kl", min(targets), max(targets), log=True)
            hyperparams = merge(base, {"target_kl": target})
        runs = run_seeds(
            trial,
            self.config,
            hyperparams,
            prune=False,
            device=self.device,
            progress_bar=self.progress_bar,
            run_fn=self.run_fn,
        )
        return record_results(trial, runs, self.config.metric)


def _flat_keys(params: dict[str, Any], prefix: str = "") -> set[str]:
    keys: set[str] = set()
    for key, value in params.items():
        name = prefix + key
        keys |= _flat_keys(value, name + ".") if isinstance(value, dict) else {name}
    return keys


class SearchObjective:
    """
    A trial of a hyperparameter search: the method's sampler proposes arguments, ``--hp`` values
    override them (the overridden names are recorded in the ``overridden_by_hp`` user attribute),
    and each seed's run is pruned by the study's pruner on its evaluations.

    :param config: the study's config
    :param device: torch device
    :param progress_bar: SB3's progress bar for each run
    :param run_fn: the runner
    """

    def __init__(
        self, config: SearchConfig, device: str = "auto", progress_bar: bool = False, run_fn: RunFn = run_experiment
    ) -> None:
        self.config = config
        self.sampler, self.note = get_sampler(config.algo)
        self.device = device
        self.progress_bar = progress_bar
        self.run_fn = run_fn

    def __call__(self, trial: optuna.Trial) -> float:
        sampled = self.sampler(trial)
        fixed = self.config.parsed_hyperparams()
        overridden = sorted(_flat_keys(sampled) & _flat_keys(fixed))
        if overridden:
            trial.set_user_attr("overridden_by_hp", overridden)
        hyperparams = merge(sampled, fixed)
        trial.set_user_attr("hyperparams", to_json_value(hyperparams))
        runs = run_seeds(
            trial, self.config, hyperparams, prune=True, device=self.device, progress_bar=self.progress_bar, run_fn=self.run_fn
        )
        return record_results(trial, runs, self.config.metric)
