"""What a study is checked for once, before any trial: trusted modules, the env id, the hyperparameters.

Without these checks a misspelt env id or hyperparameter is found only when the trials run: every
trial fails, and the study's name is bound to the bad settings. :func:`check_runnable` builds the
env and one model per kind of trial (on the CPU, nothing trained) from the study's settings, so a
wrong name or value is refused with the constructor's own message before the study is created.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable
from typing import Any

import gymnasium as gym
import optuna

from sb3_vlog.common.settings import merge
from sb3_vlog.common.trust import check_trusted, env_id_module
from sb3_vlog.tune.envs import import_env_modules, register_toy_envs
from sb3_vlog.tune.hyperparams import get_sampler
from sb3_vlog.tune.study import BetaStudyConfig, RunSpec, SearchConfig


def check_modules(spec: RunSpec, trusted_modules: Iterable[str] = ()) -> None:
    """
    Refuse a study whose stored settings name modules to import (``env_modules``, or the module of
    an env id ``module:Name-v0``) that are neither sb3_vlog's nor trusted: anyone who can write to
    a shared study database could otherwise run code on every worker.

    :param spec: the study's settings
    :param trusted_modules: modules the user trusts (``--trust-module``, and the ``--env-module`` given now)
    :raises ValueError: naming the module and the flag that trusts it
    """
    trusted = list(trusted_modules)
    for module in spec.env_modules:
        check_trusted(module, trusted, "the study's env_modules")
    id_module = env_id_module(spec.env_id)
    if id_module is not None:
        check_trusted(id_module, trusted, f"the study's env id {spec.env_id!r}")


def check_env_id(env_id: str) -> None:
    """
    :raises ValueError: when ``env_id`` is not a registered Gymnasium id (after sb3_vlog's ids and
        the env modules are registered)
    """
    if env_id.startswith("sb3_vlog/"):
        try:
            import sb3_vlog.envs  # noqa: F401  (registers the ids)
        except ImportError as err:
            raise ValueError(
                f"--env {env_id!r} needs the environments' extras: pip install 'sb3-vlog[envs]' ({err})."
            ) from None
    try:
        gym.spec(env_id)
    except gym.error.Error as err:
        raise ValueError(
            f"--env {env_id!r} is not a registered Gymnasium env id ({err}). Check the spelling, or import the module "
            "that registers it with --env-module MODULE."
        ) from None


def trial_hyperparams(spec: RunSpec) -> list[dict[str, Any]]:
    """
    The method arguments of one trial of each kind the study runs: for a beta study a fixed-beta
    and an adaptive trial (those it plans), for a search one sampled trial with ``--hp`` on top.
    """
    base = spec.parsed_hyperparams()
    if isinstance(spec, BetaStudyConfig):
        out = []
        if spec.betas:
            out.append(merge(base, {"beta_init": float(spec.betas[0]), "target_kl": None}))
        if spec.target_kls:
            out.append(merge(base, {"target_kl": float(spec.target_kls[0])}))
        return out
    if isinstance(spec, SearchConfig):
        sampler, _ = get_sampler(spec.algo)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            trial = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0)).ask()
        return [merge(sampler(trial), base)]
    return [base]


def check_runnable(spec: RunSpec, trusted_modules: Iterable[str] = ()) -> None:
    """
    Check, once and before any trial, that the study's trials can start: its modules are trusted
    and import, its env id is registered and builds with ``env_kwargs``, and its hyperparameters
    (names and values) build the method's model (see :func:`trial_hyperparams`).

    :param spec: the study's settings (already :meth:`~sb3_vlog.tune.study.RunSpec.validate`-d)
    :param trusted_modules: modules outside sb3_vlog the settings may name
    :raises ValueError: naming what is wrong
    """
    from sb3_vlog.experiments.runner import build_model, make_env

    check_modules(spec, trusted_modules)
    register_toy_envs()
    try:
        import_env_modules(spec.env_modules)
    except ImportError as err:
        raise ValueError(str(err)) from None
    check_env_id(spec.env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # e.g. SB3's note on the replay buffer's size
        try:
            env = make_env(spec.env_id, spec.parsed_env_kwargs())
        except (TypeError, ValueError, gym.error.Error) as err:
            raise ValueError(f"--env {spec.env_id!r} with --env-kwargs {spec.env_kwargs} does not build: {err}") from None
        try:
            for hyperparams in trial_hyperparams(spec):
                try:
                    build_model(
                        spec.env_id,
                        spec.algo,
                        env,
                        seed=spec.seeds[0],
                        hyperparams=hyperparams,
                        teacher=spec.teacher,
                        device="cpu",
                    )
                except TypeError as err:  # an unknown argument name
                    raise ValueError(f"--hp {spec.hyperparams}: {err}") from None
                except (ValueError, FileNotFoundError) as err:  # a value out of range, a missing teacher
                    raise ValueError(f"--hp {spec.hyperparams}: {err}") from None
        finally:
            env.close()
