"""Figures of many runs: learning curves (mean ± SEM over seeds), the maze's success figure as the
paper draws it (Fig. 2B), the latent PCA (Fig. 2C) and the map of the latent over the maze's cells (Fig. 2D)."""

from __future__ import annotations

import json
import textwrap
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from sb3_vlog.common.safe_load import safe_custom_objects


@dataclass
class RunCurve:
    """One run's evaluations, read from its directory (as :func:`sb3_vlog.experiments.runner.run_experiment` writes it)."""

    run_dir: Path
    env_id: str
    algo: str
    seed: int
    timesteps: np.ndarray
    mean_returns: np.ndarray
    success_rates: np.ndarray | None
    eps_success_rates: np.ndarray | None = None
    label: str | None = None
    """What figures and tables call the run's group (default: its method)."""
    mean_success_rates: np.ndarray | None = None
    """Success of the greedy policy on the prior mean (the ``prior_mean`` protocol of a VLOG run whose
    greedy evaluation samples its latent), else None."""
    greedy_samples_latent: bool = False
    """Whether the run's greedy evaluation sampled the latent (``deterministic_latent="sample"``)."""

    @property
    def deterministic_success_rates(self) -> np.ndarray | None:
        """The success of the run's deterministic greedy policy: the prior mean's for a VLOG run that
        samples when greedy (None if it was not evaluated), else the greedy evaluation's."""
        return self.mean_success_rates if self.greedy_samples_latent else self.success_rates

    @property
    def name(self) -> str:
        """The run's group in figures and tables: :attr:`label`, else the method."""
        return self.label if self.label is not None else self.algo

    @property
    def model_path(self) -> Path | None:
        """The final model, else the last checkpoint's (a run still going or cut short), else None."""
        for path in (self.run_dir / "model.zip", self.run_dir / "checkpoint" / "model.zip"):
            if path.is_file():
                return path
        return None


def find_runs(paths: Iterable[str | Path], label_by: str = "algo", skipped: list[str] | None = None) -> list[RunCurve]:
    """
    Every run below ``paths`` (directories holding ``config.json`` and ``evaluations.npz``).

    :param label_by: how runs are grouped in figures and tables: ``"algo"``, by method; ``"dir"``,
        by the run directory's parent relative to the path it was found under (e.g. runs
        ``maze_paper/vlog/seed_0`` and ``maze_eps12/vlog/seed_0`` below one path become two
        groups, ``maze_paper/vlog`` and ``maze_eps12/vlog``)
    :param skipped: where to list the runs that cannot be read (``"DIR: why"``), which are then left
        out; ``None`` refuses them instead
    :raises ValueError: if no run is found, ``label_by`` is neither, or (``skipped=None``) a run's
        ``config.json`` or ``evaluations.npz`` cannot be read, naming the file
    """
    if label_by not in ("algo", "dir"):
        raise ValueError(f"label_by must be 'algo' or 'dir', got {label_by!r}.")
    paths = list(paths)
    runs: list[RunCurve] = []
    for root in paths:
        root = Path(root)
        if not root.exists():
            raise ValueError(f"{root} does not exist.")
        for config_path in sorted(root.rglob("config.json")):
            run_dir = config_path.parent
            if not (run_dir / "evaluations.npz").exists():
                continue
            try:
                run = read_run_curve(run_dir)
            except ValueError as err:
                if skipped is None:
                    raise
                skipped.append(f"{run_dir}: {err}")
                continue
            if label_by == "dir":
                run.label = run_dir.parent.relative_to(root).as_posix()
            runs.append(run)
    if not runs:
        also = f" ({len(skipped)} could not be read)" if skipped else ""
        raise ValueError(f"no runs (config.json + evaluations.npz) found below {[str(p) for p in paths]}{also}.")
    return runs


