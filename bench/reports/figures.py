"""The paper's Figures 4-8 from one benchmark: the map with true and estimated paths, X and Y
against truth over steps, and the squared error per axis over steps (eq. 10/11). Also how every
results figure draws estimators (`plot_estimators`) and places its legend (`legend_outside`)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from bench.core.runner import Benchmark
from bench.core.style import LANDMARKS, WALLS, floats, layer_widths, line_style, marker, mpl_colour
from bench.reports.files import save_figure


def plot_estimators(ax, series: Mapping[str, tuple[np.ndarray, np.ndarray]], marks: int = 10) -> None:
    """Each estimator's (or the truth's) line (x, y), labelled by name, in its shared look
    (bench.core.style): drawn in order from widest to narrowest, with about `marks` hollow
    markers along it, staggered from one line to the next and shrinking with the line, so that
    lines and points that coincide each still show."""
    widths = layer_widths(len(series))
    for i, ((name, (x, y)), lw) in enumerate(zip(series.items(), widths)):
        every = max(len(x) // marks, 1)
        ax.plot(x, y, color=mpl_colour(name), ls=line_style(name), lw=lw, marker=marker(name), ms=3 * lw + 2,
                mfc="none", mew=1.3, markevery=(i * every // len(series), every), label=name)


def legend_outside(ax, **kwargs) -> None:
    """The legend to the right of the axes, outside them, so that it covers no data (the saved
    figure's tight box takes it in); `kwargs` go to `ax.legend`."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, **kwargs)


def labelled(ax, xlabel: str, ylabel: str, title: str) -> None:
    """Axis labels, the title and the legend outside (`legend_outside`), as every results figure has them."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    legend_outside(ax, fontsize=8)


def figures(benchmark: Benchmark, truth: np.ndarray, landmarks: np.ndarray | None, walls: np.ndarray | None,
            out: Path) -> list[Path]:
    """The paper's Figures 4-8 from one seed's benchmark (PNG files in out)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    paths = {r.name: r.trajectory for r in benchmark.results if r.ok}
    with_truth = {"truth": truth, **paths}
    written = []
    steps = np.arange(len(truth))

    def save(fig, name: str) -> None:
        written.append(save_figure(fig, out / name))

    def step_figure(name: str, title: str, ylabel: str, series: dict[str, np.ndarray]) -> None:
        """One of Figures 5-8: a value per step for each estimator (and the truth, if a key)."""
        fig, ax = plt.subplots(figsize=(9, 3.5))
        plot_estimators(ax, {estimator: (steps, values) for estimator, values in series.items()})
        labelled(ax, "step", ylabel, title)
        save(fig, name)

    fig, ax = plt.subplots(figsize=(9, 7.5))
    if walls is not None:
        for seg in walls:
            ax.plot(seg[:, 0], seg[:, 1], color=floats(WALLS), lw=0.6)
    if landmarks is not None:
        ax.scatter(landmarks[:, 0], landmarks[:, 1], s=4, color=floats(LANDMARKS), label="landmarks (truth)")
    plot_estimators(ax, {name: (path[:, 0], path[:, 1]) for name, path in with_truth.items()})
    ax.set_aspect("equal")
    labelled(ax, "x (m)", "y (m)", "Figure 4: map, true and estimated paths")
    save(fig, "fig4_map.png")

    for axis, label in enumerate("XY"):
        number = 5 + axis
        step_figure(f"fig{number}_{label.lower()}.png", f"Figure {number}: {label} position against truth",
                    f"{label} (m)", {name: path[:, axis] for name, path in with_truth.items()})
    for axis, label in enumerate("XY"):
        number = 7 + axis
        step_figure(f"fig{number}_sqerr_{label.lower()}.png",
                    f"Figure {number}: squared error in {label} (eq. {number + 3})", f"squared error in {label} (m²)",
                    {name: (path[:, axis] - truth[:, axis]) ** 2 for name, path in paths.items()})
    return written
