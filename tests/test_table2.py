"""The main job on a short stretch of the route: one stream shared by every estimator and seed,
Monte Carlo rows, a failing estimator's row, the files, figures and Rerun recording, the sweep."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import bench.experiments.table2
from bench.cli.main import main
from bench.data import load
from bench.core.runner import run_estimators
from bench.frontend.scenario import Scenario
from bench.experiments.table2 import REAL, run_table2
from estimators.models import compose
from estimators.robust import DEFAULT

STEPS = 40


class Spy:
    """Dead reckoning that keeps every message it was given."""

    def __init__(self):
        self.seen = []
        self.reset(np.zeros(3), np.eye(3))

    def reset(self, pose, cov):
        self._poses = [np.array(pose, float)]
        self._cov = np.array(cov, float)
        self._landmarks = {}

    def predict(self, odometry):
        self.seen.append(("odometry", odometry.delta.tobytes()))
        self._poses.append(compose(self._poses[-1], odometry.delta))

    def update(self, observations):
        for o in observations:
            self.seen.append((o.landmark, o.xy.tobytes(), o.cov.tobytes()))
            self._landmarks.setdefault(o.landmark, (o.xy.copy(), o.cov.copy()))

    def pose(self):
        return self._poses[-1].copy(), self._cov.copy()

    def landmarks(self):
        return dict(self._landmarks)

    def trajectory(self):
        return np.array(self._poses)


class Broken(Spy):
    def update(self, observations):
        if len(self._poses) > 10:
            raise RuntimeError("deliberate failure")


@pytest.fixture(scope="module")
def scenario(tmp_path_factory) -> Scenario:
    return Scenario(max_steps=STEPS, cache_dir=tmp_path_factory.mktemp("streams"))


def test_every_estimator_sees_the_same_stream(scenario):
    stream = scenario.stream(quiet=True)
    again = scenario.stream(quiet=True)
    assert again.cached and again.config_hash == stream.config_hash
    spies = {}

    def factory(key):
        def make():
            spies[key] = Spy()
            return spies[key]
        return make

    data = scenario.dataset(0, stream)
    bench = run_estimators(data, [("spy-a", factory("a")), ("spy-b", factory("b"))], progress=False)
    assert all(r.ok for r in bench.results)
    assert spies["a"].seen == spies["b"].seen
    n_obs = data.n_observations  # the initial ones included
    assert n_obs > 3 * STEPS  # the camera really saw circles
    assert sum(1 for item in spies["a"].seen if item[0] != "odometry") == n_obs
    # another seed: the same observations, other odometry, so another stream hash
    other = scenario.dataset(1, stream)
    assert other.stream_hash() != data.stream_hash()
    assert [s.observations for s in other.steps] == [s.observations for s in data.steps]


def test_table2_rows_over_seeds_with_a_failed_estimator(scenario):
    result = run_table2(["ekf", ("broken", Broken)], seeds=2, scenario=scenario, real=False, workers=1)
    table = result.table
    assert result.real == {} and table.real == {} and [seed for seed, _ in result.seeds] == [0, 1]
    assert result.failures == [("broken", "; ".join(table.simulated.rows[1].failures))]
    assert len(set(table.simulated.stream_hashes)) == 2
    rows = {r.name: r for r in table.simulated.rows}
    ekf = rows["ekf"]
    assert ekf.ok and ekf.runs == 2 and ekf.paper_rmse == 0.13
    assert 0 < ekf.rmse_mean < 0.5 and ekf.rmse_std >= 0
    assert len(ekf.rmse_per_seed) == 2 and np.mean(ekf.rmse_per_seed) == pytest.approx(ekf.rmse_mean)
    assert ekf.rmse_per_seed[0] != ekf.rmse_per_seed[1]  # the seeds' odometry differs
    low, high = ekf.nees_bounds
    assert low < 3 < high and ekf.nees > 0
    broken = rows["broken"]
    assert not broken.ok and broken.runs == 0 and len(broken.failures) == 2
    assert all("deliberate failure" in f and "step 10:" in f for f in broken.failures), broken.failures


def test_table2_command_writes_the_table_figures_and_recording(scenario, tmp_path: Path, capsys):
    out = tmp_path / "results"
    code = main(["table2", "--steps", str(STEPS), "--seeds", "2", "--estimator", "ekf", "--estimator", "ckf",
                 "--no-victoria", "--workers", "2", "--out", str(out), "--cache", str(scenario.cache_dir)])
    assert code == 0
    printed = capsys.readouterr().out
    data = json.loads((out / "table2.json").read_text())
    assert [r["name"] for r in data["simulated"]["rows"]] == ["ekf", "ckf"]
    assert data["observation_stream"] in printed
    assert f"| ekf | {DEFAULT} | 2 |" in (out / "table2.md").read_text()
    assert (out / "table2.csv").read_text().count("\n") == 3
    for name in ("fig4_map", "fig5_x", "fig6_y", "fig7_sqerr_x", "fig8_sqerr_y"):
        assert (out / "figures" / f"{name}.png").stat().st_size > 10_000
    assert (out / "runs" / "table2-seed0" / "ekf.tum").is_file()
    import rerun.chunk as rc  # the recording's layout is checked in depth in test_recording

    rrd = out / "table2.rrd"
    paths = {p.lstrip("/") for p in rc.RrdReader(rrd).store().schema().entity_paths()}
    for entity in ("world/truth", "world/ekf/pose", "world/ckf/path", "camera/raw", "camera/mask",
                   "camera/filtered", "plan/grid", "plan/path"):
        assert any(p == entity or p.startswith(entity + "/") for p in paths), entity


def test_every_estimator_runs_on_each_real_data_set_against_its_batch_optimum(scenario, tmp_path: Path,
                                                                            monkeypatch, capsys):
    """GTSAM's two g2o graphs as table2 runs them (Victoria Park, 6968 steps, is left to the
    main job): a section each, every built-in estimator's row, in the md, json and csv."""
    graphs = {spec: REAL[spec] for spec in ("city-trees-1k", "victoria-park-1k")}
    monkeypatch.setattr(bench.experiments.table2, "REAL", graphs)
    out = tmp_path / "results"
    code = main(["table2", "--steps", str(STEPS), "--seeds", "1", "--no-rerun", "--workers", "1", "--out", str(out),
                 "--cache", str(scenario.cache_dir)])
    assert code == 0
    data = json.loads((out / "table2.json").read_text())
    built_in = [r["name"] for r in data["simulated"]["rows"]]
    assert len(built_in) >= 6 and list(data["real"]) == list(graphs)
    markdown, table = (out / "table2.md").read_text(), (out / "table2.csv").read_text()
    for spec, section in data["real"].items():
        assert section["title"] == graphs[spec] and section["reference"] == "batch optimum"
        assert section["stream_hashes"] == [load(spec).stream_hash()]
        rows = {r["name"]: r for r in section["rows"]}
        assert list(rows) == built_in and all(not r["failures"] for r in rows.values()), rows
        assert rows["batch"]["rmse_mean"] == 0.0 and rows["ekf"]["rmse_mean"] > 0.1  # the filters miss the optimum
        assert f"### {graphs[spec]}" in markdown
        assert sum(line.startswith(f"{spec},") for line in table.splitlines()) == len(built_in)


