"""The outlier policy as one axis of every run (issue 12, item 1): `--robust` reaches every
built-in of `run`, `table2`, `sweep` and `navigate`, rows say what they ran under (a plug-in
that declares it ignores policies says "ignored"; one that neither takes nor ignores one fails
its row), a run made under one policy is never another's cache hit, and `sweep` compares
policies cell by cell."""

from __future__ import annotations

import json
from importlib.metadata import EntryPoint
from pathlib import Path

import pytest
from conftest import stream_cache

import estimators
from bench.cli.main import main
from estimators import registry
from estimators.robust import DEFAULT

STEPS = 5
SILENT = "states-nothing"  # a plug-in that neither takes nor ignores a policy


class StatesNothing:
    """A plug-in written before policies: a constructor without `robust`, no `ignores_robust`."""

    def __init__(self) -> None:
        self._ekf = estimators.create("ekf")

    def __getattr__(self, name):
        return getattr(self._ekf, name)


@pytest.fixture
def plugins(monkeypatch) -> None:
    eps = [EntryPoint("dead-reckoning", "test_runner:DeadReckoning", estimators.ENTRY_POINT_GROUP),
           EntryPoint(SILENT, "test_policy_runs:StatesNothing", estimators.ENTRY_POINT_GROUP)]
    monkeypatch.setattr(registry, "entry_points", lambda group: eps if group == estimators.ENTRY_POINT_GROUP else [])


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    return stream_cache(tmp_path_factory.mktemp("cache"), STEPS)


def run_metrics(argv: list[str], sim_file: Path, out: Path, capsys) -> tuple[int, dict, str]:
    code = main(["run", "--dataset", f"dlr:{sim_file}", "--out", str(out), "--progress", "never", "--no-rerun",
                 *argv])
    return code, json.loads((out / "metrics.json").read_text()), capsys.readouterr()


def test_run_builds_every_builtin_under_the_policy_and_each_row_says_so(plugins, sim_file, tmp_path, capsys):
    code, metrics, said = run_metrics(["--robust", "tukey:3", "--estimator", "ekf", "--estimator", "isam2",
                                       "--estimator", "dead-reckoning"], sim_file, tmp_path / "tukey", capsys)
    assert code == 0, said.err
    assert {n: m["robust"] for n, m in metrics.items()} == {"ekf": "tukey:3", "isam2": "tukey:3",
                                                             "dead-reckoning": "ignored"}
    assert "| ekf | ok | tukey:3 |" in said.out
    code, metrics, _ = run_metrics(["--estimator", "ekf"], sim_file, tmp_path / "default", capsys)
    assert code == 0 and metrics["ekf"]["robust"] == str(DEFAULT)
    _, plain, _ = run_metrics(["--estimator", "ekf", "--robust", "none"], sim_file, tmp_path / "none", capsys)
    _, cauchy, _ = run_metrics(["--estimator", "ekf", "--robust", "cauchy:0.5"], sim_file, tmp_path / "c", capsys)
    assert plain["ekf"]["robust"] == "none" and cauchy["ekf"]["robust"] == "cauchy:0.5"
    assert plain["ekf"]["rmse"] != cauchy["ekf"]["rmse"]  # it weighs every observation: another answer


def test_a_plugin_that_states_no_policy_fails_its_row_saying_what_to_add(plugins, sim_file, tmp_path, capsys):
    code, metrics, said = run_metrics(["--estimator", SILENT, "--estimator", "ekf"], sim_file, tmp_path, capsys)
    assert code == 1
    assert metrics[SILENT]["rmse"] is None and metrics[SILENT]["robust"] == "none stated"
    assert "neither takes the outlier policy as a keyword argument `robust`" in said.out
    assert "ignores_robust = True" in said.out and metrics["ekf"]["rmse"] is not None


def test_a_bad_policy_is_one_line_naming_the_option(sim_file, tmp_path, capsys):
    with pytest.raises(SystemExit) as done:
        main(["run", "--dataset", f"dlr:{sim_file}", "--robust", "welsch", "--out", str(tmp_path)])
    assert done.value.code == 2
    assert "argument --robust: outlier policy: unknown kind 'welsch'" in capsys.readouterr().err


def test_table2_under_another_policy_reads_none_of_the_first_ones_runs(cache, tmp_path, capsys):
    def table2(policy: str) -> tuple[dict, str]:
        code = main(["table2", "--steps", str(STEPS), "--seeds", "1", "--workers", "1", "--cache", str(cache),
                     "--estimator", "ekf", "--estimator", "batch", "--no-victoria", "--no-rerun",
                     "--robust", policy, "--out", str(tmp_path / policy)])
        assert code == 0
        return json.loads((tmp_path / policy / "table2.json").read_text()), capsys.readouterr().err

    first, _ = table2("cauchy")
    again, err = table2("cauchy")
    assert again["cached_runs"] == 2 and again["computed_runs"] == 0
    other, _ = table2("huber:2")
    assert other["cached_runs"] == 0 and other["computed_runs"] == 2
    assert [r["robust"] for r in other["simulated"]["rows"]] == ["huber:2", "huber:2"] and other["robust"] == "huber:2"
    assert "Outlier policy: `cauchy`" not in (tmp_path / "cauchy" / "table2.md").read_text()
    assert "Outlier policy: `cauchy:2.3849`" in (tmp_path / "cauchy" / "table2.md").read_text()


def test_sweep_compares_policies_cell_by_cell(cache, tmp_path, capsys):
    code = main(["sweep", "--lights", "1", "--steps", str(STEPS), "--seeds", "1", "--workers", "1", "--cache",
                 str(cache), "--estimator", "ekf", "--robust", "none", "tukey", "--out", str(tmp_path)])
    assert code == 0, capsys.readouterr().err
    cells = json.loads((tmp_path / "light_ablation.json").read_text())["cells"]
    assert [(c["robust"], c["use_filter"]) for c in cells] == [("none", True), ("none", False),
                                                               ("tukey:4.6851", True), ("tukey:4.6851", False)]
    table = (tmp_path / "light_ablation.md").read_text()
    assert "| none | 1 | on |" in table and "| tukey:4.6851 | 1 | off |" in table