def read_run_curve(run_dir: Path) -> RunCurve:
    """
    One run's evaluations.

    :raises ValueError: naming ``config.json`` or ``evaluations.npz`` when it cannot be read (cut
        short, not JSON / NumPy, an entry missing)
    """
    import zipfile

    config_path, evaluations = run_dir / "config.json", run_dir / "evaluations.npz"
    try:
        config = json.loads(config_path.read_text())
        env_id, algo, seed = config["env_id"], config["algo"], int(config["seed"])
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ValueError(f"{config_path} cannot be read ({type(err).__name__}: {err})") from None
    try:
        with np.load(evaluations) as data:
            arrays = {key: data[key] for key in data.files}
        timesteps, results = arrays["timesteps"], arrays["results"]
        mean_returns = results.mean(axis=1)
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as err:
        raise ValueError(f"{evaluations} cannot be read ({type(err).__name__}: {err})") from None

    def rates(key: str) -> np.ndarray | None:
        values = arrays.get(key)
        return values.mean(axis=1) if values is not None and values.size else None

    policy_kwargs = (config.get("hyperparams") or {}).get("policy_kwargs") or {}
    return RunCurve(
        run_dir=run_dir,
        env_id=env_id,
        algo=algo,
        seed=seed,
        timesteps=timesteps,
        mean_returns=mean_returns,
        success_rates=rates("successes"),
        eps_success_rates=rates("eps_successes"),
        mean_success_rates=rates("mean_successes"),
        greedy_samples_latent=policy_kwargs.get("deterministic_latent") == "sample",
    )


