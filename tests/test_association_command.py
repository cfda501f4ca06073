"""`vslam-bench association` (issue 14's results/association.md) on a short stretch of the
building: the given ids and both associators per section, synthetic clutter at light 1, the
targets judged from the rows, and each number the same as `vslam-bench run` makes of that run."""

from __future__ import annotations

import json
import re

from bench.cli.main import main


def test_the_association_command_writes_every_section_and_judges_the_targets(tmp_path):
    cache = str(tmp_path / "cache")
    assert main(["association", "--estimator", "ekf", "--lights", "1", "--shares", "0.5", "--no-victoria",
                 "--steps", "30", "--out", str(tmp_path), "--cache", cache, "--workers", "1"]) == 0
    text = (tmp_path / "association.md").read_text()
    assert "## the building, light 1\n" in text and "## the building, light 1, +50% synthetic clutter" in text
    rows = re.findall(r"^\| ekf \| (given|nn|jcbb) \|(.*)$", text, re.M)
    assert [a for a, _ in rows] == ["given", "nn", "jcbb", "nn", "jcbb"]
    target = dict(re.findall(r"^\| ekf \| (precision|recall) \| >= [0-9.]+ \| ([0-9.]+) \| (?:yes|no) \|$", text, re.M))
    assert set(target) == {"precision", "recall"}
    assert main(["run", "--dataset", "dlr-sim", "--steps", "30", "--estimator", "ekf", "--association", "jcbb",
                 "--no-rerun", "--progress", "never", "--out", str(tmp_path / "run"), "--cache", cache]) == 0
    score = json.loads((tmp_path / "run" / "metrics.json").read_text())["ekf+jcbb"]["association"]
    assert float(target["precision"]) == float(f"{score['precision']:.4g}")  # the same run, the same score
    jcbb = [cells for a, cells in rows if a == "jcbb"]
    assert float(jcbb[0].split("|")[0]) == round(score["precision"], 4)


def test_the_association_command_again_reads_its_runs_from_the_run_cache(tmp_path, capsys):
    cache = tmp_path / "cache"
    args = ["association", "--estimator", "ekf", "--associator", "nn", "--lights", "1", "--shares", "--no-victoria",
            "--steps", "20", "--cache", str(cache), "--workers", "1"]
    assert main([*args, "--out", str(tmp_path / "first")]) == 0
    assert "read from the run cache" not in capsys.readouterr().err
    assert main([*args, "--out", str(tmp_path / "again")]) == 0
    # the given ids' run, then the one fed through nn: each pool says what it read
    assert capsys.readouterr().err.count("association: 1 of 1 runs read from the run cache") == 2
    first, again = ((tmp_path / d / "association.md").read_text() for d in ("first", "again"))
    assert "Runs: 2, 2 computed by this command." in first
    assert "Runs: 2, 0 computed by this command, 2 read from the run cache" in again

    def table(text: str) -> list[str]:
        return [line for line in text.splitlines() if line.startswith("| ekf |")]

    assert table(first) == table(again) and len(table(first)) == 2  # the same numbers, timings included
    assert main([*args, "--out", str(tmp_path / "forced"), "--recompute"]) == 0
    assert "Runs: 2, 2 computed by this command." in (tmp_path / "forced" / "association.md").read_text()


def test_the_targets_judge_the_building_at_light_1_and_victoria_parks_one_to_one_map():
    from bench.core.adjustment import Restatement
    from bench.experiments.association import PARK, AssociationResult, AssociationRow, building_title
    from bench.reports.association import markdown

    score = {"precision": 0.996, "recall": 0.98, "landmarks": 100, "from_clutter": 2, "duplicated": 1,
             "median_ms": 2.0, "one_to_one": 0.5}
    rows = (AssociationRow(building_title(1.0), "ekf", "jcbb", None, score, 0.033, 0.02, 0.032),
            AssociationRow(PARK, "ekf", "jcbb", None, {**score, "one_to_one": 0.94}, 3.0, 2.0, 1.0),
            AssociationRow(PARK, "isam2", "jcbb", None, {**score, "one_to_one": 0.99}, 3.0, 2.0, 1.0),
            AssociationRow(PARK, "ekf", "nn", None, {**score, "one_to_one": 0.99}, 3.0, 2.0, 1.0))
    restated = Restatement(16.87, 5, ((189, 34, 0.207, 1.39),), 0.14)
    result = AssociationResult(rows, (building_title(1.0), PARK), None, {}, restated={PARK: restated})
    found = {(e, name): (value, met) for e, name, value, met in result.targets()}
    assert found[("ekf", "one to one (Victoria Park)")] == (0.94, False)  # the EKF through JCBB only
    assert len(found) == 6 and found[("ekf", "precision")] == (0.996, True)
    assert found[("ekf", "RMSE ratio")][1] and found[("ekf", "duplicated share")] == (1 / 98, True)
    text = markdown(result, "c")
    assert "| ekf | one to one (Victoria Park) | >= 0.95 | 0.94 | no |" in text
    park = text[text.index(f"## {PARK}"):]
    assert "odometry covariance x 16.87 (its variance factor" in park and "189 is 34 (0.21 m apart" in park
    assert "odometry covariance" not in text[:text.index(f"## {PARK}")]  # the building is not restated
