"""What a study runs: its config (:class:`RunSpec` and the two kinds of study), the beta grid, the config stored in a study.

A study's config lives in the study itself (user attribute :data:`CONFIG_ATTR`), so a worker on
another machine joins with only ``--storage`` and ``--study-name``. :mod:`sb3_vlog.tune.study`
re-exports every name of this module.
"""

from __future__ import annotations

import math
import warnings
from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import optuna

from sb3_vlog.common.settings import parse_assignments
from sb3_vlog.registry import get_method

CONFIG_ATTR = "sb3_vlog"
"""Study user attribute holding ``{"kind": "beta" | "search", "config": {...}, "version": ...}``."""


DEFAULT_BETAS: tuple[float, ...] = (1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0)
"""The fixed-beta grid: one value per decade, 1e-4 .. 1e2."""

DEFAULT_TARGET_KLS: tuple[float, ...] = (50.0,)
"""KL targets of the adaptive runs (the paper's 50)."""

METRICS = ("final", "auc")


@dataclass(kw_only=True)
class RunSpec:
    """
    What each trial trains: a method on an env for ``steps`` env steps, once per seed.

    :param env_id: a Gymnasium id (``sb3_vlog/...`` ids are registered automatically)
    :param algo: a method name (``sb3_vlog.registry.METHODS``)
    :param steps: env steps per seed
    :param seeds: the seeds each trial runs, one after the other
    :param hyperparams: ``key=value`` overrides of the method's arguments (``policy_kwargs.hidden_size=64``)
    :param env_kwargs: ``key=value`` keyword arguments of ``gymnasium.make``
    :param metric: the objective: mean over seeds of the last evaluation (``"final"``) or of the
        mean of all evaluations (``"auc"``, the area under the learning curve)
    :param eval_freq: env steps between evaluations (``None``: the runner's default)
    :param n_eval_episodes: greedy episodes per evaluation
    :param teacher: path of a trained OracleDQN (the ``opd`` method)
    :param env_modules: modules to import before making the env (they register custom env ids)
    """

    env_id: str
    algo: str
    steps: int
    seeds: list[int]
    hyperparams: list[str] = field(default_factory=list)
    env_kwargs: list[str] = field(default_factory=list)
    metric: str = "final"
    eval_freq: int | None = None
    n_eval_episodes: int = 10
    teacher: str | None = None
    env_modules: list[str] = field(default_factory=list)

    def validate(self) -> None:
        """:raises ValueError: naming the first bad field and how to fix it"""
        spec = get_method(self.algo)
        if spec.needs_teacher and self.teacher is None:
            raise ValueError(
                f"method {self.algo!r} distils from a trained Oracle model: pass --teacher PATH (an OracleDQN .zip)."
            )
        if not spec.needs_teacher and self.teacher is not None:
            raise ValueError(f"--teacher is only used by methods that distil (opd), not {self.algo!r}.")
        if self.steps < 1:
            raise ValueError(f"--steps must be >= 1, got {self.steps}.")
        if not self.seeds:
            raise ValueError("each trial needs at least one seed (--seeds N >= 1).")
        if len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds repeat: {self.seeds}.")
        if self.metric not in METRICS:
            raise ValueError(f"--metric must be one of {METRICS}, got {self.metric!r}.")
        if self.n_eval_episodes < 1:
            raise ValueError(f"--n-eval-episodes must be >= 1, got {self.n_eval_episodes}.")
        if self.eval_freq is not None and not 1 <= self.eval_freq <= self.steps:
            raise ValueError(f"--eval-freq must be in [1, steps={self.steps}], got {self.eval_freq}.")
        self.parsed_hyperparams()
        self.parsed_env_kwargs()

    def parsed_hyperparams(self) -> dict[str, Any]:
        """The ``hyperparams`` strings as a nested dict."""
        return parse_assignments(self.hyperparams)

    def parsed_env_kwargs(self) -> dict[str, Any]:
        """The ``env_kwargs`` strings as a dict."""
        return parse_assignments(self.env_kwargs)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able dict (stored in the study)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunSpec:
        """The inverse of :meth:`to_dict`; unknown keys (a newer version's) raise."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(
                f"the study's config has fields {unknown} this version of sb3_vlog does not know; upgrade sb3_vlog."
            )
        return cls(**data)


@dataclass(kw_only=True)
class BetaStudyConfig(RunSpec):
    """
    A beta-sensitivity study (the paper's Fig. 6): one trial per fixed beta (``target_kl=None``,
    ``beta_init=beta``) and one per KL target of the adaptive rule.

    :param betas: the fixed-beta grid
    :param target_kls: the KL targets of the adaptive runs
    """

    algo: str = "vlog"
    betas: list[float] = field(default_factory=lambda: list(DEFAULT_BETAS))
    target_kls: list[float] = field(default_factory=lambda: list(DEFAULT_TARGET_KLS))

    def validate(self) -> None:
        super().validate()
        if not get_method(self.algo).vlog:
            raise ValueError(f"a beta study needs a VLOG method (one with a beta), got {self.algo!r}; use --algo vlog.")
        for name, values in (("--betas", self.betas), ("--target-kls", self.target_kls)):
            bad = [v for v in values if not (math.isfinite(v) and v > 0)]
            if bad:
                raise ValueError(f"{name} must be finite and > 0, got {bad}.")
        if not self.betas and not self.target_kls:
            raise ValueError("nothing to run: give --betas and/or --target-kls.")
        if "target_kl" in self.parsed_hyperparams():
            raise ValueError("--hp target_kl=... conflicts with the grid, which sets it: use --target-kls.")
        keys = [s["key"] for s in self.plan()]
        repeated = sorted(k for k, n in Counter(keys).items() if n > 1)
        if repeated:
            raise ValueError(f"grid points repeat (or are too close to tell apart): {repeated}.")

    def plan(self) -> list[dict[str, Any]]:
        """
        The planned trials in queue order: the adaptive runs first (``{"key", "mode": "adaptive",
        "target_kl"}``, the reference a partial study is read against), then the fixed betas in
        increasing order (``{"key", "mode": "fixed", "beta"}``).
        """
        adaptive = [{"key": f"target_kl={k:g}", "mode": "adaptive", "target_kl": float(k)} for k in sorted(self.target_kls)]
        fixed = [{"key": f"beta={b:g}", "mode": "fixed", "beta": float(b)} for b in sorted(self.betas)]
        return adaptive + fixed


@dataclass(kw_only=True)
class SearchConfig(RunSpec):
    """
    A hyperparameter search: ``n_trials`` trials sampled by TPE (or at random), pruned by a median
    pruner on the evaluations.

    :param n_trials: trials of the whole study (all workers together)
    :param sampler: ``"tpe"`` or ``"random"``
    :param pruner: ``"median"`` or ``"none"``
    :param n_startup_trials: trials before the sampler models and the pruner prunes
    :param n_warmup_steps: reported steps before a trial can be pruned (``None``: a third of ``steps``)
    """

    n_trials: int = 20
    sampler: str = "tpe"
    pruner: str = "median"
    n_startup_trials: int = 5
    n_warmup_steps: int | None = None

    def validate(self) -> None:
        super().validate()
        if self.n_trials < 1:
            raise ValueError(f"--n-trials must be >= 1, got {self.n_trials}.")
        if self.sampler not in ("tpe", "random"):
            raise ValueError(f"--sampler must be tpe or random, got {self.sampler!r}.")
        if self.pruner not in ("median", "none"):
            raise ValueError(f"--pruner must be median or none, got {self.pruner!r}.")
        if self.n_startup_trials < 0:
            raise ValueError(f"--n-startup-trials must be >= 0, got {self.n_startup_trials}.")

    def make_sampler(self, seed: int | None = None) -> optuna.samplers.BaseSampler:
        """The sampler (TPE with the constant liar, so parallel workers spread out)."""
        if self.sampler == "random":
            return optuna.samplers.RandomSampler(seed=seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            return optuna.samplers.TPESampler(n_startup_trials=self.n_startup_trials, constant_liar=True, seed=seed)

    def make_pruner(self) -> optuna.pruners.BasePruner:
        """The median pruner (or none)."""
        if self.pruner == "none":
            return optuna.pruners.NopPruner()
        warmup = self.n_warmup_steps if self.n_warmup_steps is not None else self.steps // 3
        return optuna.pruners.MedianPruner(n_startup_trials=self.n_startup_trials, n_warmup_steps=warmup)


CONFIG_CLASSES: dict[str, type[RunSpec]] = {"beta": BetaStudyConfig, "search": SearchConfig}


def stored_config(study: optuna.Study) -> RunSpec | None:
    """The config a study was created with (``None`` for a study not made by sb3_vlog)."""
    data = study.user_attrs.get(CONFIG_ATTR)
    if not data:
        return None
    return CONFIG_CLASSES[data["kind"]].from_dict(data["config"])


def _kind(config: RunSpec) -> str:
    return "beta" if isinstance(config, BetaStudyConfig) else "search"


def _differences(a: RunSpec, b: RunSpec) -> list[str]:
    da, db = a.to_dict(), b.to_dict()
    return [f"{k}: study has {db.get(k)!r}, given {da.get(k)!r}" for k in sorted(set(da) | set(db)) if da.get(k) != db.get(k)]


def parse_floats(values: Sequence[str], name: str) -> list[float]:
    """``--betas 1e-4 1e-3`` (also ``1e-4,1e-3``) as floats. :raises ValueError: naming the bad value"""
    out: list[float] = []
    for raw in values:
        for item in str(raw).split(","):
            item = item.strip()
            if not item:
                continue
            try:
                out.append(float(item))
            except ValueError:
                raise ValueError(f"{name}: {item!r} is not a number.") from None
    return out