def mean_sem(curves: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard error over seeds, truncated to the shortest curve (SEM 0 for one seed)."""
    length = min(len(c) for c in curves)
    stacked = np.stack([c[:length] for c in curves])
    sem = stacked.std(axis=0, ddof=1) / np.sqrt(len(curves)) if len(curves) > 1 else np.zeros(length)
    return stacked.mean(axis=0), sem


def seed_tails(runs: list[RunCurve], curves: list[np.ndarray], length: int) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """
    The parts of the longer runs' curves past the first ``length`` points (where the mean over seeds stops).

    :return: ``(seed, env steps, values)`` per run longer than ``length``, from its point ``length - 1``
        on, so that the tail joins the mean curve
    """
    tails = []
    for run, curve in zip(runs, curves, strict=True):
        if len(curve) > length:
            start = max(length - 1, 0)
            tails.append((run.seed, run.timesteps[start : len(curve)], curve[start:]))
    return tails


def common_steps(runs: list[RunCurve], length: int) -> np.ndarray:
    """
    The env steps of the first ``length`` evaluations, which every run of ``runs`` shares.

    :raises ValueError: if the runs were evaluated at other env steps (another ``eval_freq``)
    """
    steps = runs[0].timesteps[:length]
    for run in runs[1:]:
        if not np.array_equal(run.timesteps[:length], steps):
            raise ValueError(
                f"{run.run_dir} was evaluated at other env steps than {runs[0].run_dir}: their mean over seeds "
                "would mix evaluations of different steps (run them with the same eval_freq)."
            )
    return steps


def draw_mean_sem(
    ax: Any, runs: list[RunCurve], curves: list[np.ndarray], label: str, color: str | None = None, ls: str = "-"
) -> tuple[Any, int]:
    """
    Draw the mean over seeds of ``curves`` (one per run of ``runs``) with a band of ± 1 SEM, as far
    as the shortest curve.

    :return: the mean's line and its number of points
    """
    mean, sem = mean_sem(curves)
    steps = common_steps(runs, len(mean))
    (line,) = ax.plot(steps, mean, label=label, color=color, ls=ls)
    ax.fill_between(steps, mean - sem, mean + sem, color=line.get_color(), alpha=0.2, lw=0)
    return line, len(mean)


def plot_learning_curves(
    runs: list[RunCurve], out_dir: str | Path, metric: str = "return", normalize_by: str | None = None
) -> list[Path]:
    """
    One PNG per env: the mean ± SEM over seeds of each method's evaluation curve.

    The mean runs as far as the method's shortest run; a longer run goes on alone as a thin dashed
    line of the same colour, so that no evaluation is dropped from the figure.

    :param runs: runs from :func:`find_runs`
    :param out_dir: where to write ``<env>_<metric>.png``
    :param metric: ``"return"``, ``"success"`` (greedy episodes of envs that report ``is_success``)
        or ``"eps_success"`` (the epsilon-greedy episodes)
    :param normalize_by: a method whose final mean return divides every curve (the paper's
        Fig. 3B uses ``"oracle"``)
    :return: the written files
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    by_env: dict[str, dict[str, list[RunCurve]]] = defaultdict(lambda: defaultdict(list))
    for run in runs:
        by_env[run.env_id][run.name].append(run)
    written = []
    for env_id, methods in by_env.items():
        scale = 1.0
        if normalize_by is not None:
            if normalize_by not in methods:
                raise ValueError(f"cannot normalise {env_id} by {normalize_by!r}: no such runs (methods: {sorted(methods)}).")
            scale = float(np.mean([r.mean_returns[-1] for r in methods[normalize_by]]))
            if scale == 0:
                raise ValueError(f"cannot normalise {env_id} by {normalize_by!r}: its final mean return is 0.")
        fig, ax = plt.subplots(figsize=(8, 4))
        for algo, algo_runs in sorted(methods.items()):
            if metric in ("success", "eps_success"):
                rates = [r.success_rates if metric == "success" else r.eps_success_rates for r in algo_runs]
                if any(rate is None for rate in rates):
                    raise ValueError(f"{env_id} runs of {algo} have no {metric.replace('_', ' ')} rate; use --metric return.")
                curves = rates
            else:
                curves = [r.mean_returns / scale for r in algo_runs]
            line, length = draw_mean_sem(ax, algo_runs, curves, f"{algo} (n={len(algo_runs)})")  # type: ignore[arg-type]
            for seed, tail_steps, values in seed_tails(algo_runs, curves, length):  # type: ignore[arg-type]
                ax.plot(tail_steps, values, color=line.get_color(), lw=0.8, ls="--", label=f"{algo} seed {seed} alone")
        ylabel = {"success": "success rate (greedy)", "eps_success": "success rate (epsilon-greedy)", "return": "return"}[
            metric
        ]
        if normalize_by is not None and metric == "return":
            ylabel = f"return / final return of {normalize_by}"
        ax.set(xlabel="env steps", ylabel=ylabel, title=env_id)
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # beside the curves, not over them
        fig.tight_layout()
        path = out / f"{env_id.replace('/', '_')}_{metric}.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(path)
    return written


METHOD_LABELS: dict[str, str] = {
    "vlog": "VLOG",
    "vlog-no-oracle": "VLOG-no-oracle",
    "baseline": "Baseline",
    "oracle": "Oracle",
    "suphx": "Suphx-style",
    "opd": "OPD-style",
    "vlog-qrdqn": "VLOG (QR-DQN)",
    "asym-ppo": "AsymmetricPPO",
    "asym-ppo-masked": "AsymmetricPPO (masked)",
}
"""The paper's names of the methods, for legends and tables."""


def method_label(algo: str) -> str:
    """The paper's name of a method (:data:`METHOD_LABELS`), else its registry name."""
    return METHOD_LABELS.get(algo, algo)


def moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """
    The trailing moving average over ``window`` points: point ``i`` is the mean of points
    ``i - window + 1`` to ``i`` (of the points there are, for the first ``window - 1``), so a
    smoothed curve at an env step uses no later evaluation.

    :raises ValueError: if ``window`` < 1
    """
    if window < 1:
        raise ValueError(f"the smoothing window must be at least 1 evaluation, got {window}.")
    values = np.asarray(values, dtype=float)
    sums = np.cumsum(np.concatenate([[0.0], values]))
    ends = np.arange(1, values.size + 1)
    starts = np.maximum(ends - window, 0)
    return (sums[ends] - sums[starts]) / (ends - starts)


def group_colors(labels: Iterable[str]) -> dict[str, str]:
    """One colour of matplotlib's ``tab10`` per label, in order (a method keeps its colour in every figure)."""
    return {label: f"C{i % 10}" for i, label in enumerate(dict.fromkeys(labels))}


SUCCESS_PANELS: tuple[tuple[str, str], ...] = (
    ("success_rates", "greedy"),
    ("eps_success_rates", "epsilon-greedy"),
)
"""The two panels of :func:`success_panels_figure`: the RunCurve curve each draws, and its title."""


def success_panels_figure(
    groups: dict[str, list[RunCurve]],
    window: int = 5,
    colors: dict[str, str] | None = None,
    title: str | None = None,
    level: float | None = 0.9,
) -> Any:
    """
    Fig. 2B as the paper draws it: the success rate against env steps, one line per group (the mean
    over its seeds of each seed's curve smoothed by :func:`moving_average` over ``window``
    evaluations, with a band of ± 1 SEM), greedy and epsilon-greedy side by side. A VLOG group whose
    greedy evaluation samples its latent (the authors' protocol) draws that curve solid and, dashed,
    its greedy policy on the prior mean. A group's line ends where its shortest run ends.

    :param groups: legend label (a method's name, :func:`method_label`) -> its runs, one per seed
    :param colors: label -> colour (default :func:`group_colors` in the order of ``groups``)
    :param level: a dotted line at this success rate (the tables' solved level), None for none
    :return: the matplotlib figure (the caller saves and closes it)
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import EngFormatter

    colors = {**group_colors(groups), **(colors or {})}
    fig, axes = plt.subplots(1, 2, figsize=(12.5, 4.2), sharey=True, layout="constrained")
    for ax, (attribute, panel) in zip(axes, SUCCESS_PANELS, strict=True):
        for label, runs in groups.items():
            with_curve = [r for r in runs if getattr(r, attribute) is not None]
            if with_curve:
                curves = [moving_average(getattr(r, attribute), window) for r in with_curve]
                draw_mean_sem(ax, with_curve, curves, f"{label} (n={len(with_curve)})", colors[label])
            prior_mean = [r for r in runs if r.greedy_samples_latent and r.mean_success_rates is not None]
            if attribute == "success_rates" and prior_mean:
                curves = [moving_average(r.mean_success_rates, window) for r in prior_mean]  # type: ignore[arg-type]
                draw_mean_sem(ax, prior_mean, curves, f"{label}, prior mean (n={len(prior_mean)})", colors[label], "--")
        ax.set(title=panel, xlabel="env steps", ylim=(-0.02, 1.02))
        ax.xaxis.set_major_formatter(EngFormatter(sep=""))
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("success rate")
    legend: dict[str, Any] = {}  # one legend for both panels, beside them
    for ax in axes:
        legend.update({label: handle for handle, label in zip(*ax.get_legend_handles_labels(), strict=True)})
    fig.legend(legend.values(), legend.keys(), loc="outside right upper", fontsize=8)
    if level is not None:
        for ax in axes:
            ax.axhline(level, color="grey", lw=0.8, ls=":")
    steps = next((r.timesteps for runs in groups.values() for r in runs if r.timesteps.size > 1), None)
    every = f" ({window * int(np.median(np.diff(steps))):,} env steps)" if steps is not None else ""
    fig.suptitle(title or "success rate", fontsize=11)
    caption = (
        f"Mean ± SEM over seeds of each seed's success rate, smoothed by a trailing moving average over {window} "
        f"evaluations{every}. Greedy: VLOG acts on a sample of its prior (the authors' evaluation), dashed on the "
        "prior mean. A line ends where its method's shortest run ends."
        + (f" Dotted: {level:g}, the level at which the tables count a seed as solved." if level is not None else "")
    )
    fig.supxlabel(textwrap.fill(caption, 170), fontsize=8)
    return fig


def plot_success_panels(
    groups: dict[str, list[RunCurve]],
    path: str | Path,
    window: int = 5,
    colors: dict[str, str] | None = None,
    title: str | None = None,
) -> Path:
    """:func:`success_panels_figure`, written to ``path`` as PNG; returns ``path``."""
    import matplotlib.pyplot as plt

    fig = success_panels_figure(groups, window, colors, title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def wall_separated_block(cells: np.ndarray) -> list[tuple[int, int]]:
    """
    The 2x2 block of Fig. 2D: two cells on the left and two on the right of one wall, each pair
    connected vertically, no opening across the wall, and the largest smallest gap in distance to
    the goal between a left and a right cell. Returned left column first, top to bottom.
    """
    from sb3_vlog.envs.maze import EAST, GOAL, NORTH, SOUTH, WEST, goal_distances

    dist = goal_distances(cells, GOAL)
    width, height = cells.shape
    best: tuple[int, list[tuple[int, int]]] | None = None
    for x in range(width - 1):
        for y in range(height - 1):
            left, right = [(x, y), (x, y + 1)], [(x + 1, y), (x + 1, y + 1)]
            walled = not any(cells[cx, cy] & EAST for cx, cy in left) and not any(
                cells[cx + 1, cy] & WEST for cx, cy in left
            )  # no opening on either side of the wall
            joined = all(cells[c[0], c[1]] & SOUTH or cells[c[0], c[1] + 1] & NORTH for c in (left[0], right[0]))
            if not (walled and joined):
                continue
            gap = int(min(abs(dist[a] - dist[b]) for a in left for b in right))
            if best is None or gap > best[0]:
                best = (gap, left + right)
    if best is None:
        raise ValueError("no 2x2 block split by a wall in this maze.")
    return best[1]


def maze_latents(
    model: object, noise_draws: int = 20, seed: int = 0, return_cells: bool = False, posterior: bool = False
) -> tuple[np.ndarray, ...]:
    """
    The latent of executor observations over every maze cell (``noise_draws`` noisy readings each).

    VLOG methods give the prior mean of z; the deterministic methods their latent layer; an
    actor-critic (AsymmetricPPO) its actor's last hidden layer, which reads the executor only.

    :param return_cells: also return each reading's cell, (n, 2) ints
    :param posterior: a VLOG method's posterior mean instead, from the same readings and the cell's
        oracle (its exact cell and distance to the goal, as the env gives it)
    :return: the latents (n, d) and each one's distance to the goal (n,) (and the cells)
    :raises ValueError: if ``posterior`` is asked of a model without one
    """
    from sb3_vlog.envs.maze import GOAL, MAZE_CELLS, goal_distances

    distances = goal_distances(MAZE_CELLS, GOAL)
    rng = np.random.default_rng(seed)
    width, height = MAZE_CELLS.shape
    cells = np.array([(x, y) for x in range(width) for y in range(height)] * noise_draws, dtype=np.float32)
    noisy = cells + rng.uniform(-0.5, 0.5, size=cells.shape).astype(np.float32)
    dist = distances[cells[:, 0].astype(int), cells[:, 1].astype(int)]
    policy = model.policy  # type: ignore[attr-defined]
    net: Any = getattr(policy, "q_net", None)
    if posterior and not hasattr(net, "posterior"):
        raise ValueError(f"{type(model).__name__} has no posterior latent: only the VLOG methods have one.")
    oracle = np.column_stack([cells, dist / distances.max()]).astype(np.float32)
    obs = {"observation": th.as_tensor(noisy, device=policy.device), "oracle": th.as_tensor(oracle, device=policy.device)}
    with th.no_grad():
        if hasattr(policy, "actor_latent"):  # an asymmetric actor-critic: the actor's last hidden layer
            z = policy.actor_latent({"observation": obs["observation"]})
        elif posterior:
            z = net.posterior(obs).mean
        elif hasattr(net, "prior"):
            z = net.prior({"observation": obs["observation"]}).mean
        else:
            z = net.latent(net.encode(obs, net.input_keys, net.encoder))
    if return_cells:
        return z.cpu().numpy(), dist, cells.astype(int)
    return z.cpu().numpy(), dist


def pca(x: np.ndarray, n_components: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """
    The first ``n_components`` principal components of the rows of ``x``.

    :return: the rows' scores (n, n_components) and the fraction of the variance each component explains
    """
    centered = x - x.mean(axis=0, keepdims=True)
    _, singular, vt = np.linalg.svd(centered, full_matrices=False)
    total = float((singular**2).sum())
    explained = singular[:n_components] ** 2 / total if total > 0 else np.zeros(min(n_components, singular.size))
    return centered @ vt[:n_components].T, explained


def pca_2d(x: np.ndarray) -> np.ndarray:
    """The first two principal components of the rows of ``x``."""
    return pca(x, 2)[0]


def maze_cell_map(
    z: np.ndarray, cells: np.ndarray, distances: np.ndarray, shape: tuple[int, int], n_components: int = 2
) -> tuple[np.ndarray, np.ndarray]:
    """
    Fig. 2D's numbers: each maze cell's mean score on the first principal components of the latent.

    The components are fit on every reading (``z``, one row per reading); each is given the sign
    that makes its scores grow with the distance to the goal, so that maps of different models
    read alike.

    :param z: the latents (n, d), e.g. from :func:`maze_latents`
    :param cells: each reading's cell (n, 2), ``(x, y)`` ints
    :param distances: each reading's distance to the goal (n,)
    :param shape: the maze's ``(width, height)``
    :return: ``scores[x, y, k]``, the mean score of component ``k`` over the readings of cell
        ``(x, y)`` (NaN for a cell without one), and the fraction of the variance each explains
    """
    scores, explained = pca(np.asarray(z, dtype=float), n_components)
    offsets = np.asarray(distances, dtype=float) - np.mean(distances)
    signs = np.where(offsets @ scores < 0, -1.0, 1.0)
    scores = scores * signs
    width, height = shape
    flat = np.asarray(cells)[:, 0] * height + np.asarray(cells)[:, 1]
    counts = np.bincount(flat, minlength=width * height).astype(float)
    sums = np.stack([np.bincount(flat, weights=scores[:, k], minlength=width * height) for k in range(scores.shape[1])], 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        means = sums / counts[:, None]
    return means.reshape(width, height, -1), explained


def draw_maze_walls(ax: Any, cells: np.ndarray, color: str = "black", lw: float = 2.0) -> None:
    """Draw the walls of a maze (open-wall bits ``cells[x, y]``) on ``ax``, cell ``(x, y)`` centred at ``(x, y)``."""
    from sb3_vlog.envs.maze import transition_table

    table = transition_table(cells)
    width, height = cells.shape
    # the blocked moves' sides of a cell, in the action order N, S, E, W: (x0, y0, x1, y1) offsets from its centre
    sides = ((-0.5, -0.5, 0.5, -0.5), (-0.5, 0.5, 0.5, 0.5), (0.5, -0.5, 0.5, 0.5), (-0.5, -0.5, -0.5, 0.5))
    for x in range(width):
        for y in range(height):
            for a, (x0, y0, x1, y1) in enumerate(sides):
                if tuple(table[x, y, a]) == (x, y):
                    ax.plot([x + x0, x + x1], [y + y0, y + y1], color=color, lw=lw, solid_capstyle="projecting")


def load_run_model(run: RunCurve) -> Any:
    """
    The run's final model, else its last checkpoint's, on the CPU (no code from the file runs,
    see :mod:`sb3_vlog.common.safe_load`).

    :raises ValueError: if the run has neither
    """
    from sb3_vlog.registry import get_method

    path = run.model_path
    if path is None:
        raise ValueError(f"{run.run_dir} has no model.zip and no checkpoint/model.zip.")
    return get_method(run.algo).algo_class.load(path, device="cpu", custom_objects=safe_custom_objects(path))


def plot_maze_pca(runs: list[RunCurve], out_dir: str | Path) -> list[Path]:
    """
    Fig. 2C: PCA of the latent from executor observations, coloured by distance to the goal, one
    panel per method (its first seed), for the maze runs that saved a model.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sb3_vlog.envs.maze import GOAL, MAZE_CELLS, goal_distances

    maze_runs: dict[str, RunCurve] = {}
    for run in sorted(runs, key=lambda r: r.seed):
        if "Maze" in run.env_id and run.model_path is not None and run.name not in maze_runs:
            if run.algo == "oracle":
                continue  # it needs the oracle to act: no executor-only latent
            maze_runs[run.name] = run
    if not maze_runs:
        raise ValueError("no maze runs with a saved model.zip: the PCA needs trained maze models.")
    block = wall_separated_block(MAZE_CELLS)
    distances = goal_distances(MAZE_CELLS, GOAL)
    markers = ["^", "v", "s", "D"]
    ncols = min(2, len(maze_runs))  # two panels a row keep the labels legible at page width
    nrows = -(-len(maze_runs) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.6 * ncols + 1, 3.9 * nrows), squeeze=False, constrained_layout=True)
    for ax in axes.flat[len(maze_runs) :]:
        ax.set_axis_off()
    for ax, (name, run) in zip(axes.flat, sorted(maze_runs.items()), strict=False):
        z, dist, cells = maze_latents(load_run_model(run), return_cells=True)
        xy = pca_2d(z)
        points = ax.scatter(xy[:, 0], xy[:, 1], c=dist, cmap="viridis", s=4)
        # the four cells of Fig. 2D: close in (x, y), split by a wall, far apart in distance to the goal
        for marker, (cx, cy) in zip(markers, block, strict=True):
            here = (cells[:, 0] == cx) & (cells[:, 1] == cy)
            side = "left" if cx == min(c[0] for c in block) else "right"
            ax.scatter(
                xy[here, 0],
                xy[here, 1],
                marker=marker,
                s=28,
                facecolors="none",
                edgecolors="red" if side == "left" else "black",
                linewidths=1.0,
                label=f"({cx}, {cy}) {side}, d={distances[cx, cy]}",
            )
        steps = "" if (run.run_dir / "model.zip").is_file() else " (last checkpoint)"
        ax.set_title(f"{name} (seed {run.seed}){steps}", fontsize=10)
        ax.set(xlabel="PC 1", ylabel="PC 2")
        ax.legend(fontsize=8, loc="best", framealpha=0.8)
    fig.colorbar(points, ax=axes.ravel().tolist(), label="distance to goal")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "maze_latent_pca.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return [path]


