"""Hyperparameter samplers for every method, in the rl-zoo3 style: ``sample_<method>_params(trial) -> kwargs``.

Each sampler returns keyword arguments of the method's algorithm class (``policy_kwargs`` nested),
ready for ``run_experiment(..., hyperparams=...)``. The ranges are centred on the paper's values
(App. B: lr 1e-4, batch 128, gamma 0.995, a constant epsilon 0.1, hidden 256, KL target 50).
The replay warm-up (``learning_starts``) and the budget are not sampled: they depend on the task's
length, so fix them with ``--hp learning_starts=...``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import optuna

from sb3_vlog.registry import get_method

Sampler = Callable[[optuna.Trial], dict[str, Any]]


def sample_dqn_params(trial: optuna.Trial) -> dict[str, Any]:
    """
    What every DQN-family method of this package shares: learning rate, batch size, discount,
    update frequency, target-network period, a constant exploration epsilon and the hidden size.
    """
    epsilon = trial.suggest_float("exploration_eps", 0.01, 0.2, log=True)
    return {
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 3e-3, log=True),
        "batch_size": trial.suggest_categorical("batch_size", [32, 64, 128, 256]),
        "gamma": trial.suggest_categorical("gamma", [0.9, 0.95, 0.98, 0.99, 0.995, 0.999]),
        "train_freq": trial.suggest_categorical("train_freq", [1, 2, 4, 8]),
        "target_update_interval": trial.suggest_categorical("target_update_interval", [250, 1_000, 4_000, 10_000]),
        # the paper's epsilon is constant: initial = final
        "exploration_initial_eps": epsilon,
        "exploration_final_eps": epsilon,
        "policy_kwargs": {"hidden_size": trial.suggest_categorical("hidden_size", [64, 128, 256, 512])},
    }


def sample_vlog_params(trial: optuna.Trial) -> dict[str, Any]:
    """
    VLOG (and its no-oracle ablation): the DQN parameters, the KL target of the adaptive beta
    (log-uniform 1..1000 around the paper's 50) and the initial beta.
    """
    params = sample_dqn_params(trial)
    params["target_kl"] = trial.suggest_float("target_kl", 1.0, 1_000.0, log=True)
    params["beta_init"] = trial.suggest_float("beta_init", 1e-6, 1e-2, log=True)
    return params


def sample_suphx_params(trial: optuna.Trial) -> dict[str, Any]:
    """Suphx-style oracle dropout: the DQN parameters and the fraction of training over which the oracle fades out."""
    params = sample_dqn_params(trial)
    params["fade_fraction"] = trial.suggest_float("fade_fraction", 0.2, 1.0)
    return params


def sample_opd_params(trial: optuna.Trial) -> dict[str, Any]:
    """OPD-style distillation: the DQN parameters and the distillation weight mu (the paper's grid 1e-3..10)."""
    params = sample_dqn_params(trial)
    params["mu"] = trial.suggest_float("mu", 1e-3, 10.0, log=True)
    return params


SAMPLERS: dict[str, Sampler] = {
    "vlog": sample_vlog_params,
    "vlog-no-oracle": sample_vlog_params,
    "baseline": sample_dqn_params,
    "oracle": sample_dqn_params,
    "suphx": sample_suphx_params,
    "opd": sample_opd_params,
}
"""Method name -> sampler. Methods added with ``register_method`` get theirs with :func:`register_sampler`."""


def register_sampler(method: str, sampler: Sampler) -> None:
    """Use ``sampler`` for ``method`` in ``sb3-vlog study search``."""
    SAMPLERS[method] = sampler


def get_sampler(method: str) -> tuple[Sampler, str | None]:
    """
    The sampler of ``method``; for a method without one, the VLOG sampler if it is a VLOG method
    else the DQN sampler, with a note saying so.

    :return: (sampler, note or None)
    :raises ValueError: for an unknown method
    """
    if method in SAMPLERS:
        return SAMPLERS[method], None
    spec = get_method(method)
    fallback = sample_vlog_params if spec.vlog else sample_dqn_params
    return fallback, f"no sampler registered for {method!r}; using {fallback.__name__} (see sb3_vlog.tune.register_sampler)"
