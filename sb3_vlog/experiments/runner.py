"""One training run of one method on one env and seed, with the paper's defaults and evaluation.

A run directory holds::

    config.json          what was run (env, method, seed, steps, hyperparameters)
    monitor.csv          training episodes (SB3 Monitor)
    evaluations.npz      periodic evaluations (SB3 EvalCallback: timesteps, results, successes)
    tb/                  TensorBoard logs
    model.zip            the final model
    result.json          the summary (final and area-under-curve return, final beta and KL)
"""

from __future__ import annotations

import json
import tempfile
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from sb3_contrib.common.maskable.callbacks import MaskableEvalCallback
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, EvalCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_vlog.common.masking import is_masking_supported
from sb3_vlog.experiments.algos import env_defaults, get_method, merge


@dataclass
class ExperimentResult:
    """
    The summary of a run.

    :param env_id: the env
    :param algo: the method name
    :param seed: the seed
    :param steps: env steps trained
    :param timesteps: env steps at each evaluation
    :param mean_returns: mean evaluation return at each evaluation
    :param success_rates: success rate at each evaluation (envs that report ``is_success``), else empty
    :param final_return: the last evaluation's mean return
    :param auc_return: the mean of the evaluation returns over training (area under the curve / length)
    :param final_beta: beta at the end (VLOG methods), else None
    :param final_kl: the last logged KL (VLOG methods), else None
    :param wall_time_s: seconds the run took
    :param out_dir: where the run was written (None: nothing written)
    """

    env_id: str
    algo: str
    seed: int
    steps: int
    timesteps: list[int]
    mean_returns: list[float]
    success_rates: list[float]
    final_return: float
    auc_return: float
    final_beta: float | None
    final_kl: float | None
    wall_time_s: float
    out_dir: str | None