def draw_cell_map(ax: Any, values: np.ndarray, framed: list[tuple[int, int]]) -> Any:
    """
    One panel of Fig. 2D: ``values[x, y]`` of every maze cell on a diverging scale centred on 0,
    the walls, the start (S), the goal (G) and a frame around the ``framed`` cells.

    :return: the image (for its colour bar)
    """
    from matplotlib.patches import Rectangle

    from sb3_vlog.envs.maze import GOAL, MAZE_CELLS, START

    vmax = float(np.nanmax(np.abs(values))) or 1.0
    image = ax.imshow(values.T, cmap="PuOr_r", vmin=-vmax, vmax=vmax, origin="upper")  # rows y: as the env draws it
    draw_maze_walls(ax, MAZE_CELLS)
    xs, ys = min(c[0] for c in framed), min(c[1] for c in framed)
    width, height = max(c[0] for c in framed) - xs + 1, max(c[1] for c in framed) - ys + 1
    ax.add_patch(Rectangle((xs - 0.5, ys - 0.5), width, height, fill=False, ec="red", lw=2.5, zorder=3))
    for (cx, cy), mark in ((START, "S"), (GOAL, "G")):
        ax.text(cx, cy, mark, ha="center", va="center", fontsize=8, fontweight="bold")
    ax.set(xticks=[], yticks=[])
    return image


