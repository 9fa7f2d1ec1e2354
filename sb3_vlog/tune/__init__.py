"""Optuna studies for sb3_vlog: beta sensitivity (the paper's Fig. 6) and hyperparameter search, on one machine or many.

Needs the ``tune`` extra (``pip install 'sb3-vlog[tune]'``). The command line is ``sb3-vlog study``;
the pieces below build the same studies from Python.
"""

from sb3_vlog.tune.callbacks import ReportToTrialCallback, TrialEvalCallback
from sb3_vlog.tune.envs import TOY_ENV_ID, register_toy_envs
from sb3_vlog.tune.hyperparams import (
    SAMPLERS,
    get_sampler,
    register_sampler,
    sample_dqn_params,
    sample_opd_params,
    sample_suphx_params,
    sample_vlog_params,
)
from sb3_vlog.tune.objective import BetaObjective, SearchObjective, run_seeds
from sb3_vlog.tune.plotting import beta_study_points, plot_beta_study
from sb3_vlog.tune.storage import DEFAULT_STORAGE, HeartbeatJournalStorage, make_storage
from sb3_vlog.tune.study import (
    BetaStudyConfig,
    RunSpec,
    SearchConfig,
    open_study,
    plan_status,
    run_planned_trials,
    run_sampled_trials,
)

__all__ = [
    "DEFAULT_STORAGE",
    "SAMPLERS",
    "TOY_ENV_ID",
    "BetaObjective",
    "BetaStudyConfig",
    "HeartbeatJournalStorage",
    "ReportToTrialCallback",
    "RunSpec",
    "SearchConfig",
    "SearchObjective",
    "TrialEvalCallback",
    "beta_study_points",
    "get_sampler",
    "make_storage",
    "open_study",
    "plan_status",
    "plot_beta_study",
    "register_sampler",
    "register_toy_envs",
    "run_planned_trials",
    "run_sampled_trials",
    "run_seeds",
    "sample_dqn_params",
    "sample_opd_params",
    "sample_suphx_params",
    "sample_vlog_params",
]
