"""Plug-ins are opt-in (issue 11): with plug-ins installed, a working one and a broken one, the
default rows of `run`, `table2` and `sweep` are exactly the built-ins, so a table does not depend
on whatever else is in the environment; a plug-in runs when named (--estimator NAME) or with
--plugins, which adds every installed one; `list` still shows them, marked, and says how."""

from __future__ import annotations

import json
from importlib.metadata import EntryPoint
from pathlib import Path

import pytest
from conftest import stream_cache

import estimators
from bench.cli.main import build_parser, main
from bench.cli.options import PLUGINS_WHEN, estimator_names
from estimators import registry

WORKING, BROKEN = "dead-reckoning", "broken-plugin"
STEPS = 5  # the simulated building's first steps: enough for a row, cheap to build
BUILT_INS = registry.defaults()  # what runs when none is named


@pytest.fixture
def plugins(monkeypatch) -> list[str]:
    """A working and a broken (its module does not exist) plug-in, installed as entry points."""
    eps = [EntryPoint(WORKING, "test_runner:DeadReckoning", estimators.ENTRY_POINT_GROUP),
           EntryPoint(BROKEN, "no_such_module_xyz:Thing", estimators.ENTRY_POINT_GROUP)]
    monkeypatch.setattr(registry, "entry_points", lambda group: eps if group == estimators.ENTRY_POINT_GROUP else [])
    return sorted([WORKING, BROKEN])


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    """A --cache holding the building's first STEPS steps as streams, filter on and off."""
    return stream_cache(tmp_path_factory.mktemp("cache"), STEPS)


def run_rows(argv: list[str], sim_file: Path, out: Path, capsys) -> tuple[int, list[str], str]:
    """`vslam-bench run` on the small simulated file: exit code, its rows, stderr."""
    code = main(["run", "--dataset", f"dlr:{sim_file}", "--out", str(out), "--progress", "never", "--no-rerun", *argv])
    err = capsys.readouterr().err
    return code, list(json.loads((out / "metrics.json").read_text())), err


def simulation(command: str, argv: list[str], cache: Path, out: Path, capsys) -> tuple[int, list[str], str]:
    """`table2` (no Victoria Park) or `sweep` (light 1) on the tiny building, in this process:
    exit code, the rows of its first table, stderr."""
    extra = ["--no-victoria", "--no-rerun"] if command == "table2" else ["--lights", "1"]
    code = main([command, "--steps", str(STEPS), "--seeds", "1", "--workers", "1", "--cache", str(cache),
                 "--out", str(out), *extra, *argv])
    err = capsys.readouterr().err
    if command == "table2":
        rows = json.loads((out / "table2.json").read_text())["simulated"]["rows"]
    else:
        rows = json.loads((out / "light_ablation.json").read_text())["cells"][0]["rows"]
    return code, [r["name"] for r in rows], err


def test_run_by_default_runs_exactly_the_builtins(plugins, sim_file, tmp_path, capsys):
    code, rows, err = run_rows([], sim_file, tmp_path, capsys)
    assert code == 0, err
    assert rows == BUILT_INS


def test_run_runs_a_named_plugin_and_with_plugins_every_one(plugins, sim_file, tmp_path, capsys):
    code, rows, err = run_rows(["--estimator", WORKING], sim_file, tmp_path / "named", capsys)
    assert code == 0, err
    assert rows == [WORKING]
    code, rows, err = run_rows(["--estimator", "ekf", "--plugins"], sim_file, tmp_path / "all", capsys)
    assert code == 1  # the broken plug-in fails its own row
    assert rows == ["ekf", *plugins]
    assert f"{BROKEN} failed: create: ImportError: estimator plug-in {BROKEN!r}" in err
    code, rows, _ = run_rows(["--plugins"], sim_file, tmp_path / "default-and-all", capsys)
    assert rows == BUILT_INS + plugins


@pytest.mark.parametrize("command", ["table2", "sweep"])
def test_simulations_by_default_run_exactly_the_builtins(command, plugins, cache, tmp_path, capsys):
    code, rows, err = simulation(command, [], cache, tmp_path, capsys)
    assert code == 0, err
    assert rows == BUILT_INS


@pytest.mark.parametrize("command", ["table2", "sweep"])
def test_simulations_run_a_named_plugin_and_with_plugins_every_one(command, plugins, cache, tmp_path, capsys):
    code, rows, err = simulation(command, ["--estimator", WORKING], cache, tmp_path / "named", capsys)
    assert code == 0, err
    assert rows == [WORKING]
    code, rows, err = simulation(command, ["--estimator", "ekf", "--plugins"], cache, tmp_path / "all", capsys)
    assert code == 1 and f"{BROKEN} failed" in err
    assert rows == ["ekf", *plugins]


@pytest.mark.parametrize("command", ["run", "table2", "sweep", "navigate"])  # navigate then sets the batch ones aside
def test_every_command_that_runs_estimators_chooses_them_alike(command, plugins):
    parser = build_parser()
    assert estimator_names(parser.parse_args([command])) == BUILT_INS
    assert estimator_names(parser.parse_args([command, "--plugins"])) == BUILT_INS + plugins
    assert estimator_names(parser.parse_args([command, "--estimator", BROKEN])) == [BROKEN]


def test_list_marks_the_plugins_and_says_how_to_run_them(plugins, capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert all(f"  {name}  (plug-in)  keys: " in out for name in plugins)
    assert all(f"  {name}  keys: " in out for name in BUILT_INS)
    assert PLUGINS_WHEN in out and "--estimator NAME" in PLUGINS_WHEN and "--plugins" in PLUGINS_WHEN


def test_list_says_nothing_of_plugins_when_none_is_installed(monkeypatch, capsys):
    monkeypatch.setattr(registry, "entry_points", lambda group: [])
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "(plug-in)" not in out and PLUGINS_WHEN not in out