LATENT_MAP_CAPTION = (
    "Each cell: its mean score over 20 noisy executor readings (the posterior: with the cell's oracle) on the "
    "principal components of that latent, fit over all cells, signed to grow with the distance to the goal. "
    "Framed: the 2x2 cells of Fig. 2D, split by a wall. S start, G goal."
)


def maze_latent_map_figure(runs: list[RunCurve], note: str = "") -> Any:
    """
    Fig. 2D: every maze cell coloured by its mean score on the first two principal components of
    the latent (:func:`maze_cell_map`), walls drawn, one row per run: its latent from executor
    readings (a VLOG method's prior mean, another method's latent layer) and, beside it, a VLOG
    method's posterior mean (which also reads the cell's oracle). The four wall-separated cells of
    :func:`wall_separated_block` are framed.

    :param runs: one run per row (each with a model, :attr:`RunCurve.model_path`), named by its
        :attr:`RunCurve.name` and seed
    :param note: a line under the figure (e.g. how the runs were chosen)
    :return: the matplotlib figure (the caller saves and closes it)
    :raises ValueError: if ``runs`` is empty or a run has no model
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sb3_vlog.envs.maze import MAZE_CELLS

    if not runs:
        raise ValueError("no runs to draw the latent map of.")
    block = wall_separated_block(MAZE_CELLS)
    fig, axes = plt.subplots(len(runs), 4, figsize=(15, 3.6 * len(runs) + 0.6), squeeze=False, constrained_layout=True)
    for row, run in zip(axes, runs, strict=True):
        model = load_run_model(run)
        vlog = hasattr(getattr(model.policy, "q_net", None), "posterior")
        latents = [("prior mean", False), ("posterior mean", True)] if vlog else [("latent", False)]
        for i, (what, posterior) in enumerate(latents):
            z, dist, cells = maze_latents(model, return_cells=True, posterior=posterior)
            scores, explained = maze_cell_map(z, cells, dist, MAZE_CELLS.shape)
            for k in range(2):
                ax = row[2 * i + k]
                fig.colorbar(draw_cell_map(ax, scores[:, :, k], block), ax=ax, shrink=0.8)
                ax.set_title(f"{what}: PC{k + 1} ({100 * explained[k]:.0f}% of variance)")
        for ax in row[2 * len(latents) :]:
            ax.set_axis_off()
            ax.text(0.5, 0.5, "no posterior", ha="center", va="center", transform=ax.transAxes, color="grey")
        steps = "" if (run.run_dir / "model.zip").is_file() else ", last checkpoint"
        row[0].set_ylabel(f"{run.name}\nseed {run.seed}{steps}", fontsize=10)
    fig.supxlabel(textwrap.fill(LATENT_MAP_CAPTION, 190) + (f"\n{note}" if note else ""), fontsize=9)
    return fig


def plot_maze_latent_map(runs: list[RunCurve], path: str | Path, note: str = "") -> Path:
    """:func:`maze_latent_map_figure`, written to ``path`` as PNG; returns ``path``."""
    import matplotlib.pyplot as plt

    fig = maze_latent_map_figure(runs, note)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_train_stats(runs: list[RunCurve], out_dir: str | Path, names: tuple[str, ...] = ("kl", "beta")) -> list[Path]:
    """
    The training terms of each run over env steps (its ``train_stats.csv``), one panel per term on
    a log scale, one line per run (the VLOG methods log ``kl`` and ``beta``).

    :param runs: runs from :func:`find_runs`
    :param out_dir: where to write ``<env>_train_stats.png``
    :param names: the terms to draw
    :return: the written files (none for runs without those terms)
    """
    import csv

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by_env: dict[str, list[tuple[RunCurve, dict[str, np.ndarray]]]] = defaultdict(list)
    for run in runs:
        path = run.run_dir / "train_stats.csv"
        if not path.is_file():
            continue
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
        if not rows or not all(name in rows[0] for name in names):
            continue
        columns = {key: np.array([float(r[key]) for r in rows]) for key in ("timesteps", *names)}
        by_env[run.env_id].append((run, columns))
    out = Path(out_dir)
    written = []
    for env_id, entries in by_env.items():
        out.mkdir(parents=True, exist_ok=True)
        fig, axes = plt.subplots(1, len(names), figsize=(5.2 * len(names), 3.8), squeeze=False, constrained_layout=True)
        for ax, name in zip(axes[0], names, strict=True):
            for run, columns in sorted(entries, key=lambda e: (e[0].name, e[0].seed)):
                ax.plot(columns["timesteps"], columns[name], label=f"{run.name} seed {run.seed}")
            ax.set(xlabel="env steps", ylabel=name, yscale="log", title=f"{env_id}: {name}")
            ax.legend(fontsize=8)
        path = out / f"{env_id.replace('/', '_')}_train_stats.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(path)
    return written
