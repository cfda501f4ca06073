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
