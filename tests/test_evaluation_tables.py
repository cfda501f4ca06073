"""--align and --rpe in table2 and sweep: the rows measured under them, from the runs already
cached (nothing re-run), and the default tables without RPE columns."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from bench.cli.main import main
from bench.core.alignment import align
from bench.core.metrics import Evaluation, position_rmse
from bench.core.relative_error import relative_pose_error
from bench.core.run_cache import RunCache
from bench.experiments.table2 import run_table2
from bench.frontend.scenario import Scenario

STEPS = 40  # 6 m of the route


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("cache")


@pytest.fixture(scope="module")
def scenario(cache: Path) -> Scenario:
    return Scenario(max_steps=STEPS, cache_dir=cache / "streams")


def test_table2_rows_are_measured_under_the_evaluation(scenario, cache):
    runs = RunCache(cache / "runs")
    plain = run_table2(["ekf"], seeds=2, scenario=scenario, real=False, workers=1, cache=runs)
    evaluation = Evaluation("se2", (1.0, 3.0, 100.0))
    result = run_table2(["ekf"], seeds=2, scenario=scenario, real=False, workers=1, cache=runs,
                        evaluation=evaluation)
    assert (result.table.computed_runs, result.table.cached_runs) == (0, plain.table.computed_runs)
    assert result.table.evaluation == evaluation and plain.table.evaluation == Evaluation()
    (row,), (unaligned,) = result.table.simulated.rows, plain.table.simulated.rows
    assert unaligned.rpe == ()
    for k, (_, bench) in enumerate(result.seeds):
        estimate, truth = bench.results[0].trajectory, bench.reference.trajectory
        assert unaligned.rmse_per_seed[k] == pytest.approx(position_rmse(estimate, truth), rel=1e-12)
        assert row.rmse_per_seed[k] == pytest.approx(position_rmse(align(estimate, truth, "se2").poses, truth),
                                                     rel=1e-12)
        for e in row.rpe[:2]:
            expected = relative_pose_error(estimate, truth, e.distance)
            assert e.translation_per_seed[k] == pytest.approx(expected.translation, rel=1e-12)
            assert e.rotation_per_seed[k] == pytest.approx(expected.rotation, rel=1e-12)
    one, three, far = row.rpe
    assert one.pairs > three.pairs > 0 and one.translation_mean > 0
    assert far.translation_mean is None and far.pairs == 0  # the route's 6 m hold no pair 100 m apart


def table2(cache: Path, out: Path, *options: str) -> tuple[dict, str, list[str]]:
    code = main(["table2", "--steps", str(STEPS), "--seeds", "2", "--estimator", "ekf", "--no-victoria", "--no-rerun",
                 "--workers", "1", "--cache", str(cache), "--out", str(out), *options])
    assert code == 0
    header = next(csv.reader((out / "table2.csv").open()))
    return json.loads((out / "table2.json").read_text()), (out / "table2.md").read_text(), header


def test_table2_command_states_the_alignment_and_adds_rpe_columns_only_when_asked(cache, tmp_path, capsys):
    data, text, header = table2(cache, tmp_path / "plain")
    assert data["evaluation"] == {"alignment": "none", "rpe_distances": []}
    assert "Alignment of the absolute errors (RMSE, max |e_x|, |e_y|, landmark RMSE): none" in text
    assert "RPE" not in text and not any(h.startswith("rpe_") for h in header)
    data, text, header = table2(cache, tmp_path / "rpe", "--rpe", "1,3", "--align", "first")
    assert data["evaluation"] == {"alignment": "first", "rpe_distances": [1.0, 3.0]}
    assert data["computed_runs"] == 0  # measured from the runs the first command cached
    assert "): first (" in text and "| RPE 1 m: trans. m (mean ± std) | RPE 1 m: rot. deg (mean ± std) |" in text
    assert "rpe_3m_rotation_deg_mean" in header and "alignment" in header
    seed0 = json.loads((tmp_path / "rpe" / "runs" / "table2-seed0" / "metrics.json").read_text())
    assert seed0["ekf"]["alignment"] == "first" and [e["distance"] for e in seed0["ekf"]["rpe"]] == [1.0, 3.0]


def sweep_rows(cache: Path, out: Path, *options: str) -> list[dict]:
    code = main(["sweep", "--lights", "1", "--seeds", "2", "--steps", str(STEPS), "--estimator", "ekf",
                 "--workers", "1", "--cache", str(cache), "--out", str(out), *options])
    assert code == 0
    return list(csv.DictReader((out / "light_ablation_runs.csv").open()))


def test_sweep_rpe_is_the_same_under_the_se2_fit_and_its_rmse_lower(cache, tmp_path, capsys):
    plain = sweep_rows(cache, tmp_path / "none", "--rpe", "2")
    fitted = sweep_rows(cache, tmp_path / "se2", "--rpe", "2", "--align", "se2")
    assert [r["alignment"] for r in plain + fitted] == ["none"] * len(plain) + ["se2"] * len(fitted)
    for a, b in zip(plain, fitted):
        assert float(a["rpe_2m_translation"]) > 0 and int(a["rpe_2m_pairs"]) > 0
        assert float(b["rpe_2m_translation"]) == pytest.approx(float(a["rpe_2m_translation"]), rel=1e-9)
        assert float(b["rpe_2m_rotation_deg"]) == pytest.approx(float(a["rpe_2m_rotation_deg"]), rel=1e-9)
        assert float(b["rmse"]) < float(a["rmse"])  # the least-squares fit can only lower it
    text = (tmp_path / "se2" / "light_ablation.md").read_text()
    assert "RPE over 2 m, translation m; rotation deg (mean ± std over the seeds):" in text
    assert "): se2 (" in text
    assert not any(k.startswith("rpe_") for k in sweep_rows(cache, tmp_path / "default")[0])


def test_factor_graphs_points_are_measured_under_the_evaluation(scenario, cache):
    from bench.experiments.factor_graphs import Configuration, run_factor_graphs
    from bench.reports.factor_graphs import markdown

    configs = (Configuration("ekf", "filter", "ekf", "ekf"), Configuration("batch", "batch", "batch", "batch"))
    evaluation = Evaluation("se2", (2.0,))
    result = run_factor_graphs(1, scenario, victoria=False, workers=1, cache=RunCache(cache / "runs"),
                               building=configs, evaluation=evaluation)
    plain = run_factor_graphs(1, scenario, victoria=False, workers=1, cache=RunCache(cache / "runs"),
                              building=configs)
    assert plain.computed == 0 and result.evaluation == evaluation
    (panel,), (unaligned,) = result.panels, plain.panels
    for point, before in zip(panel.points, unaligned.points):
        (rpe,) = point.row.rpe
        assert rpe.distance == 2.0 and rpe.pairs > 0 and before.row.rpe == ()
        assert point.row.rmse_mean < before.row.rmse_mean  # the fit lowers it
        assert point.online_rmse == before.online_rmse  # pose() as it went: never aligned
    text = markdown(result, "vslam-bench factor-graphs --rpe 2 --align se2")
    assert "| landmark RMSE m | RPE 2 m: trans. m (mean ± std) | RPE 2 m: rot. deg (mean ± std) | NEES |" in text
    assert "): se2 (" in text and "RPE 2 m" not in markdown(plain, "vslam-bench factor-graphs")
