"""The three benchmark commands (`perf`, `perf-table2`, `perf-recording`): their options in
--help, and small real runs: perf's experiment on a tiny generated data set (the fresh child
processes included) written by its report, a scaling section that fails without losing the
table, and perf-table2 and perf-recording end to end into a temporary folder."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench.cli.main import main
from bench.core.errors import ConfigError
from bench.data.dlr import write_dlr
from bench.experiments.perf import BUILDING_FILTERS, PerfResult, estimators_to_time, run_building, run_perf
from bench.experiments.perf_scaling import ScalingResult, run_scaling
from bench.reports.perf import write_perf
from test_runner import simulated


@pytest.mark.parametrize("command, options", [
    ("perf", ("--repeats", "--out", "--timeout", "--estimators", "--scaling-only")),
    ("perf-table2", ("--out", "TABLE2_OPTION")),
    ("perf-recording", ("--steps", "--repeats", "--out")),
])
def test_help_lists_the_options(command: str, options: tuple[str, ...], capsys) -> None:
    with pytest.raises(SystemExit) as done:
        main([command, "--help"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    assert f"usage: vslam-bench {command}" in out
    for option in options:
        assert option in out, option
    assert "rest" not in out.split()


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> str:
    """A 40-step generated DLR file as a data set spec."""
    path = tmp_path_factory.mktemp("tiny") / "sim.txt"
    write_dlr(simulated(n_steps=40), path)
    return f"dlr:{path}"


def small_scaling(spec: str) -> ScalingResult:
    return run_scaling(sizes=(5, 10, 20), naive_sizes=(5, 10), dataset=spec, repeats=1)


@pytest.fixture(scope="module")
def perf_result(tiny: str) -> PerfResult:
    return run_perf(["ekf"], 1, 120.0, lambda: small_scaling(tiny), dataset=tiny,
                    building=lambda: run_building(1, 120.0, spec=tiny))  # the tiny data as the building


def test_perf_runs_each_estimator_in_a_fresh_process(perf_result: PerfResult) -> None:
    (ekf,) = perf_result.estimators
    assert ekf.name == "ekf" and len(ekf.runs) == 1
    run = ekf.runs[0]
    assert run.ok, run.error
    assert run.seconds > 0 and run.peak_mib > 0
    assert run.stream_hash == perf_result.data.stream_hash
    assert perf_result.data.steps == 40 and perf_result.failures == []
    assert [t.label for t in perf_result.factors.timings] == ["DeltaFactor (C++)", "CustomFactor (Python)"]
    assert perf_result.scaling is not None and perf_result.scaling_error is None
    assert set(perf_result.scaling.full_runs) == {"ekf", "ckf", "srckf"}


def test_perf_times_the_kalman_filters_on_the_building(perf_result: PerfResult) -> None:
    building = perf_result.building
    assert building is not None and perf_result.building_error is None
    assert [e.name for e in building.estimators] == list(BUILDING_FILTERS) == ["ekf", "ekf-fej", "ckf", "srckf"]
    for e in building.estimators:
        assert len(e.runs) == 1 and e.runs[0].ok and e.runs[0].seconds > 0, (e.name, e.runs)
        assert e.runs[0].stream_hash == building.data.stream_hash
    assert building.data.steps == 40
    assert 0.0 <= building.srckf_from_ckf < 1e-6


def test_perf_report_writes_the_table_sections_and_plot(perf_result: PerfResult, tmp_path: Path) -> None:
    command = "vslam-bench perf --estimators ekf --repeats 1"
    written = write_perf(perf_result, tmp_path / "perf.md", command)
    assert written == [tmp_path / "perf.md", tmp_path / "figures" / "perf_scaling.png"]
    assert (tmp_path / "figures" / "perf_scaling.png").stat().st_size > 0
    text = (tmp_path / "perf.md").read_text()
    assert f"Command: `{command}`" in text and "python -m" not in text
    assert f"stream hash {perf_result.data.stream_hash}" in text
    ekf_row = next(line for line in text.splitlines() if line.startswith("| ekf | "))
    assert "| <= 2 s |" in ekf_row and ekf_row.endswith("| ok |")
    building = text[text.index("## Kalman filters on the building"):text.index("## How the exact factor")]
    srckf_row = next(line for line in building.splitlines() if line.startswith("| srckf | "))
    assert srckf_row.endswith("| ok |") and len(srckf_row.split(" | ")) == 5
    assert "- srckf / ekf = " in building and "(target <= 3: " in building
    assert "(target <= 1e-06 m: met;" in building
    for heading in ("## How the exact factor is made fast", "## Cubature filters",
                    "### Full sim run (40 steps", "### Predicted moments"):
        assert heading in text, heading
    assert "![scaling](figures/perf_scaling.png)" in text
    assert "`vslam-bench perf --scaling-only` (also appended by `vslam-bench perf`)" in text


def test_a_failing_scaling_section_keeps_the_table(tiny: str, tmp_path: Path) -> None:
    def boom() -> ScalingResult:
        raise RuntimeError("boom")

    result = run_perf([], 1, 60.0, boom, dataset=tiny)
    assert result.scaling is None and result.scaling_error == "RuntimeError: boom"
    written = write_perf(result, tmp_path / "perf.md", "vslam-bench perf")
    assert written == [tmp_path / "perf.md"]
    text = (tmp_path / "perf.md").read_text()
    assert "| estimator | seconds (median) |" in text and "## How the exact factor is made fast" in text
    assert "(bench.experiments.perf_scaling.run_scaling failed: RuntimeError: boom)" in text


def test_perf_estimators_are_checked() -> None:
    assert estimators_to_time(["ekf"]) == ["ekf"]
    with pytest.raises(ConfigError, match="not a built-in"):
        estimators_to_time(["ekff"])


def test_perf_of_an_unknown_estimator_exits_2(capsys) -> None:
    assert main(["perf", "--estimators", "nope", "--out", "/nonexistent/perf.md"]) == 2
    assert "'nope' is not a built-in estimator" in capsys.readouterr().err


def test_perf_recording_writes_its_table(tmp_path: Path, capsys) -> None:
    out = tmp_path / "recording_size.md"
    code = main(["perf-recording", "--steps", "50", "--repeats", "1", "--out", str(out)])
    assert code == 0
    text = out.read_text()
    assert capsys.readouterr().out == text
    assert "Command: `vslam-bench perf-recording --steps 50 --repeats 1 --out " in text
    assert "Data: synthetic, 50 steps, 5 estimators," in text
    row = text.splitlines()[-1]
    assert row.startswith("| 1 | ") and "< 100 MB: met" in row


def test_perf_table2_times_three_runs(tmp_path: Path, capsys) -> None:
    out = tmp_path / "perf_table2.md"
    table2 = ["--seeds", "1", "--steps", "10", "--no-victoria", "--no-rerun", "--estimator", "ekf"]
    code = main(["perf-table2", "--out", str(out), "--", *table2])
    assert code == 0, capsys.readouterr().err
    text = out.read_text()
    assert f"runs `vslam-bench table2 {' '.join(table2)}` three times" in text
    assert "Command: `vslam-bench perf-table2 --out" in text
    rows = [line for line in text.splitlines() if line.startswith("| cold") or line.startswith("| warm")]
    assert [r.split(" | ")[0] for r in rows] == ["| cold", "| warm", "| warm, --recompute"]
    assert all(r.endswith("| 0 |") for r in rows)
