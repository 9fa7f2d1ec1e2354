"""SB3 callbacks that evaluate a run inside an Optuna trial, report to it and prune it."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import optuna
from sb3_contrib.common.maskable.callbacks import MaskableEvalCallback
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.vec_env import VecEnv

from sb3_vlog.common.masking import is_masking_supported


class ReportToTrialCallback(BaseCallback):
    """
    The ``callback_after_eval`` of an ``EvalCallback``: after each evaluation, report the mean
    return to an Optuna trial and stop training when the trial's pruner says so.

    :param trial: the running trial
    :param step_offset: added to the env step of each report (a trial that trains several seeds
        one after the other reports seed ``i`` at ``i * steps + t``, so a pruner compares the
        same seed at the same step across trials)
    :param prune: whether to ask the pruner (``False``: report only)
    """

    parent: EvalCallback

    def __init__(self, trial: optuna.Trial, step_offset: int = 0, prune: bool = True) -> None:
        super().__init__(verbose=0)
        self.trial = trial
        self.step_offset = step_offset
        self.prune = prune
        self.timesteps: list[int] = []
        self.mean_returns: list[float] = []
        self.is_pruned = False
        self.pruned_at: int | None = None

    def _on_step(self) -> bool:
        value = float(self.parent.last_mean_reward)
        self.timesteps.append(int(self.num_timesteps))
        self.mean_returns.append(value)
        step = self.step_offset + int(self.num_timesteps)
        if math.isfinite(value):
            self.trial.report(value, step)
        if self.prune and self.trial.should_prune():
            self.is_pruned = True
            self.pruned_at = step
            return False
        return True


class TrialEvalCallback(BaseCallback):
    """
    Evaluate the model every ``eval_freq`` env steps (greedy episodes on ``eval_env``, as SB3's
    ``EvalCallback``; sb3-contrib's masked evaluation where the env has action masks), report each
    mean return to ``trial`` and stop training once the trial's pruner (e.g. Optuna's
    ``MedianPruner``) prunes it. After training, :attr:`is_pruned` says whether it was pruned and
    :attr:`timesteps` / :attr:`mean_returns` hold the evaluations.

    :param trial: the running Optuna trial
    :param eval_env: the evaluation env (a ``VecEnv`` or a gymnasium env)
    :param eval_freq: env steps between evaluations
    :param n_eval_episodes: episodes per evaluation
    :param step_offset: see :class:`ReportToTrialCallback`
    :param prune: whether to ask the pruner
    :param deterministic: greedy actions in the evaluation
    :param verbose: verbosity of the evaluation
    """

    def __init__(
        self,
        trial: optuna.Trial,
        eval_env: gym.Env | VecEnv,
        eval_freq: int,
        n_eval_episodes: int = 10,
        step_offset: int = 0,
        prune: bool = True,
        deterministic: bool = True,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose=verbose)
        if eval_freq < 1 or n_eval_episodes < 1:
            raise ValueError(f"need eval_freq >= 1 and n_eval_episodes >= 1, got {eval_freq} and {n_eval_episodes}.")
        self.reporter = ReportToTrialCallback(trial, step_offset=step_offset, prune=prune)
        eval_cls = MaskableEvalCallback if is_masking_supported(eval_env) else EvalCallback
        self.evaluation: EvalCallback = eval_cls(
            eval_env,
            callback_after_eval=self.reporter,
            n_eval_episodes=n_eval_episodes,
            eval_freq=eval_freq,
            deterministic=deterministic,
            verbose=verbose,
            warn=False,
        )

    @property
    def is_pruned(self) -> bool:
        """Whether the pruner stopped the run."""
        return self.reporter.is_pruned

    @property
    def pruned_at(self) -> int | None:
        """The reported step at which the run was pruned."""
        return self.reporter.pruned_at

    @property
    def timesteps(self) -> list[int]:
        """Env steps of the evaluations so far."""
        return self.reporter.timesteps

    @property
    def mean_returns(self) -> list[float]:
        """Mean return of each evaluation so far."""
        return self.reporter.mean_returns

    def _init_callback(self) -> None:
        self.evaluation.init_callback(self.model)

    def _on_training_start(self) -> None:
        self.evaluation.on_training_start(self.locals, self.globals)

    def update_child_locals(self, locals_: dict[str, Any]) -> None:
        self.evaluation.update_locals(locals_)

    def _on_step(self) -> bool:
        return self.evaluation.on_step()

    def _on_training_end(self) -> None:
        self.evaluation.on_training_end()
