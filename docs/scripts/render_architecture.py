"""Draw the VLOG architecture figure of the docs (``docs/_static/vlog_architecture.svg``).

Usage::

    python docs/scripts/render_architecture.py [--out docs/_static]

Training: the prior encoder reads the executor observation x, the posterior encoder reads x and
the oracle (x_hat); each ends in a Gaussian latent head; Q is regressed from a posterior sample
through the shared dueling decoder, and the KL pulls the prior towards the posterior. Acting: the
prior alone. Needs matplotlib.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.axes import Axes
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

INPUT = "#e8eef7"
PRIOR = "#fde7c8"
POSTERIOR = "#d9f0d3"
SHARED = "#e6e0f3"
LOSS = "#f7d4d4"


def box(ax: Axes, x: float, y: float, w: float, h: float, text: str, color: str) -> tuple[float, float, float, float]:
    """A rounded box centred at (x, y); returns its left, right, bottom and top edges."""
    ax.add_patch(
        FancyBboxPatch(
            (x - w / 2, y - h / 2), w, h, boxstyle="round,pad=0.02,rounding_size=0.08", fc=color, ec="#333333", lw=1.2
        )
    )
    ax.text(x, y, text, ha="center", va="center", fontsize=9)
    return x - w / 2, x + w / 2, y - h / 2, y + h / 2


def arrow(ax: Axes, start: tuple[float, float], end: tuple[float, float], text: str = "", dashed: bool = False) -> None:
    """An arrow from ``start`` to ``end``, with an optional label at its middle."""
    ax.add_patch(
        FancyArrowPatch(
            start, end, arrowstyle="-|>", mutation_scale=14, lw=1.3, color="#333333", linestyle="--" if dashed else "-"
        )
    )
    if text:
        ax.text((start[0] + end[0]) / 2, (start[1] + end[1]) / 2 + 0.12, text, ha="center", va="bottom", fontsize=9)


def render(out: Path) -> Path:
    fig, (train, act) = plt.subplots(
        2, 1, figsize=(7.8, 5.6), gridspec_kw={"height_ratios": [3.2, 1.3]}, constrained_layout=True
    )
    for ax, title in ((train, "training"), (act, "acting (predict): the oracle is never read")):
        ax.set_xlim(0, 10.25)
        ax.set_axis_off()
        ax.set_title(title, fontsize=11, loc="left")
    train.set_ylim(0, 3.4)
    act.set_ylim(0, 1.2)

    # training: two encoders, two latent heads, one decoder
    box(train, 0.9, 2.8, 1.5, 0.5, "x (executor)", INPUT)
    box(train, 0.9, 0.8, 1.5, 0.6, "x̂ = (x, oracle)", INPUT)
    box(train, 3.0, 2.8, 1.9, 0.5, "prior encoder", PRIOR)
    box(train, 3.0, 0.8, 1.9, 0.5, "posterior encoder", POSTERIOR)
    box(train, 5.4, 2.8, 2.0, 0.6, r"p(z | x)" "\n" r"$\mu_p, \sigma_p$", PRIOR)
    box(train, 5.4, 0.8, 2.0, 0.6, r"q(z | x̂)" "\n" r"$\mu_q, \sigma_q$", POSTERIOR)
    box(train, 5.4, 1.8, 1.7, 0.45, "KL(q ‖ p) · β", LOSS)
    box(train, 7.95, 0.8, 1.9, 0.6, "dueling decoder\nQ = V + A - mean(A)", SHARED)
    box(train, 9.65, 0.8, 1.1, 0.6, "½(Q[a] - y)²", LOSS)
    arrow(train, (1.65, 2.8), (2.05, 2.8))
    arrow(train, (1.65, 0.8), (2.05, 0.8))
    arrow(train, (3.95, 2.8), (4.4, 2.8))
    arrow(train, (3.95, 0.8), (4.4, 0.8))
    arrow(train, (5.4, 2.5), (5.4, 2.03))
    arrow(train, (5.4, 1.1), (5.4, 1.57))
    arrow(train, (6.4, 0.8), (7.0, 0.8), "z ~ q")
    arrow(train, (8.9, 0.8), (9.1, 0.8))
    train.text(
        7.2,
        2.65,
        "β adapts towards a KL target (Eq. 3);\nthe prior learns only through the KL",
        fontsize=9,
        ha="left",
        va="center",
        color="#444444",
    )

    # acting: the prior alone, through the same decoder
    box(act, 0.9, 0.55, 1.5, 0.5, "x (executor)", INPUT)
    box(act, 3.0, 0.55, 1.9, 0.5, "prior encoder", PRIOR)
    box(act, 5.4, 0.55, 2.0, 0.5, r"z = $\mu_p$ (or z ~ p)", PRIOR)
    box(act, 7.95, 0.55, 1.9, 0.5, "dueling decoder", SHARED)
    box(act, 9.65, 0.55, 1.1, 0.5, "argmax Q", INPUT)
    for a, b in ((1.65, 2.05), (3.95, 4.4), (6.4, 7.0), (8.9, 9.1)):
        arrow(act, (a, 0.55), (b, 0.55))
    path = out / "vlog_architecture.svg"
    fig.savefig(path)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "_static")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    print("wrote", render(args.out))


if __name__ == "__main__":
    main()
