"""Figures of many runs: learning curves (mean ± SEM over seeds) and the maze latent PCA (Fig. 2C)."""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch as th

from sb3_vlog.common.safe_load import safe_custom_objects


@dataclass
class RunCurve:
    """One run's evaluations, read from its directory (see :mod:`sb3_vlog.experiments.runner`)."""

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
            mean, sem = mean_sem(curves)  # type: ignore[arg-type]
            steps = algo_runs[0].timesteps[: len(mean)]
            (line,) = ax.plot(steps, mean, label=f"{algo} (n={len(algo_runs)})")
            ax.fill_between(steps, mean - sem, mean + sem, alpha=0.25)
            for seed, tail_steps, values in seed_tails(algo_runs, curves, len(mean)):  # type: ignore[arg-type]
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


def maze_latents(model: object, noise_draws: int = 20, seed: int = 0, return_cells: bool = False) -> tuple[np.ndarray, ...]:
    """
    The latent of executor observations over every maze cell (``noise_draws`` noisy readings each).

    VLOG methods give the prior mean of z; the deterministic methods their latent layer; an
    actor-critic (AsymmetricPPO) its actor's last hidden layer, which reads the executor only.

    :param return_cells: also return each reading's cell, (n, 2) ints
    :return: the latents (n, d) and each one's distance to the goal (n,) (and the cells)
    """
    from sb3_vlog.envs.maze import GOAL, MAZE_CELLS, goal_distances

    distances = goal_distances(MAZE_CELLS, GOAL)
    rng = np.random.default_rng(seed)
    width, height = MAZE_CELLS.shape
    cells = np.array([(x, y) for x in range(width) for y in range(height)] * noise_draws, dtype=np.float32)
    noisy = cells + rng.uniform(-0.5, 0.5, size=cells.shape).astype(np.float32)
    policy = model.policy  # type: ignore[attr-defined]
    obs = {"observation": th.as_tensor(noisy, device=policy.device)}
    with th.no_grad():
        if hasattr(policy, "actor_latent"):  # an asymmetric actor-critic: the actor's last hidden layer
            z = policy.actor_latent(obs)
        else:
            net = policy.q_net
            z = net.prior(obs).mean if hasattr(net, "prior") else net.latent(net.encode(obs, net.input_keys, net.encoder))
    dist = distances[cells[:, 0].astype(int), cells[:, 1].astype(int)]
    if return_cells:
        return z.cpu().numpy(), dist, cells.astype(int)
    return z.cpu().numpy(), dist


def pca_2d(x: np.ndarray) -> np.ndarray:
    """The first two principal components of the rows of ``x``."""
    centered = x - x.mean(axis=0, keepdims=True)
    _, _, vt = np.linalg.svd(centered, full_matrices=False)
    return centered @ vt[:2].T


def plot_maze_pca(runs: list[RunCurve], out_dir: str | Path) -> list[Path]:
    """
    Fig. 2C: PCA of the latent from executor observations, coloured by distance to the goal, one
    panel per method (its first seed), for the maze runs that saved a model.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sb3_vlog.envs.maze import GOAL, MAZE_CELLS, goal_distances
    from sb3_vlog.registry import get_method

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
        assert run.model_path is not None  # kept above only when it has one
        # no code from the file runs (see sb3_vlog.common.safe_load)
        model = get_method(run.algo).algo_class.load(
            run.model_path, device="cpu", custom_objects=safe_custom_objects(run.model_path)
        )
        z, dist, cells = maze_latents(model, return_cells=True)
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
