"""The picture of a beta study (the paper's Fig. 6): return vs fixed beta, with the adaptive rule as a band."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import optuna
from optuna.trial import TrialState

from sb3_vlog.tune.study import FAIL_REASON_ATTR, PRUNE_REASON_ATTR, BetaStudyConfig, stored_config, trials_by_key


@dataclass
class BetaPoint:
    """
    One grid point of a beta study and its outcome.

    :param key: the plan key (``beta=0.01``, ``target_kl=50``)
    :param mode: ``"fixed"`` or ``"adaptive"``
    :param value: beta (fixed) or the KL target (adaptive)
    :param state: ``COMPLETE`` if a trial of it completed, else its latest trial's state (or ``MISSING``)
    :param trial_number: the trial shown (the completed one, else the latest)
    :param final_returns: per seed, the last evaluation's mean return
    :param auc_returns: per seed, the mean of all evaluations
    :param final_betas: per seed, beta at the end
    :param final_kls: per seed, the last KL
    :param reason: why it failed or was pruned
    """

    key: str
    mode: str
    value: float
    state: str
    trial_number: int | None = None
    final_returns: list[float] = field(default_factory=list)
    auc_returns: list[float] = field(default_factory=list)
    final_betas: list[float] = field(default_factory=list)
    final_kls: list[float] = field(default_factory=list)
    reason: str = ""

    def returns(self, metric: str) -> list[float]:
        """The per-seed values of ``metric`` (``"final"`` or ``"auc"``)."""
        return self.final_returns if metric == "final" else self.auc_returns

    def mean_sem(self, metric: str) -> tuple[float, float]:
        """Mean over seeds and its standard error (0 for one seed; NaN without results)."""
        values = np.asarray(self.returns(metric), dtype=float)
        if values.size == 0:
            return math.nan, math.nan
        sem = float(values.std(ddof=1) / math.sqrt(values.size)) if values.size > 1 else 0.0
        return float(values.mean()), sem


def _config(study: optuna.Study) -> BetaStudyConfig:
    config = stored_config(study)
    if not isinstance(config, BetaStudyConfig):
        raise ValueError(f"study {study.study_name!r} is not a beta study made by `sb3-vlog study beta`.")
    return config


def beta_study_points(study: optuna.Study) -> list[BetaPoint]:
    """Every grid point of a beta study with its results, in plan order (KL targets, then fixed betas increasing)."""
    config = _config(study)
    by_key = trials_by_key(study)
    points = []
    for setting in config.plan():
        value = setting["beta"] if setting["mode"] == "fixed" else setting["target_kl"]
        trials = sorted(by_key.get(setting["key"], []), key=lambda t: t.number)
        point = BetaPoint(setting["key"], setting["mode"], float(value), "MISSING")
        complete = [t for t in trials if t.state == TrialState.COMPLETE]
        shown = complete[0] if complete else (trials[-1] if trials else None)
        if shown is not None:
            attrs = shown.user_attrs
            point.state = "COMPLETE" if complete else shown.state.name
            point.trial_number = shown.number
            point.final_returns = list(attrs.get("final_returns", []))
            point.auc_returns = list(attrs.get("auc_returns", []))
            point.final_betas = [b for b in attrs.get("final_betas", []) if b is not None]
            point.final_kls = [k for k in attrs.get("final_kls", []) if k is not None]
            point.reason = str(attrs.get(FAIL_REASON_ATTR, attrs.get(PRUNE_REASON_ATTR, "")))
        points.append(point)
    return points


def format_points(points: list[BetaPoint]) -> str:
    """A plain-text table of the grid points."""
    lines = [
        f"{'grid point':<18} {'state':<9} {'trial':>5} {'final':>14} {'AUC':>14} {'final beta':>11} {'final KL':>9}  note"
    ]
    for p in points:
        final_mean, final_sem = p.mean_sem("final")
        auc_mean, auc_sem = p.mean_sem("auc")
        beta = f"{np.exp(np.mean(np.log(p.final_betas))):.3g}" if p.final_betas else "-"
        kl = f"{np.mean(p.final_kls):.3g}" if p.final_kls else "-"
        final = f"{final_mean:.3f}±{final_sem:.3f}" if p.final_returns else "-"
        auc = f"{auc_mean:.3f}±{auc_sem:.3f}" if p.auc_returns else "-"
        number = "-" if p.trial_number is None else str(p.trial_number)
        lines.append(f"{p.key:<18} {p.state:<9} {number:>5} {final:>14} {auc:>14} {beta:>11} {kl:>9}  {p.reason}")
    return "\n".join(lines)


def _decade_ticks(ax: Any, low: float, high: float) -> None:
    """Limits half a decade beyond the data and at most 9 decade ticks (matplotlib's own locator overflows near 1e308)."""
    from matplotlib.ticker import FixedLocator, LogFormatterSciNotation, NullLocator

    lo, hi = math.floor(math.log10(low) - 0.5), math.ceil(math.log10(high) + 0.5)
    ax.set_xlim(10 ** (math.log10(low) - 0.5), 10 ** min(math.log10(high) + 0.5, 307.0))
    stride = max(1, math.ceil((hi - lo + 1) / 9))
    ax.xaxis.set_major_locator(FixedLocator([10.0**e for e in range(lo, min(hi, 307) + 1, stride)]))
    ax.xaxis.set_major_formatter(LogFormatterSciNotation())
    ax.xaxis.set_minor_locator(NullLocator())


def plot_beta_study(study: optuna.Study, out: str | Path, title: str | None = None) -> Path:
    """
    Draw a beta study to PNG: two panels (final return, AUC = mean return over training) of the
    mean evaluation return vs fixed beta (log axis; error bars are the SEM over seeds, dots the
    seeds); each adaptive run is a band (mean ± SEM) across the panel and a star at the beta it
    ended with. Grid points without a result are marked with a cross on the x axis.

    :param study: a study made by ``sb3-vlog study beta``
    :param out: the PNG path
    :param title: the figure title (default: env, method, budget, seeds)
    :return: the written path
    :raises ValueError: if no grid point has a result yet
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    config = _config(study)
    points = beta_study_points(study)
    done = [p for p in points if p.state == "COMPLETE"]
    if not done:
        raise ValueError(f"study {study.study_name!r} has no completed trial yet: nothing to plot.")
    fixed = [p for p in points if p.mode == "fixed"]
    adaptive = [p for p in points if p.mode == "adaptive" and p.state == "COMPLETE"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharex=True)
    all_betas = [p.value for p in fixed] + [b for p in adaptive for b in p.final_betas]
    for ax, metric, label in zip(
        axes, ("final", "auc"), ("final (last evaluation)", "AUC (mean of all evaluations)"), strict=True
    ):
        ok = [p for p in fixed if p.state == "COMPLETE"]
        if ok:
            xs = [p.value for p in ok]
            means, sems = zip(*(p.mean_sem(metric) for p in ok), strict=True)
            ax.errorbar(xs, means, yerr=sems, marker="o", color="C0", capsize=3, label="fixed beta")
            for p in ok:
                ax.scatter([p.value] * len(p.returns(metric)), p.returns(metric), color="C0", alpha=0.3, s=12, zorder=1)
        for i, p in enumerate(adaptive):
            mean, sem = p.mean_sem(metric)
            color = f"C{i + 1}"
            ax.axhspan(mean - sem, mean + sem, color=color, alpha=0.15)
            ax.axhline(mean, color=color, ls="--", label=f"adaptive, KL target {p.value:g}")
            if p.final_betas:
                end = float(np.exp(np.mean(np.log(p.final_betas))))
                ax.scatter(
                    [end],
                    [mean],
                    marker="*",
                    s=160,
                    color=color,
                    zorder=3,
                    edgecolor="k",
                    label=f"  its final beta ({end:.2g})",
                )
        missing = [p for p in fixed if p.state != "COMPLETE"]
        if missing:
            ax.scatter(
                [p.value for p in missing],
                [0.0] * len(missing),
                marker="x",
                s=60,
                color="C3",
                transform=ax.get_xaxis_transform(),
                clip_on=False,
                label=f"no result ({', '.join(sorted({p.state for p in missing}))})",
            )
        ax.set_xscale("log")
        if all_betas:
            _decade_ticks(ax, min(all_betas), max(all_betas))
        ax.set_xlabel("beta (fixed during training)")
        ax.set_ylabel("mean evaluation return")
        ax.set_title(label, fontsize=10)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="best")
    n_seeds = len(config.seeds)
    fig.suptitle(
        title or f"{config.env_id}: {config.algo}, {config.steps:,} env steps, {n_seeds} seed{'s' * (n_seeds > 1)} per point"
    )
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
