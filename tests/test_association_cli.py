"""`vslam-bench run --association` (issue 14): the estimators fed through the association stage
on a DLR file whose ids are its truth, each row named ESTIMATOR+ASSOCIATOR, its score in the
table and in metrics.json, its map measured against the truth; an unknown associator is a
one-line error."""

from __future__ import annotations

import json

import pytest
from test_runner import simulated

from bench.cli.main import main
from bench.data.dlr import write_dlr


@pytest.fixture(scope="module")
def dlr_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("dlr") / "loop.txt"
    write_dlr(simulated(seed=2, n_steps=80), path)
    return path


def run(dlr_file, out, *options):
    return main(["run", "--dataset", f"dlr:{dlr_file}", "--estimator", "ekf", "--estimator", "isam2", "--no-rerun",
                 "--progress", "never", "--out", str(out), *options])


def test_a_dlr_file_through_jcbb_is_scored_against_its_ids(dlr_file, tmp_path, capsys):
    assert run(dlr_file, tmp_path / "given") == 0
    given = json.loads((tmp_path / "given" / "metrics.json").read_text())
    assert run(dlr_file, tmp_path / "jcbb", "--association", "jcbb") == 0
    table = capsys.readouterr().out
    metrics = json.loads((tmp_path / "jcbb" / "metrics.json").read_text())
    assert set(metrics) == {"ekf+jcbb", "isam2+jcbb"} and all("association" not in m for m in given.values())
    for name in ("ekf", "isam2"):
        score = metrics[f"{name}+jcbb"]["association"]
        assert score["precision"] == 1.0 and score["recall"] == 1.0 and score["duplicated"] == 0
        assert metrics[f"{name}+jcbb"]["rmse"] <= 1.1 * given[name]["rmse"] + 0.01
        assert metrics[f"{name}+jcbb"]["landmark_rmse"] <= 1.1 * given[name]["landmark_rmse"] + 0.02
        assert f"| {name}+jcbb | 1.0000 | 1.0000 |" in table
        assert metrics[f"{name}+jcbb"]["robust"] == given[name]["robust"] != "as built"  # the inner one's policy
    assert "Association (each run fed through the association stage" in table


def test_an_unknown_associator_is_a_one_line_error(dlr_file, tmp_path, capsys):
    with pytest.raises(SystemExit) as exited:
        run(dlr_file, tmp_path, "--association", "hungarian")
    err = capsys.readouterr().err
    assert exited.value.code == 2
    assert "unknown associator 'hungarian'; known: given, nn, jcbb" in err and "Traceback" not in err


def test_the_building_runs_through_jcbb_on_every_detection_and_on_the_given_ids_without_clutter(tmp_path, capsys):
    common = ["run", "--dataset", "dlr-sim", "--steps", "25", "--estimator", "ekf", "--no-rerun", "--progress", "never",
              "--cache", str(tmp_path / "cache")]
    assert main([*common, "--out", str(tmp_path / "given")]) == 0
    assert main([*common, "--out", str(tmp_path / "jcbb"), "--association", "jcbb", "--light", "2"]) == 0
    given = json.loads((tmp_path / "given" / "metrics.json").read_text())
    through = json.loads((tmp_path / "jcbb" / "metrics.json").read_text())
    assert set(given) == {"ekf"} and set(through) == {"ekf+jcbb"}
    score = through["ekf+jcbb"]["association"]
    assert score["paired"] > 0 and score["precision"] > 0.5 and score["frames"] == 26
    assert len(list((tmp_path / "cache" / "streams").glob("*.npz"))) == 2  # two lights, two streams
    err = capsys.readouterr().err.splitlines()
    said = [line for line in err if line.startswith("observation stream")]
    assert len(said) == 2 and all("26 frames" in line for line in said)
    (scored,) = [line for line in err if line.startswith("the front-end's circle score (>= 0.9, the unrefined "
                                                         "detections beyond 7 m aside) set aside ")]  # only through jcbb
    assert scored.endswith("of the clutter's before the association stage")


def test_the_recording_of_a_run_through_jcbb_draws_its_pairs(dlr_file, tmp_path):
    import rerun.chunk as rc

    assert main(["run", "--dataset", f"dlr:{dlr_file}", "--estimator", "ekf", "--progress", "never", "--out",
                 str(tmp_path), "--association", "jcbb"]) == 0
    score = json.loads((tmp_path / "metrics.json").read_text())["ekf+jcbb"]["association"]
    strips = sum(len(c.to_record_batch().to_pydict()["LineStrips3D:strips"][k])
                 for c in rc.RrdReader(tmp_path / "run.rrd").stream()
                 if c.entity_path.lstrip("/") == "world/ekf\\+jcbb/associations" and not c.is_static
                 for k in range(c.num_rows))
    assert strips == score["paired"] > 0


def test_synthetic_clutter_goes_through_the_stage_and_needs_an_associator(dlr_file, tmp_path, capsys):
    assert run(dlr_file, tmp_path / "clean", "--association", "jcbb") == 0
    assert run(dlr_file, tmp_path / "junk", "--association", "jcbb", "--clutter", "0.5") == 0
    table = capsys.readouterr().out
    clean = json.loads((tmp_path / "clean" / "metrics.json").read_text())["ekf+jcbb"]["association"]
    junk = json.loads((tmp_path / "junk" / "metrics.json").read_text())["ekf+jcbb"]["association"]
    assert "+50% clutter" in table and junk["paired"] >= clean["paired"] and junk["precision"] <= clean["precision"]
    assert run(dlr_file, tmp_path, "--clutter", "0.5") != 0
    err = capsys.readouterr().err
    assert "--clutter needs --association" in err and "Traceback" not in err
