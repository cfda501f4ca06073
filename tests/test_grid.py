"""Grids in a file (issue 13, item 3): `vslam-bench sweep --grid GRID.toml` runs every combination
of the axes the file names (data sets, estimators and their configurations, seeds, lights, filter,
outlier policies) into one tidy long-format table, a row per run with every axis a column (CSV
and JSON lines), beside the markdown summary; a bad grid file is one line naming the line and
the key."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from conftest import stream_cache

from bench.cli.main import main
from bench.experiments.grid import GridError, read_grid
from estimators.robust import DEFAULT, NONE, Robust

STEPS = 20


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return stream_cache(tmp_path_factory.mktemp("cache"), STEPS)


def grid_file(tmp_path: Path, text: str, name: str = "study.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_a_grid_reads_its_axes_and_fills_the_rest(tmp_path, sim_file):
    grid = read_grid(grid_file(tmp_path, f"""
[grid]
estimators = ["ekf", "isam2[update_every=5, relinearize_skip=1]"]
datasets = ["building", "dlr:{sim_file}"]
lights = [0.5, 1]
filter = [true, false]
robust = ["huber:3", "none"]
seeds = 3
"""))
    assert grid.estimators == ("ekf", "isam2[relinearize_skip=1,update_every=5]")
    assert grid.files == (f"dlr:{sim_file}",) and grid.building_lights == (0.5, 1.0) and grid.seeds == 3
    assert grid.filters == (True, False) and grid.policies == (DEFAULT, NONE)
    plain = read_grid(grid_file(tmp_path, '[grid]\nestimators = ["ckf"]\n', "plain.toml"))
    assert (plain.datasets, plain.seeds, plain.lights, plain.filters, plain.policies) == (
        ("building",), 2, (1.0,), (True,), (Robust.parse(str(DEFAULT)),))
    files_only = read_grid(grid_file(tmp_path, f'[grid]\nestimators = ["ekf"]\ndatasets = ["dlr:{sim_file}"]\n', "f.toml"))
    assert files_only.building_lights == ()


BAD = [
    ('[grid]\nestimators = ["ekf"]\nseeds = = 2\n', "not TOML", "at line 3"),
    ('[grid]\nestimators = ["ekf"]\n\nlight = [1]\n', "line 4, key 'light': not an axis; the axes are datasets", ""),
    ('[grid]\nseeds = 2\nestimators = ["ekf[nope=1]"]\n', "line 3, key 'estimators'", "accepted keys: initial_capacity"),
    ('[grid]\nestimators = ["zzz"]\n', "line 2, key 'estimators'", "unknown estimator 'zzz'"),
    ('[grid]\nestimators = ["ekf"]\nrobust = ["huber:3", "wat"]\n', "line 3, key 'robust'", "unknown kind 'wat'"),
    ('[grid]\nestimators = ["ekf"]\nseeds = 0\n', "line 3, key 'seeds'", "positive integer"),
    ('[grid]\nestimators = ["ekf"]\nseeds = true\n', "key 'seeds'", "positive integer"),
    ('[grid]\nestimators = ["ekf"]\nlights = [1, -1]\n', "line 3, key 'lights'", ">= 0"),
    ('[grid]\nestimators = ["ekf"]\nfilter = [1]\n', "key 'filter'", "list of bool"),
    ('[grid]\nestimators = ["ekf", "ekf"]\n', "key 'estimators'", "given twice"),
    ('[grid]\nestimators = []\n', "key 'estimators'", "non-empty list"),
    ('[grid]\nestimators = ["ekf"]\ndatasets = ["dlr:/no/such/file.txt"]\n', "line 3, key 'datasets'", "no such file"),
    ('[grid]\nestimators = ["ekf"]\ndatasets = ["kitti"]\n', "key 'datasets'", "neither 'building' nor"),
    ('[grid]\nseeds = 2\n', "line 1", "needs `estimators"),
    ('estimators = ["ekf"]\n', "line 1", "one table [grid]"),
]


@pytest.mark.parametrize(("text", "where", "why"), BAD, ids=[b[1][:30] for b in BAD])
def test_a_bad_grid_names_the_file_the_line_and_the_key(tmp_path, text, where, why):
    path = grid_file(tmp_path, text)
    with pytest.raises(GridError) as caught:
        read_grid(path)
    message = str(caught.value)
    assert message.startswith(str(path)) and where in message and why in message, message


def test_the_command_runs_a_grid_into_one_tidy_table(cache, sim_file, tmp_path, capsys):
    path = grid_file(tmp_path, f"""
[grid]
datasets = ["building", "dlr:{sim_file}"]
estimators = ["ekf", "ekf[robust=none]"]
seeds = 2
lights = [1]
robust = ["huber:3", "cauchy"]
""")
    out = tmp_path / "out"
    code = main(["sweep", "--grid", str(path), "--steps", str(STEPS), "--cache", str(cache), "--workers", "1",
                 "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    with (out / "study_runs.csv").open() as f:
        rows = list(csv.DictReader(f))
    # (1 light x 1 filter x 2 seeds on the building + 1 file) x 2 estimators x 2 policies
    assert len(rows) == 12 and all(r["ok"] == "True" for r in rows)
    assert {r["dataset"] for r in rows} == {"building", f"dlr:{sim_file}"}
    assert {(r["estimator"], r["policy"], r["robust"]) for r in rows} == {
        ("ekf", "huber:3", "huber:3"), ("ekf", "cauchy:2.3849", "cauchy:2.3849"),
        ("ekf[robust=none]", "huber:3", "none"), ("ekf[robust=none]", "cauchy:2.3849", "none")}
    building = [r for r in rows if r["dataset"] == "building"]
    assert {r["seed"] for r in building} == {"0", "1"} and {r["light"] for r in building} == {"1.0"}
    assert all(float(r["rmse"]) > 0 and r["nees"] and r["nis"] for r in rows)
    assert [r["seed"] for r in rows if r["dataset"] != "building"] == ["", "", "", ""]
    lines = [json.loads(line) for line in (out / "study_runs.jsonl").read_text().splitlines()]
    assert len(lines) == 12 and lines[0].keys() == rows[0].keys() and lines[-1]["seed"] is None
    text = (out / "study.md").read_text()
    assert "# Grid study.toml" in text and f"## dlr:{sim_file}, policy `cauchy:2.3849`" in text
    assert "study_runs.csv" in text and (out / "study.png").stat().st_size > 10_000


def test_grid_and_axis_options_do_not_mix_and_a_bad_grid_is_one_line(tmp_path, capsys):
    path = grid_file(tmp_path, '[grid]\nestimators = ["ekf"]\nlights = "one"\n')
    assert main(["sweep", "--grid", str(path), "--lights", "1", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "sets the axes; leave out --lights" in err and "Traceback" not in err
    assert main(["sweep", "--grid", str(path), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "line 3, key 'lights'" in err and len(err.splitlines()) == 1 and "Traceback" not in err


def test_the_example_grid_of_the_readme_reads():
    from plugin_support import REPO

    grid = read_grid(REPO / "grids" / "example.toml")
    assert "batch[optimizer=dogleg]" in grid.estimators and grid.files == ("victoria-park",)
    assert "grids/example.toml" in (REPO / "README.md").read_text()
