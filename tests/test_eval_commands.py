"""`vslam-bench filters` and `vslam-bench planning`: their options, a small planning run through
the command, and the filters report written from a result computed on a few frames."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from bench.cli.main import main
from bench.experiments.frontend_eval import (
    LIGHTS, RenderedResult, StreamRow, drive, evaluate_level, figure_rows,
)
from bench.experiments.light_filter import NAMES, STEPS, FrameScores, HighlightResult, ImageScore, StepRow
from bench.reports.filters import markdown, write_filters
from bench.sim.camera import DEFAULT_CAMERA
from planners import SEARCHES


def _help(command: str, capsys) -> str:
    with pytest.raises(SystemExit) as exit_:
        main([command, "--help"])
    assert exit_.value.code == 0
    return capsys.readouterr().out


def test_filters_help_lists_its_options(capsys) -> None:
    text = _help("filters", capsys)
    assert "--out" in text and "results/filters.md" in text
    assert "rest" not in text


def test_planning_help_lists_its_options(capsys) -> None:
    text = _help("planning", capsys)
    for option in ("--pairs", "--random-grids", "--seed", "--out"):
        assert option in text
    assert "rest" not in text


def test_planning_rejects_zero_pairs(capsys) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["planning", "--pairs", "0"])
    assert exit_.value.code == 2
    assert "positive integer" in capsys.readouterr().err


def _tables(text: str) -> list[dict[str, list[str]]]:
    """Every search table of the planning report: search name -> its cells."""
    tables, current = [], None
    for line in text.splitlines():
        if line.startswith("| search |"):
            current = {}
            tables.append(current)
        elif current is not None and line.startswith("| ") and not line.startswith("| ---"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            current[cells[0]] = cells[1:]
        elif not line.startswith("|"):
            current = None
    return tables


def test_planning_command_writes_the_report(tmp_path: Path, capsys) -> None:
    out = tmp_path / "planning.md"
    argv = ["planning", "--pairs", "2", "--random-grids", "2", "--seed", "3", "--out", str(out)]
    assert main(argv) == 0
    stdout, err = capsys.readouterr()
    text = out.read_text()
    assert f"wrote {out}" in err
    assert text.strip() == stdout.strip()
    assert f"Command: `vslam-bench planning --pairs 2 --random-grids 2 --seed 3 --out {out}`" in text
    assert "## Random grids (30 % of cells occupied, seed 3)" in text
    assert "2 grids of 100 x 100 cells at 0.1 m" in text
    assert re.search(r"; 2 start/goal pairs drawn from the free cells \(seed 3\)", text)
    assert re.search(r"; 4 start/goal pairs drawn from the free cells \(seed 3\)", text)  # 2 per random grid
    tables = _tables(text)
    assert len(tables) == 3
    for table, pairs in zip(tables, (2, 2, 4)):
        assert list(table) == list(SEARCHES)
        astar = table["astar"]
        assert astar[1] == "1.00" and astar[2] == "-" and astar[4] == "1.000"
        assert table["dijkstra"][4] == "1.000"  # the optimum
        for name in ("dijkstra", "bfs", "dfs"):
            fewer, total = table[name][2].split(" / ")
            assert int(total) == pairs and 0 <= int(fewer) <= pairs
            assert float(table[name][4]) >= 1.0
    assert "## Route and timing (the simulated building)" in text
    assert "reached True" in text


def _highlights() -> HighlightResult:
    """A HighlightResult with made-up numbers (the real one reads the shared images)."""
    rng = np.random.default_rng(0)
    tile = rng.integers(0, 256, (24, 32, 3), dtype=np.uint8)
    images = tuple(ImageScore(name, (32, 24), (30.0 + k, 0.95), (37.0 + k, 0.96), 36.5 + k, 0.05, 0.02,
                              (tile, tile, tile)) for k, name in enumerate(NAMES))
    steps = tuple(StepRow(m.label, tuple(35.0 + k for k in range(len(NAMES)))) for m in STEPS)
    frames = FrameScores(((30.0, 33.0, 34.0),) * 4, 10, 12, (0.5, 0.5, 0.5), 0.002, 0.008, 0.0005,
                         (tile, np.zeros((24, 32), bool), tile, tile))
    return HighlightResult(images, steps, frames)


def _rendered() -> RenderedResult:
    """A RenderedResult computed on a few frames at two light levels."""
    poses = drive(4)
    levels = tuple(evaluate_level(light, poses) for light in (LIGHTS[0], LIGHTS[3]))
    base = levels[0].raw
    speeds = {"render": 3.0, "render building": 4.0, "detect": 1.0, "detect cv-blob": 1.5,
              "detect + refine centres": 2.5, "light_mask": 0.5, "remove_light": 2.5}
    streams = (StreamRow(False, "a" * 64, {"detections": 9, "matched": 7, "clutter": 2, "missed": 1}),
               StreamRow(True, "b" * 64, {"detections": 8, "matched": 7, "clutter": 1, "missed": 1}))
    return RenderedResult(DEFAULT_CAMERA, 50.0, levels, speeds, "1 wall", {
        "moments": (base, levels[1].raw), "cv-blob": (base, levels[1].raw)}, 4.0, (12.0, 6.0),
        streams, figure_rows(DEFAULT_CAMERA))


def test_filters_report_from_results(tmp_path: Path) -> None:
    highlights, rendered = _highlights(), _rendered()
    out = tmp_path / "filters.md"
    written = write_filters(highlights, rendered, out, "vslam-bench filters --out x.md")
    assert written[0] == out and out.read_text() == markdown(highlights, rendered, "vslam-bench filters --out x.md")
    names = {p.name for p in written[1:]}
    assert names == {f"highlights_{n}.png" for n in (*NAMES, "frame")} | {"frontend_frames.png",
                                                                          "frontend_range.png"}
    assert all((tmp_path / "figures" / n).stat().st_size > 0 for n in names)
    text = out.read_text()
    assert text.count("`vslam-bench filters --out x.md`") == 2  # the title's line and the highlight section's
    for heading in ("# Light filter and circle detection", "## Light filter on the highlight images",
                    "### Each step beyond plain Yang 2010 (PSNR, dB)", "### remove_light on rendered frames",
                    "## Rendered frames: light filter and circle detection", "### Range and pixel noise",
                    "### Detection method (measured, then chosen)",
                    "### Speed per 320 x 240 frame, one core (median of repeats)",
                    "### The front-end stream (drive of 40 frames at light 1)"):
        assert f"\n{heading}\n" in f"\n{text}"
    assert "| animals | 32x24 | 30.00 / 0.9500 | **37.00** / 0.9600 | 36.5 | 37.5 | met (+0.50 dB) | 0.050 |" in text
    assert "| mean | | 31.50 | **38.50** |" in text and "moonshot (mean >= 37.9): met" in text
    assert f"| {STEPS[0].label} | 35.00 | 36.00 | 37.00 | 38.00 | 36.50 |" in text
    assert "remove_light **2.00 ms** (target 2 ms; light_mask alone 0.50 ms)" in text
    lights = [row.split(" | ")[0] for row in text.splitlines() if re.match(r"\| (0|1) \| \d+\.\d %", row)]
    assert lights == ["| 0", "| 1"]
    assert "| without filter | `aaaaaaaaaaaaaaaa` | 9 | 7 | 2 | 1 |" in text
    assert "| with filter | `bbbbbbbbbbbbbbbb` | 8 | 7 | 1 | 1 |" in text
    assert "| remove_light (filters.light) | 2.50 | <= 2 ms: missed by 0.50 ms (1.2x) |" in text
    assert "| render, simulated building (1 wall) | 4.00 (250 frames/s) | >= 200 frames/s: met |" in text
