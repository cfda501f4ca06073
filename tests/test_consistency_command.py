"""`vslam-bench consistency` (issue 12, item 2's "where a target is missed, say why"): the
building's seeds on the stream as built and on its observations redrawn from their stated
covariances, each estimator's NEES and NIS side by side, its figures, a bad option one line."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import stream_cache

from bench.cli.main import main
from bench.experiments.consistency import REDRAW_SEED, RedrawnSource, redrawn
from bench.frontend.scenario import Scenario
from estimators.models import observe
from test_runner import simulated

STEPS = 30


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return stream_cache(tmp_path_factory.mktemp("cache"), STEPS)


def test_redrawn_observations_keep_ids_covariances_and_steps_and_follow_their_stated_covariances():
    data = simulated(n_steps=300)
    again = redrawn(data, np.random.default_rng(0))
    assert len(again.steps) == len(data.steps) and again.stream_hash() != data.stream_hash()
    white = []
    for k, (old, new) in enumerate(zip(data.steps, again.steps)):
        assert new.odometry == old.odometry
        assert [o.landmark for o in new.observations] == [o.landmark for o in old.observations]
        for o, n in zip(old.observations, new.observations):
            np.testing.assert_array_equal(n.cov, o.cov)
            error = n.xy - observe(data.truth[k + 1], data.landmarks_truth[n.landmark])
            white.append(error @ np.linalg.solve(n.cov, error))
    assert len(white) > 500 and abs(np.mean(white) - 2.0) < 0.25  # chi2(2): mean 2, sd 2 / sqrt(n) < 0.09
    assert [o.landmark for o in again.initial_observations] == [o.landmark for o in data.initial_observations]


def test_redrawing_needs_the_truth():
    with pytest.raises(ValueError, match="needs the true poses"):
        redrawn(simulated(n_steps=5, truth=False), np.random.default_rng(0))


def test_a_redrawn_seed_is_reproducible(cache):
    scenario = Scenario(max_steps=STEPS, cache_dir=cache / "streams")
    stream = scenario.stream(quiet=True)
    a, b = RedrawnSource(scenario, stream, 1).dataset(), RedrawnSource(scenario, stream, 1).dataset()
    assert a.stream_hash() == b.stream_hash() != RedrawnSource(scenario, stream, 2).dataset().stream_hash()
    assert REDRAW_SEED > 100  # far from the odometry seeds


def test_the_command_writes_both_sides_and_their_figures(cache, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["consistency", "--steps", str(STEPS), "--seeds", "2", "--cache", str(cache), "--workers", "1",
                 "--estimator", "ekf", "--estimator", "batch", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    text = (out / "consistency.md").read_text()
    assert "## Side by side" in text and "## The stream as built" in text and "redrawn from their stated" in text
    side = text.split("## Side by side")[1].split("##")[0]
    rows = {line.split(" | ")[0].strip("| "): line for line in side.splitlines() if line.startswith("| ekf")
            or line.startswith("| batch")}
    assert set(rows) == {"ekf", "batch"}
    assert rows["ekf"].count("n/a") == 0 and rows["batch"].count("n/a") == 2  # a smoother has no NIS
    for name in ("consistency_nees_built.png", "consistency_nees_redrawn.png"):
        assert (out / "figures" / name).stat().st_size > 10_000


def test_an_unknown_estimator_is_one_line(cache, tmp_path, capsys):
    code = main(["consistency", "--steps", str(STEPS), "--cache", str(cache), "--estimator", "nope",
                 "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and "unknown estimator 'nope'" in err and "Traceback" not in err
