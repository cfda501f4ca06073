"""`vslam-bench factor-graphs` (issue 13, item 5): the Pareto front on hand-made points, the
study's configurations, the experiment on a short building and Victoria Park (a failing
configuration a row that says why), its report and figure, and the command."""

from __future__ import annotations

import json

import pytest
from conftest import stream_cache

from bench.cli.main import main
from bench.core.run_cache import RunCache
from bench.experiments.factor_graphs import (BUILDING_STEP_SECONDS, LAGS, VICTORIA_STEP_SECONDS, Configuration,
                                             configurations, pareto_front, run_factor_graphs)
from bench.frontend.scenario import Scenario
from bench.reports.factor_graphs import FIGURE, markdown, write_factor_graphs
from estimators import registry
from estimators.configuration import parse

STEPS = 30


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return stream_cache(tmp_path_factory.mktemp("cache"), STEPS)


def test_the_front_is_what_nothing_beats_in_both():
    points = [("slow and good", 0.01, 10.0), ("fast and poor", 0.5, 1.0), ("beaten", 0.6, 2.0),
              ("middle", 0.1, 3.0), ("beaten by middle", 0.1, 4.0), ("failed", None, 0.5), ("no time", 0.001, None),
              ("twin", 0.1, 3.0), ("slower, as good", 0.01, 11.0)]
    assert pareto_front(points) == ("fast and poor", "middle", "twin", "slow and good")
    assert pareto_front([]) == () and pareto_front([("only", 1.0, 1.0)]) == ("only",)
    assert pareto_front([("a", 1.0, 2.0), ("b", 2.0, 1.0)]) == ("b", "a")  # in order of seconds


def test_the_study_covers_the_issues_configurations():
    building, victoria = configurations(BUILDING_STEP_SECONDS), configurations(VICTORIA_STEP_SECONDS)
    families = [c.family for c in building]
    assert {f: families.count(f) for f in set(families)} == {"filter": 2, "isam2": 8, "batch": 3, "fixed-lag": 8}
    for config in building + victoria:
        assert registry.configure(config.name) == config.name  # each a valid, canonical configuration
    settings = [parse(c.name)[1] for c in building if c.family == "isam2"]
    assert {(s["relinearize_threshold"], s["relinearize_skip"]) for s in settings} == {
        (t, k) for t in ("0.01", "0.05", "0.1", "0.5") for k in ("1", "10")}
    assert {parse(c.name)[1]["optimizer"] for c in building if c.family == "batch"} == {
        "gauss-newton", "levenberg-marquardt", "dogleg"}
    lags = [parse(c.name)[1] for c in building if c.family == "fixed-lag"]
    assert sorted(float(s["lag"]) for s in lags) == sorted(2 * list(LAGS)) and all(1 <= lag <= 30 for lag in LAGS)
    assert all("step_seconds" not in s for s in lags)  # the building's period is the estimator's default
    assert all(parse(c.name)[1]["step_seconds"] == "0.2" for c in victoria if c.family == "fixed-lag")
    assert len({c.label for c in building}) == len(building)


def test_the_experiment_on_a_short_building_and_victoria_park(cache, tmp_path):
    scenario = Scenario(max_steps=STEPS, cache_dir=cache / "streams")
    building = (Configuration("ekf", "filter", "ekf", "ekf"),
                Configuration("isam2[relinearize_skip=1,relinearize_threshold=0.01]", "isam2", "isam2 0.01/1", "0.01/1"),
                Configuration("batch[max_iterations=1]", "batch", "batch, 1 iteration", "1 it"),
                Configuration("fixed-lag[lag=1,reobserved=new]", "fixed-lag", "fixed-lag 1 s", "1 s"))
    victoria = (Configuration("ekf", "filter", "ekf", "ekf"),
                Configuration("fixed-lag[lag=1,reobserved=new,step_seconds=0.2]", "fixed-lag", "fixed-lag 1 s", "1 s"))
    result = run_factor_graphs(2, scenario, workers=1, cache=RunCache(tmp_path / "runs"), building=building,
                               victoria_park=victoria)
    sim, vp = result.panels
    assert (sim.dataset, vp.dataset) == ("building", "victoria-park") and sim.seeds == (0, 1)
    assert sim.reference == "ground truth" and vp.reference == "batch optimum"
    failed = sim.point("batch[max_iterations=1]")
    assert not failed.row.ok and "ConvergenceError" in failed.row.failures[0] and failed.row.rmse_mean is None
    assert result.failures == [("batch[max_iterations=1] (building)", "; ".join(failed.row.failures))]
    ekf = sim.point("ekf")
    assert ekf.row.runs == 2 and ekf.online_rmse == pytest.approx(ekf.row.rmse_mean)  # a filter answers every step
    assert sim.point("fixed-lag[lag=1,reobserved=new]").online_rmse is not None
    assert all(p.online_rmse is None for p in vp.points)  # no truth to measure an online answer against
    for panel in (sim, vp):
        assert panel.front == pareto_front([(p.name, p.row.rmse_mean, p.row.seconds) for p in panel.points])
        assert panel.front and failed.name not in panel.front
    assert vp.step_seconds == VICTORIA_STEP_SECONDS and sim.step_seconds == BUILDING_STEP_SECONDS
    assert result.computed == 2 * 4 + 2 + 1  # the building's seeds, Victoria Park's and its batch reference

    text = markdown(result, "vslam-bench factor-graphs --test")
    assert "Command: `vslam-bench factor-graphs --test`" in text and "Machine: " in text
    assert "| batch, 1 iteration | `batch[max_iterations=1]` |  | 0 | n/a |" in text and "failed: seed 0" in text
    assert "The Pareto front: " in text and f"![RMSE against seconds per run, the Pareto front drawn](figures/{FIGURE})" in text
    front_rows = [line for line in text.splitlines() if line.startswith("| ") and " | yes | " in line]
    assert len(front_rows) == len(sim.front) + len(vp.front)
    written = write_factor_graphs(result, tmp_path / "out", "vslam-bench factor-graphs --test")
    assert [p.name for p in written] == ["factor_graphs.md", "factor_graphs.json", FIGURE]
    assert (tmp_path / "out" / "figures" / FIGURE).stat().st_size > 20_000
    data = json.loads((tmp_path / "out" / "factor_graphs.json").read_text())
    assert [p["dataset"] for p in data["panels"]] == ["building", "victoria-park"]
    assert data["panels"][0]["front"] == list(sim.front)


def test_the_command_writes_the_report_and_its_figure(cache, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["factor-graphs", "--steps", str(STEPS), "--seeds", "1", "--no-victoria", "--workers", "1",
                 "--cache", str(cache), "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    text = (out / "factor_graphs.md").read_text()
    assert "vslam-bench factor-graphs --steps 30" in text and text.count("| fixed-lag ") == 8
    assert (out / "figures" / FIGURE).stat().st_size > 20_000


def test_a_bad_option_is_one_line(cache, tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        main(["factor-graphs", "--seeds", "0", "--out", str(tmp_path)])
    assert stop.value.code == 2 and "--seeds" in capsys.readouterr().err
