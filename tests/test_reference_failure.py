"""A failed reference is a failure (issue 11): on a data set without ground truth the metrics are
measured against the batch optimum; when that run fails (here the real BatchSLAM allowed one
Levenberg-Marquardt iteration, which raises its ConvergenceError, as 20,000 odometry-only steps
make it), the table says so and why on one line, every metric is n/a, and the command exits 1."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import bench.experiments.table2
from bench.cli.main import main
from bench.core.runner import REFERENCE_ESTIMATOR
from bench.data.dlr import truth_path, write_dlr
from bench.frontend.scenario import Scenario
from estimators import registry
from estimators.batch import BatchSLAM
from test_runner import simulated

STEPS = 5
CONVERGENCE = "the batch optimum failed (trajectory(): ConvergenceError: BatchSLAM: Levenberg-Marquardt did not converge"


def one_iteration(robust=None) -> BatchSLAM:
    """The batch optimum that cannot converge: LM stops after one iteration."""
    return BatchSLAM(max_iterations=1, robust=robust)


@pytest.fixture
def failing_reference(monkeypatch) -> None:
    monkeypatch.setitem(registry.BUILTINS, REFERENCE_ESTIMATOR, f"{__name__}:one_iteration")


@pytest.fixture(scope="module")
def no_truth(tmp_path_factory) -> Path:
    """A 40-step DLR file without ground truth."""
    path = tmp_path_factory.mktemp("no-truth") / "sim.txt"
    write_dlr(simulated(n_steps=40, truth=False), path)
    assert not truth_path(path).exists()
    return path


def run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("asked", [["ekf"], ["ekf", REFERENCE_ESTIMATOR]], ids=["run on its own", "among the rows"])
def test_run_says_the_reference_failed_and_exits_1(asked, failing_reference, no_truth, tmp_path, capsys):
    argv = ["run", "--dataset", f"dlr:{no_truth}", "--out", str(tmp_path), "--progress", "never", "--no-rerun"]
    code, table, err = run(argv + [a for name in asked for a in ("--estimator", name)], capsys)
    assert code == 1, err
    (line,) = [line for line in table.splitlines() if line.startswith("- reference:")]
    assert line.startswith(f"- reference: FAILED: {CONVERGENCE}") and line.endswith(", so every metric is n/a")
    assert f"| ekf | no metrics: {CONVERGENCE}" in table and "| ekf | ok |" not in table
    assert f"vslam-bench: the reference of sim failed: {CONVERGENCE}" in err
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert list(metrics) == asked
    assert metrics["ekf"]["rmse"] is None and metrics["ekf"]["seconds"] > 0
    assert (tmp_path / "ekf.tum").is_file() and not (tmp_path / "reference.tum").exists()
    csv_rows = (tmp_path / "table.csv").read_text().splitlines()[1:]
    assert all(CONVERGENCE in row for row in csv_rows)  # every row carries the reason


def test_run_with_a_working_reference_exits_0(no_truth, tmp_path, capsys):
    code, table, err = run(["run", "--dataset", f"dlr:{no_truth}", "--estimator", "ekf", "--out", str(tmp_path),
                            "--progress", "never", "--no-rerun"], capsys)
    assert code == 0, err
    assert "- reference: batch optimum" in table


def test_table2_says_the_reference_failed_and_exits_1(failing_reference, no_truth, tmp_path, monkeypatch, capsys):
    spec = f"dlr:{no_truth}"  # a small data set without truth, as the only real one
    monkeypatch.setattr(bench.experiments.table2, "REAL", {spec: "a small file without truth"})
    cache = tmp_path / "cache"
    Scenario(max_steps=STEPS, cache_dir=cache / "streams").stream(quiet=True)
    code, table, err = run(["table2", "--steps", str(STEPS), "--seeds", "1", "--estimator", "ekf", "--no-rerun",
                            "--workers", "1", "--cache", str(cache), "--out", str(tmp_path / "out")], capsys)
    assert code == 1, err
    assert f"Reference: FAILED: {CONVERGENCE}" in table
    assert f"vslam-bench: the reference of sim failed: {CONVERGENCE}" in err
    sections = json.loads((tmp_path / "out" / "table2.json").read_text())
    (ekf,) = sections["real"][spec]["rows"]
    assert ekf["rmse_mean"] is None and ekf["failures"][0].startswith(f"seed 0: no metrics, {CONVERGENCE}")
    (ekf,) = sections["simulated"]["rows"]  # against ground truth: untouched
    assert ekf["rmse_mean"] > 0
