"""One colour table (bench.core.style) for figures and recordings."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("RERUN_ANALYTICS", "0")

import estimators  # noqa: E402
import rerun.chunk as rc  # noqa: E402

from bench.core import style  # noqa: E402
from bench.core.runner import Benchmark, RunResult  # noqa: E402
from bench.recordings.rerun import tracks_of, write_recording  # noqa: E402
from bench.reports import figures as figures_module  # noqa: E402
from estimators.robust import NONE  # noqa: E402

BUILT_IN = [*estimators.available(), "truth"]


def test_every_built_in_and_the_truth_has_a_fixed_colour():
    assert set(BUILT_IN) <= set(style.COLOURS)
    for name in BUILT_IN:
        colour = style.colour_for(name)
        assert colour == style.COLOURS[name]
        assert len(colour) == 3 and all(isinstance(c, int) and 0 <= c <= 255 for c in colour)


def test_no_two_built_ins_share_a_colour():
    colours = [style.colour_for(n) for n in BUILT_IN]
    assert len(set(colours)) == len(colours)


def test_a_variant_is_a_related_shade_and_drawn_dashed():
    for variant in ("ekf-fej", "isam2-huber"):
        base = style.base_of(variant)
        assert base == variant.rpartition("-")[0]
        assert style.colour_for(variant) == style.shade(style.colour_for(base)) != style.colour_for(base)
        assert style.line_style(variant) == "--" and style.line_style(base) == "-"


def test_a_plug_in_gets_a_stable_colour_from_the_fallback_table():
    colour = style.colour_for("my-plugin")
    assert colour in style.FALLBACK
    assert colour == style.colour_for("my-plugin")
    assert len({style.colour_for(f"plugin-{i}") for i in range(40)}) > 1  # the hash spreads names out
    assert style.colour_for("my-plugin-huber") == style.shade(colour)


def test_matplotlib_colours_are_the_same_colours_as_floats():
    for name in [*BUILT_IN, "my-plugin"]:
        assert np.allclose(np.array(style.mpl_colour(name)) * 255, style.colour_for(name))


def _rgb(packed: int) -> tuple[int, int, int]:
    return (packed >> 24) & 255, (packed >> 16) & 255, (packed >> 8) & 255


def test_a_figure_and_a_recording_draw_an_estimator_in_the_same_colour(tmp_path, monkeypatch):
    rng = np.random.default_rng(5)
    truth = np.cumsum(rng.normal(0.0, 0.2, (21, 3)), axis=0)
    names = ["ekf", "isam2", "isam2-huber", "my-plugin"]
    results = tuple(RunResult(n, None, truth + rng.normal(0.0, 0.05, truth.shape), {}, None, None, 0.0, 20)
                    for n in names)
    benchmark = Benchmark("unit", "hash", 20, results, None, "no reference", NONE)
    drawn: dict[str, list] = {}

    def keep(fig, path):  # the figures' lines by label, instead of the files
        drawn[path.name] = [(line.get_label(), line.get_color(), line.get_linestyle())
                            for ax in fig.axes for line in ax.get_lines()]
        return path

    monkeypatch.setattr(figures_module, "save_figure", keep)
    figures_module.figures(benchmark, truth, None, None, tmp_path)
    map_lines = {label: (colour, ls) for label, colour, ls in drawn["fig4_map.png"]}
    rrd = write_recording(tmp_path / "run.rrd", name="unit", truth=truth, landmarks_truth=None, walls=None,
                          tracks=tracks_of(benchmark))
    recorded = {}
    for chunk in rc.RrdReader(rrd).stream():
        entity = chunk.entity_path.lstrip("/")
        data = chunk.to_record_batch().to_pydict()
        if entity.endswith("/path") and "LineStrips3D:colors" in data:
            recorded[entity.split("/")[1]] = {_rgb(c) for row in data["LineStrips3D:colors"] for c in row}
    for name in ["truth", *names]:
        figure_rgb = tuple(round(c * 255) for c in map_lines[name][0])
        assert recorded[name] == {figure_rgb} == {style.colour_for(name)}, name
    assert map_lines["isam2-huber"][1] == "--" and map_lines["isam2"][1] == "-"
    for name in ("fig5_x.png", "fig8_sqerr_y.png"):  # the step figures use the same colours
        for label, colour, _ in drawn[name]:
            assert colour == pytest.approx(style.mpl_colour(label)), (name, label)
