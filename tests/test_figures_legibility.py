"""The results figures stay legible: no legend covers any axes' data area (Figure 4 and Figures
5-8, the light ablation, the navigation map), and estimators whose values coincide are still
told apart, each drawn in its own line style and marker from bench.core.style. And Table 2's
figures and recording show seed 0, as the README says."""

from __future__ import annotations

from collections.abc import Iterator
from itertools import combinations
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import estimators
from bench.core import style
from bench.core.runner import Benchmark, RunResult
from bench.experiments.sweep import Cell
from bench.experiments.table2 import Row
from bench.reports import figures as figures_module
from bench.reports import navigation as navigation_module
from bench.reports import sweep as sweep_module
from bench.reports import table2 as table2_module
from estimators.robust import NONE

KALMAN = ("ekf", "ckf", "srckf")  # their paths agree to a millimetre in Table 2


def _assert_legend_clear(fig, what: str) -> None:
    """The figure has a legend, and no legend's box overlaps any axes' box."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None] + list(fig.legends)
    assert legends, f"{what}: no legend"
    for legend in legends:
        box = legend.get_window_extent(renderer)
        for ax in fig.axes:
            area = ax.get_window_extent(renderer)
            assert not box.overlaps(area), (
                f"{what}: the legend (x, y, w, h px) {_px(box.bounds)} covers the axes {_px(area.bounds)}"
            )


def _px(bounds) -> tuple[int, ...]:
    return tuple(int(round(v)) for v in bounds)


def _looks(ax) -> dict[str, tuple[str, str]]:
    """Each labelled line of ax: label -> (line style, marker)."""
    return {line.get_label(): (line.get_linestyle(), line.get_marker())
            for line in ax.get_lines() if not line.get_label().startswith("_")}


def _assert_told_apart(looks: dict[str, tuple[str, str]], what: str) -> None:
    """The coinciding Kalman filters have line styles of their own, and no two estimators share
    both line style and marker."""
    for a, b in combinations(KALMAN, 2):
        assert looks[a][0] != looks[b][0], f"{what}: {a} and {b} coincide and share line style {looks[a][0]!r}"
    names = [n for n in looks if n != "truth"]
    assert len({looks[n] for n in names}) == len(names), f"{what}: two estimators share a look: {looks}"


@pytest.fixture
def drawn(monkeypatch) -> Iterator[dict[str, object]]:
    """Every figure the report modules save, by file name (kept open, not written), each checked
    for its legend first."""
    import matplotlib.pyplot as plt

    kept: dict[str, object] = {}

    def keep(fig, path):
        _assert_legend_clear(fig, path.name)
        kept[path.name] = fig
        return path

    for module in (figures_module, sweep_module, navigation_module, table2_module):
        monkeypatch.setattr(module, "save_figure", keep)
    yield kept
    for fig in kept.values():
        plt.close(fig)


def test_every_built_in_has_a_look_of_its_own():
    names = estimators.available()
    looks = {n: (style.line_style(n), style.marker(n)) for n in names}
    _assert_told_apart(looks, "bench.core.style")


def test_the_map_and_the_step_figures_keep_their_legends_off_coinciding_estimators(drawn, tmp_path):
    rng = np.random.default_rng(3)
    truth = np.cumsum(rng.normal(0.0, 0.3, (41, 3)), axis=0)
    shared = truth + rng.normal(0.0, 0.05, truth.shape)  # the Kalman filters: one path
    paths = {name: shared for name in KALMAN} | {
        name: truth + rng.normal(0.0, 0.02, truth.shape) for name in ("isam2", "batch", "isam2-huber", "batch-huber")
    }
    results = tuple(RunResult(n, None, p, {}, None, None, 0.0, 40) for n, p in paths.items())
    landmarks = truth[::5, :2] + 1.0
    figures_module.figures(Benchmark("unit", "hash", 40, results, None, "no reference", NONE), truth, landmarks, None,
                           tmp_path)
    assert {"fig4_map.png", "fig5_x.png", "fig6_y.png", "fig7_sqerr_x.png", "fig8_sqerr_y.png"} <= set(drawn)
    for name, fig in drawn.items():
        (ax,) = fig.axes
        looks = _looks(ax)
        assert set(paths) <= set(looks), name
        _assert_told_apart(looks, name)
    map_lines = {line.get_label(): line for line in drawn["fig4_map.png"].axes[0].get_lines()}
    widths = [map_lines[n].get_linewidth() for n in ("truth", *paths)]
    assert widths == sorted(widths, reverse=True) and widths[0] > widths[-1], "drawn widest first"


def _row(name: str, rmse: float) -> Row:
    return Row(name, 2, (), (rmse, rmse), rmse, 0.0, None, None, None, None, None, None, None, "huber:1.345")


def test_the_light_ablation_keeps_its_legend_off_coinciding_estimators(drawn, tmp_path):
    names = [*KALMAN, "isam2", "batch-huber"]
    cells = tuple(
        Cell(light, use_filter, "huber:1.345", "stream", {},
             tuple(_row(n, 0.03 + 0.01 * light if n in KALMAN else 0.01) for n in names))
        for light in (0.0, 1.0, 2.0) for use_filter in (True, False)
    )
    sweep_module.plot(cells, names, tmp_path / "light_ablation.png")
    fig = drawn["light_ablation.png"]
    assert len(fig.axes) == 2  # filter on, filter off
    for ax in fig.axes:
        looks = _looks(ax)
        assert set(looks) == set(names)
        _assert_told_apart(looks, ax.get_title())


def test_the_nees_figure_gives_each_estimator_a_panel_with_its_bounds(drawn, tmp_path):
    from bench.experiments.table2 import NeesCurve, step_bounds

    rng = np.random.default_rng(5)
    shared = np.r_[1e-20, 3.0 + rng.gamma(3.0, 0.6, 59)]  # the Kalman filters: one line; step 0 known exactly
    curves = [NeesCurve(n, np.arange(60), shared, 5, step_bounds(5)) for n in KALMAN]
    curves += [NeesCurve(n, np.arange(60), rng.gamma(3.0, 1.0, 60), 5, step_bounds(5)) for n in ("isam2", "batch")]
    table2_module.nees_figure(curves, tmp_path / "table2_nees.png")
    fig = drawn["table2_nees.png"]
    assert len(fig.axes) == len(curves)
    low, high = step_bounds(5)
    for ax, curve in zip(fig.axes, curves):
        (line,) = [line for line in ax.get_lines() if not line.get_label().startswith("_")]
        assert line.get_label() == curve.name and len(line.get_xdata()) == 59  # from step 1
        levels = {round(line.get_ydata()[0], 6) for line in ax.get_lines() if line.get_label().startswith("_")}
        assert {round(low, 6), round(high, 6)} <= levels, levels
        assert ax.get_ylim()[0] >= 0.1  # the known start does not squash the scale
        assert any(f"{curve.name}: " in t.get_text() and "% of steps inside" in t.get_text() for t in ax.texts)


def test_the_navigation_map_keeps_its_legend_off_the_paths(drawn, tmp_path):
    loop = np.array([[0.0, 0.0, 0.0], [20.0, 0.0, 0.0], [20.0, 15.0, 0.0], [0.0, 15.0, 0.0]])
    results = tuple(SimpleNamespace(name=n, true_path=loop, estimated_path=loop + 0.1) for n in ("ekf", "isam2"))
    tour = SimpleNamespace(start=loop[0], goals=loop[1:, :2])
    walls = np.array([[[-1.0, -1.0], [21.0, -1.0]], [[21.0, -1.0], [21.0, 16.0]]])
    navigation_module.figure(results, tour, walls, tmp_path / "navigation.png")
    assert "navigation.png" in drawn


def test_the_figures_and_the_recording_show_seed_0_as_the_readme_says(monkeypatch, tmp_path):
    from bench.recordings import table2 as recording
    from bench.reports import table2 as report

    readme = " ".join((Path(__file__).resolve().parents[1] / "README.md").read_text().split())
    assert "the other figures and the recording seed 0 only" in readme
    route = SimpleNamespace(truth=np.zeros((1, 3)), plan=None,
                            grid=SimpleNamespace(occupied=None, resolution=1.0, origin=(0.0, 0.0)))
    building = SimpleNamespace(landmarks=None, walls=None, landmark_map={})
    seeds = tuple((seed, SimpleNamespace(stream_hash=f"seed {seed}")) for seed in (0, 1, 2))
    from bench.core.metrics import Evaluation

    result = SimpleNamespace(table=SimpleNamespace(evaluation=Evaluation()), scenario=SimpleNamespace(route=route, building=building), seeds=seeds,
                             nees_curves=lambda: ())  # the NEES figure averages every seed
    shown: list[tuple[str, str]] = []

    def shows(what: str):
        return lambda bench, *args: shown.append((what, bench.stream_hash)) or []

    monkeypatch.setattr(report, "write_table", lambda *args: [])
    monkeypatch.setattr(report, "figures", shows("figures"))
    monkeypatch.setattr(report, "write_outputs", shows("runs"))
    monkeypatch.setattr(recording, "tracks_of", shows("recording"))
    monkeypatch.setattr(recording, "camera_frames", lambda *args: iter(()))
    monkeypatch.setattr(recording, "PlanLayer", lambda *args: None)
    monkeypatch.setattr(recording, "write_recording", lambda path, **kwargs: path)
    report.write_table2(result, tmp_path, "test")
    recording.record_table2(result, tmp_path / "table2.rrd")
    assert shown == [("figures", "seed 0"), ("runs", "seed 0"), ("recording", "seed 0")]