def default_eval_freq(steps: int) -> int:
    """The paper's ``max(T / 200, 5000)`` env steps, but at least 10 evaluations in a short run."""
    return max(1, min(max(steps // 200, 5000), steps // 10))


def make_env(env_id: str, env_kwargs: dict[str, Any] | None = None, monitor_path: str | None = None) -> gym.Env:
    """``gymnasium.make`` after registering sb3_vlog's envs, wrapped in SB3's Monitor."""
    if env_id.startswith("sb3_vlog/"):
        import sb3_vlog.envs  # noqa: F401  (registers the ids)
    env = gym.make(env_id, **(env_kwargs or {}))
    return Monitor(env, filename=monitor_path, info_keywords=())


def build_model(
    env_id: str,
    algo: str,
    env: gym.Env | DummyVecEnv,
    seed: int,
    hyperparams: dict[str, Any] | None = None,
    teacher: str | None = None,
    tensorboard_log: str | None = None,
    verbose: int = 0,
    device: str = "auto",
) -> BaseAlgorithm:
    """
    A model of method ``algo`` with the paper's defaults for ``env_id``, overridden by ``hyperparams``.

    :raises ValueError: for an unknown method, or OPD without a teacher
    """
    spec = get_method(algo)
    params = merge({"policy_kwargs": merge(env_defaults(env_id), spec.policy_kwargs)}, hyperparams or {})
    if spec.needs_teacher:
        if teacher is None:
            raise ValueError(f"method {algo!r} distils from a trained Oracle model: pass --teacher PATH (an OracleDQN .zip).")
        params["teacher"] = teacher
    elif teacher is not None:
        raise ValueError(f"--teacher is only used by the opd method, not {algo!r}.")
    return spec.algo_class(
        "MultiInputPolicy", env, seed=seed, tensorboard_log=tensorboard_log, verbose=verbose, device=device, **params
    )


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, type):
        return value.__name__
    if isinstance(value, int | float | str | bool) or value is None:
        return value
    return repr(value)


def run_experiment(
    env_id: str,
    algo: str,
    seed: int = 0,
    steps: int = 100_000,
    out_dir: str | Path | None = None,
    hyperparams: dict[str, Any] | None = None,
    env_kwargs: dict[str, Any] | None = None,
    teacher: str | None = None,
    eval_freq: int | None = None,
    n_eval_episodes: int = 10,
    progress_bar: bool = False,
    verbose: int = 0,
    device: str = "auto",
    callbacks: Sequence[BaseCallback] = (),
) -> ExperimentResult:
    """
    Train ``algo`` on ``env_id`` for ``steps`` env steps with periodic greedy evaluations.

    :param env_id: a Gymnasium id (``sb3_vlog/...`` ids are registered automatically)
    :param algo: a method name (see ``sb3_vlog.experiments.algos.METHODS``)
    :param seed: seed of the model and the envs (the evaluation env gets ``seed + 10_000``)
    :param steps: the training budget in env steps
    :param out_dir: where to write the run (see the module docstring); ``None`` writes nothing
    :param hyperparams: overrides of the algorithm's arguments (``policy_kwargs`` merged key by key)
    :param env_kwargs: keyword arguments of ``gymnasium.make``
    :param teacher: path of a trained OracleDQN (the opd method)
    :param eval_freq: env steps between evaluations (default :func:`default_eval_freq`)
    :param n_eval_episodes: greedy episodes per evaluation (10 as in the paper)
    :param progress_bar: show SB3's progress bar
    :param verbose: SB3 verbosity
    :param device: torch device
    :param callbacks: more callbacks (e.g. a study's pruning callback)
    :return: the run's summary
    """
    start = time.perf_counter()
    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    env = make_env(env_id, env_kwargs, str(out / "monitor.csv") if out is not None else None)
    env.reset(seed=seed)
    eval_env = DummyVecEnv([lambda: make_env(env_id, env_kwargs)])
    eval_env.seed(seed + 10_000)
    model = build_model(
        env_id, algo, env, seed, hyperparams, teacher, str(out / "tb") if out is not None else None, verbose, device
    )
    if out is not None:
        config = dict(
            env_id=env_id, algo=algo, seed=seed, steps=steps, hyperparams=hyperparams or {}, env_kwargs=env_kwargs or {}
        )
        (out / "config.json").write_text(json.dumps(_jsonable(config), indent=2))

    freq = eval_freq or default_eval_freq(steps)
    eval_cls = MaskableEvalCallback if is_masking_supported(eval_env) else EvalCallback
    # EvalCallback keeps its evaluations only when it has a log_path: without out_dir, a temporary one
    with tempfile.TemporaryDirectory() as scratch:
        evaluation = eval_cls(
            eval_env,
            eval_freq=freq,
            n_eval_episodes=n_eval_episodes,
            log_path=str(out) if out is not None else scratch,
            deterministic=True,
            verbose=0,
        )
        model.learn(steps, callback=CallbackList([evaluation, *callbacks]), progress_bar=progress_bar, tb_log_name=algo)

    timesteps = [int(t) for t in evaluation.evaluations_timesteps]
    returns = [float(np.mean(r)) for r in evaluation.evaluations_results]
    successes = [float(np.mean(s)) for s in evaluation.evaluations_successes]
    stats = getattr(model, "last_train_stats", {})
    result = ExperimentResult(
        env_id=env_id,
        algo=algo,
        seed=seed,
        steps=steps,
        timesteps=timesteps,
        mean_returns=returns,
        success_rates=successes,
        final_return=returns[-1] if returns else float("nan"),
        auc_return=float(np.mean(returns)) if returns else float("nan"),
        final_beta=float(model.beta) if hasattr(model, "beta") else None,
        final_kl=float(stats["kl"]) if "kl" in stats else None,
        wall_time_s=time.perf_counter() - start,
        out_dir=str(out) if out is not None else None,
    )
    if out is not None:
        model.save(out / "model.zip")
        (out / "result.json").write_text(json.dumps(asdict(result), indent=2))
    env.close()
    eval_env.close()
    return result
