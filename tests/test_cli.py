"""The command line on small data: `list`, `run` on a generated DLR file with truth and on the
real excerpt, the files it writes, and the exit codes for failures and bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from importlib.metadata import EntryPoint
from pathlib import Path

import numpy as np
import pytest
from evo.core import metrics as evo_metrics
from evo.tools import file_interface

import estimators
import estimators.registry
from bench.cli.main import main
from bench.data import DATASETS
from bench.data.dlr import read_dlr
from bench.core.alignment import align
from bench.core.metrics import position_rmse
from bench.reports.run import JSON_FIELDS
from bench.data.tum import read_tum

PLUGINS = {"dead-reckoning": "DeadReckoning", "fails-at-3": "FailsAtStep3"}


@pytest.fixture
def plugins(monkeypatch) -> list[str]:
    """Two test estimators installed as entry-point plug-ins, as a third party would."""
    eps = [EntryPoint(n, f"test_runner:{attr}", estimators.ENTRY_POINT_GROUP) for n, attr in PLUGINS.items()]
    monkeypatch.setattr(estimators.registry, "entry_points", lambda group: eps if group == estimators.ENTRY_POINT_GROUP else [])
    return list(PLUGINS)


def run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_list_shows_estimators_plugins_and_datasets(plugins, capsys) -> None:
    code, out, _ = run(["list"], capsys)
    assert code == 0
    for name in estimators.available():
        assert f"  {name}" in out
    assert "dead-reckoning  (plug-in)" in out and "fails-at-3  (plug-in)" in out
    assert all(spec in out for spec in DATASETS)


def test_run_writes_every_output(plugins, sim_file: Path, tmp_path: Path, capsys) -> None:
    out_dir = tmp_path / "out"
    argv = ["run", "--dataset", f"dlr:{sim_file}", "--estimator", "dead-reckoning", "--out", str(out_dir)]
    code, out, err = run(argv, capsys)
    assert code == 0, err
    dataset = read_dlr(sim_file)
    metrics = json.loads((out_dir / "metrics.json").read_text())
    assert list(metrics) == ["dead-reckoning"]
    assert tuple(metrics["dead-reckoning"]) == (*JSON_FIELDS, "robust", "alignment", "rpe")
    assert metrics["dead-reckoning"]["alignment"] == "none" and metrics["dead-reckoning"]["rpe"] == []
    assert metrics["dead-reckoning"]["robust"] == "ignored"  # it declares it has no use for a policy
    _, reference = read_tum(out_dir / "reference.tum")
    np.testing.assert_allclose(reference[:, :2], dataset.truth[:, :2], rtol=0, atol=0)
    _, estimate = read_tum(out_dir / "dead-reckoning.tum")
    assert metrics["dead-reckoning"]["rmse"] == pytest.approx(position_rmse(estimate, reference), rel=1e-12)
    # ... and the same number as `evo_ape tum reference.tum dead-reckoning.tum` (no alignment).
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data(tuple(file_interface.read_tum_trajectory_file(str(out_dir / f)) for f in
                           ("reference.tum", "dead-reckoning.tum")))
    assert metrics["dead-reckoning"]["rmse"] == pytest.approx(ape.get_statistic(evo_metrics.StatisticsType.rmse), rel=1e-9)
    table = (out_dir / "table.md").read_text()
    assert table == out  # printed as written
    assert f"`{dataset.stream_hash()}`" in table and "reference: ground truth" in table
    assert f"command: `vslam-bench run --dataset dlr:{sim_file}" in table
    assert "| dead-reckoning | ok | ignored |" in table
    csv_lines = (out_dir / "table.csv").read_text().splitlines()
    assert csv_lines[0].startswith("name,status,robust,rmse,") and csv_lines[1].startswith("dead-reckoning,ok,ignored,")
    import rerun.chunk as rc

    paths = {p.lstrip("/") for p in rc.RrdReader(out_dir / "run.rrd").store().schema().entity_paths()}
    for entity in ("world/truth", "world/landmarks", "world/dead-reckoning/path", "world/dead-reckoning/pose"):
        assert any(p == entity or p.startswith(entity + "/") for p in paths), entity


def test_run_measures_the_rpe_and_the_alignment_asked_for(plugins, sim_file: Path, tmp_path: Path, capsys) -> None:
    out_dir = tmp_path / "out"
    argv = ["run", "--dataset", f"dlr:{sim_file}", "--estimator", "dead-reckoning", "--estimator", "fails-at-3",
            "--out", str(out_dir), "--no-rerun", "--align", "se2", "--rpe", "1,2.5,1000"]
    code, out, err = run(argv, capsys)
    assert code == 1, err  # fails-at-3
    _, reference = read_tum(out_dir / "reference.tum")
    _, estimate = read_tum(out_dir / "dead-reckoning.tum")
    metrics = json.loads((out_dir / "metrics.json").read_text())
    row = metrics["dead-reckoning"]
    assert row["alignment"] == "se2"
    assert row["rmse"] == pytest.approx(position_rmse(align(estimate, reference, "se2").poses, reference), rel=1e-9)
    assert row["rmse"] < position_rmse(estimate, reference)
    assert [e["distance"] for e in row["rpe"]] == [1.0, 2.5, 1000.0]
    for e in row["rpe"][:2]:  # ... and evo_rpe's on the files written
        assert e["pairs"] > 0
        for relation, key in ((evo_metrics.PoseRelation.translation_part, "translation"),
                              (evo_metrics.PoseRelation.rotation_angle_deg, "rotation")):
            rpe = evo_metrics.RPE(relation, delta=e["distance"], delta_unit=evo_metrics.Unit.meters,
                                  pairs_from_reference=True)
            rpe.process_data(tuple(file_interface.read_tum_trajectory_file(str(out_dir / f)) for f in
                                   ("reference.tum", "dead-reckoning.tum")))
            assert e[key] == pytest.approx(rpe.get_statistic(evo_metrics.StatisticsType.rmse), rel=1e-6)
    assert row["rpe"][2] == {"distance": 1000.0, "translation": None, "rotation": None, "pairs": 0}
    assert [e["translation"] for e in metrics["fails-at-3"]["rpe"]] == [None, None, None]
    table = (out_dir / "table.md").read_text()
    assert "alignment of the absolute errors (RMSE, max |e_x|, |e_y|, landmark RMSE): se2" in table
    assert "| RPE 1 m: trans. m | RPE 1 m: rot. deg | RPE 2.5 m: trans. m |" in table
    header = (out_dir / "table.csv").read_text().splitlines()[0].split(",")
    assert "rpe_2.5m_rotation_deg" in header and header[-1] == "alignment"


@pytest.mark.parametrize("value", ["1,-5", "0", "x", "1,,2", "nan", "inf"])
def test_a_bad_rpe_distance_is_one_line_and_exit_2(value: str, capsys) -> None:
    with pytest.raises(SystemExit) as exited:
        main(["run", "--rpe", value])
    err = capsys.readouterr().err
    assert exited.value.code == 2 and "argument --rpe:" in err and "Traceback" not in err


def test_a_failing_estimator_gets_a_row_and_exit_1(plugins, sim_file: Path, tmp_path: Path, capsys) -> None:
    argv = ["run", "--dataset", f"dlr:{sim_file}", "--estimator", "fails-at-3", "--estimator", "dead-reckoning",
            "--out", str(tmp_path / "o")]
    code, out, err = run(argv, capsys)
    assert code == 1
    assert "| fails-at-3 | failed: step 3: RuntimeError: boom | ignored |" in out
    assert "fails-at-3 failed: step 3" in err
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert metrics["fails-at-3"] == {**dict.fromkeys(JSON_FIELDS), "robust": "ignored", "alignment": "none", "rpe": []}
    assert metrics["dead-reckoning"]["rmse"] > 0
    assert not (tmp_path / "o" / "fails-at-3.tum").exists()


def test_run_with_plugins_runs_every_plugin_into_results_runs(plugins, sim_file: Path, tmp_path: Path, monkeypatch,
                                                              capsys) -> None:
    monkeypatch.setattr(estimators.registry, "BUILTINS", {})  # keep to the two small plug-ins
    monkeypatch.chdir(tmp_path)
    code, _, _ = run(["run", "--dataset", f"dlr:{sim_file}", "--plugins"], capsys)
    assert code == 1  # fails-at-3 is among them
    metrics = json.loads((tmp_path / "results" / "runs" / "sim" / "metrics.json").read_text())
    assert set(metrics) == set(PLUGINS)


def test_real_excerpt_runs_with_the_ekf(shared_data: Path, tmp_path: Path, capsys) -> None:
    excerpt = shared_data / "dlr" / "real_excerpt.txt"
    code, out, err = run(["run", "--dataset", f"dlr:{excerpt}", "--estimator", "ekf", "--out", str(tmp_path)], capsys)
    assert code == 0, err
    assert "| ekf | ok |" in out
    assert read_tum(tmp_path / "ekf.tum")[1].shape == (4, 3)


BAD = {
    "truncated": "STEP im 0.1 0.2\n",
    "non-finite": "STEP im 0.1 0.2 inf 1e-4 0 1e-4 0 0 1e-4\n",
    "not PSD": "STEP im 0.1 0.2 0.0 1e-4 0 -1e-4 0 0 1e-4\n",
    "unknown tag": "STEP im 0.1 0.2 0.0 1e-4 0 1e-4 0 0 1e-4\nCIRCLE 1 2\n",
    "empty": "",
}


@pytest.mark.parametrize("case", BAD)
def test_bad_input_exits_2_naming_file_and_line(tmp_path: Path, capsys, case: str) -> None:
    path = tmp_path / "bad.txt"
    path.write_text(BAD[case])
    code, out, err = run(["run", "--dataset", f"dlr:{path}", "--estimator", "ekf", "--out", str(tmp_path / "o")], capsys)
    assert code == 2
    assert err.startswith(f"vslam-bench: error: {path}:") and "Traceback" not in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "argv, pattern",
    [
        (["run", "--dataset", "dlr:/no/such/file.txt"], "/no/such/file.txt: no such file"),
        (["run", "--dataset", "kitti"], "unknown data set 'kitti'"),
        (["run", "--estimator", "nope"], "unknown estimator 'nope'"),
    ],
)
def test_bad_options_exit_2(capsys, argv: list[str], pattern: str) -> None:
    code, _, err = run(argv, capsys)
    assert code == 2 and pattern in err and "Traceback" not in err


def test_python_dash_m_bench_is_the_command() -> None:
    proc = subprocess.run([sys.executable, "-m", "bench", "list"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "data sets:" in proc.stdout
