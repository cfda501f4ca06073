"""A plug-in installed from another folder runs through `vslam-bench run` with no change to our
code: listed (saying how to run it), a row of the table when named, and no row by default."""

from __future__ import annotations

import json
from pathlib import Path

from plugin_support import PLUGIN_NAME, run_with_plugin

from bench.cli.options import PLUGINS_WHEN
from estimators import registry


def test_installed_plugin_runs_through_the_command_line(plugin_site: Path, shared_data: Path, tmp_path: Path):
    listed = run_with_plugin(plugin_site, "-m", "bench", "list")
    assert listed.returncode == 0, listed.stderr
    assert f"{PLUGIN_NAME}  (plug-in)" in listed.stdout and PLUGINS_WHEN in listed.stdout

    out = tmp_path / "run"
    excerpt = shared_data / "dlr" / "real_excerpt.txt"
    default = run_with_plugin(plugin_site, "-m", "bench", "run", "--dataset", f"dlr:{excerpt}", "--out",
                              str(tmp_path / "default"), "--progress", "never", "--no-rerun")
    assert default.returncode == 0, default.stderr
    assert list(json.loads((tmp_path / "default" / "metrics.json").read_text())) == registry.defaults()

    done = run_with_plugin(
        plugin_site, "-m", "bench", "run", "--dataset", f"dlr:{excerpt}",
        "--estimator", PLUGIN_NAME, "--estimator", "ekf", "--out", str(out), "--progress", "never",
    )
    assert done.returncode == 0, done.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) == {PLUGIN_NAME, "ekf"}
    assert metrics[PLUGIN_NAME]["rmse"] is not None and metrics[PLUGIN_NAME]["rmse"] >= 0
    assert (out / f"{PLUGIN_NAME}.tum").is_file()
    assert PLUGIN_NAME in (out / "table.md").read_text()