def test_sweep_measures_every_light_level_with_and_without_the_filter(scenario, tmp_path: Path, capsys):
    out = tmp_path / "sweep"
    code = main(["sweep", "--lights", "0", "2", "--seeds", "1", "--steps", "20", "--estimator", "ekf",
                 "--workers", "1", "--out", str(out), "--cache", str(scenario.cache_dir)])
    assert code == 0
    data = json.loads((out / "light_ablation.json").read_text())
    cells = {(c["light"], c["use_filter"]): c for c in data["cells"]}
    assert set(cells) == {(0.0, True), (0.0, False), (2.0, True), (2.0, False)}
    assert len({c["stream"] for c in cells.values()}) == 4  # four distinct streams
    assert all(c["rows"][0]["rmse_mean"] is not None for c in cells.values())
    assert (out / "light_ablation.png").stat().st_size > 10_000
    text = (out / "light_ablation.md").read_text()
    assert "positive means the filter helped" in text and "| 2 |" in text
    assert (data["computed_runs"], data["cached_runs"]) == (4, 0) and "Runs: 4, 4 computed" in text


def test_sweep_cells_carry_intervals_and_tests_against_the_papers_ekf(scenario, tmp_path: Path, capsys):
    out = tmp_path / "sweep"
    code = main(["sweep", "--lights", "1", "--seeds", "2", "--steps", "20", "--estimator", "ekf", "--estimator", "ckf",
                 "--workers", "1", "--out", str(out), "--cache", str(scenario.cache_dir)])
    assert code == 0
    data = json.loads((out / "light_ablation.json").read_text())
    for cell in data["cells"]:
        ekf = cell["rows"][0]
        assert ekf["rmse_ci"][0] <= ekf["rmse_mean"] <= ekf["rmse_ci"][1]
        (test,) = cell["against_paper"]
        assert (test["first"], test["second"], test["seeds"]) == ("ckf", "ekf", 2) and test["p_holm"] >= 0.5
    text = (out / "light_ablation.md").read_text()
    assert "Against ekf, paired by seed" in text and "| huber:3 | 1 | on | " in text and "(p " in text


def test_the_simulated_run_exports_to_the_dlr_format_and_reads_back(scenario, tmp_path: Path, capsys):
    out = tmp_path / "sim.txt"
    code = main(["export-dlr", "--steps", str(STEPS), "--seed", "3", "--out", str(out),
                 "--cache", str(scenario.cache_dir)])
    assert code == 0 and out.is_file() and out.with_name(out.name + ".truth").is_file()
    back = load(f"dlr:{out}")
    original = scenario.dataset(3)
    assert back.stream_hash() == original.stream_hash()
    np.testing.assert_allclose(back.truth, original.truth, atol=1e-12)
    assert set(back.landmarks_truth) == set(original.landmarks_truth)
    assert f"dlr:{out}" in capsys.readouterr().out


def test_the_simulated_run_exports_to_g2o_and_reads_back(scenario, tmp_path: Path, capsys):
    from test_g2o import assert_same_stream

    out = tmp_path / "sim.g2o"
    code = main(["export-g2o", "--steps", str(STEPS), "--seed", "3", "--out", str(out),
                 "--cache", str(scenario.cache_dir)])
    assert code == 0
    assert_same_stream(load(f"g2o:{out}"), scenario.dataset(3))
    assert f"g2o:{out}" in capsys.readouterr().out


def test_table2_through_an_associator_feeds_every_row_through_the_stage_on_the_clutter(scenario, tmp_path: Path,
                                                                                     capsys):
    """`table2 --association jcbb`: every row ESTIMATOR+jcbb, fed the detections of the stream
    the circle score passes (its clutter included), its score averaged over the seeds beside the usual columns; the
    given table's rows carry none, and say so in the JSON."""
    given = run_table2(["ekf"], seeds=2, scenario=scenario, real=False, workers=1)
    through = run_table2(["ekf"], seeds=2, scenario=scenario, real=False, workers=1, association="jcbb")
    (row,) = through.table.simulated.rows
    assert row.name == "ekf+jcbb" and row.ok and row.robust == given.table.simulated.rows[0].robust
    per_seed = [b.results[0].association["precision"] for _, b in through.seeds]
    assert row.association["precision"] == pytest.approx(np.mean(per_seed)) and row.association["paired"] > 0
    fed = scenario.dataset(0, clutter=True)
    aside = fed.meta["circle score"]  # what the front-end's circle score passes, clutter included, no more
    sightings = scenario.stream(quiet=True).sightings
    fed_in = [*fed.initial_observations, *(o for s in fed.steps for o in s.observations)]
    assert len(fed_in) == sum(map(len, sightings)) - aside["circles set aside"] - aside["clutter set aside"]
    clutter = sum(o.landmark == -1 for seen in sightings for o in seen)
    assert clutter > 0 and sum(o.landmark == -1 for o in fed_in) == clutter - aside["clutter set aside"]
    assert given.table.simulated.rows[0].association is None and given.table.association == "given"
    assert main(["table2", "--association", "jcbb", "--estimator", "ekf", "--seeds", "2", "--steps", str(STEPS),
                 "--no-real", "--no-rerun", "--out", str(tmp_path), "--cache", str(tmp_path / "cache"),
                 "--workers", "1"]) == 0
    text = (tmp_path / "table2.md").read_text()
    assert "Association: every estimator fed through `jcbb`" in text and "| ekf+jcbb | " in text
    assert "each averaged over the seeds" in text
    data = json.loads((tmp_path / "table2.json").read_text())
    assert data["association"] == "jcbb" and data["simulated"]["rows"][0]["association"]["precision"] > 0


def test_a_sweep_through_an_associator_scores_every_cell(scenario, tmp_path: Path, capsys):
    out = tmp_path / "sweep"
    assert main(["sweep", "--association", "nn", "--lights", "1", "--seeds", "1", "--steps", "20", "--estimator",
                 "ekf", "--workers", "1", "--out", str(out), "--cache", str(scenario.cache_dir)]) == 0
    data = json.loads((out / "light_ablation.json").read_text())
    assert data["association"] == "nn" and len(data["cells"]) == 2
    for cell in data["cells"]:
        (row,) = cell["rows"]
        assert row["name"] == "ekf+nn" and row["association"]["paired"] > 0 and row["rmse_mean"] is not None
    text = (out / "light_ablation.md").read_text()
    assert "Association: every row fed through `nn`" in text and "| ekf+nn (huber:3, light 1, filter off) |" in text
