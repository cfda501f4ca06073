"""One pool for every (data set, estimator) run: the same results inline and in parallel, the batch
reference added where there is no truth, failures confined to their run, and the run cache
(hits, misses on another stream or other code, unreadable entries, --recompute)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bench.core import run_cache
from bench.cli.main import main
from bench.core.association import fed_through, with_clutter
from bench.core.jobs import Built, run_all
from bench.data import SpecSource
from bench.core.run_cache import RunCache, code_fingerprint
from bench.core.runner import run_estimators
from bench.frontend.scenario import Scenario
from estimators.robust import DEFAULT
from test_runner import assert_same_run

STEPS = 30
DLR_EXCERPT = "dlr:" + str(Path(__file__).resolve().parents[2] / "shared" / "data" / "dlr" / "real_excerpt.txt")


class Exploding:
    """An estimator whose construction fails."""

    def __init__(self):
        raise RuntimeError("cannot start")


@pytest.fixture(scope="module")
def scenario(tmp_path_factory) -> Scenario:
    return Scenario(max_steps=STEPS, cache_dir=tmp_path_factory.mktemp("streams"))


@pytest.fixture(scope="module")
def sources(scenario) -> list:
    stream = scenario.stream(quiet=True)
    return scenario.sources(stream, (0, 1))


def test_parallel_runs_equal_the_runner_on_each_data_set(sources):
    specs = ["ekf", "isam2"]
    parallel = run_all(sources, specs, workers=2)
    assert parallel.computed == 4 and parallel.cached == 0
    for source, bench in zip(sources, parallel.benchmarks):
        direct = run_estimators(source.dataset(), specs, progress=False)
        assert bench.stream_hash == direct.stream_hash and bench.reference.is_truth
        for a, b in zip(bench.results, direct.results):
            assert_same_run(a, b)


def test_a_source_without_truth_gets_the_batch_optimum_as_reference():
    outcome = run_all([SpecSource(DLR_EXCERPT)], ["ekf"], workers=1)
    (bench,) = outcome.benchmarks
    assert [r.name for r in bench.results] == ["ekf"]  # the batch run is the reference, not a row
    assert bench.reference.source == "batch optimum" and outcome.computed == 2


def test_a_failing_estimator_or_data_set_fails_only_its_runs(sources, tmp_path):
    bad = SpecSource(f"dlr:{tmp_path / 'missing.txt'}")
    with pytest.raises(Exception, match="missing.txt"):  # every data set is built before any run
        run_all([sources[0], bad], ["ekf"], workers=1)
    outcome = run_all([sources[0]], ["ekf", ("exploding", Exploding)], workers=2)
    ekf, exploding = outcome.benchmarks[0].results
    assert ekf.ok
    assert not exploding.ok and "cannot start" in exploding.error and exploding.error.startswith("create")


def test_the_run_cache_returns_identical_runs_and_misses_on_another_stream(sources, tmp_path):
    cache_dir = tmp_path / "runs"
    first = run_all(sources[:1], ["ekf", "batch"], cache=RunCache(cache_dir), workers=1)
    assert (first.computed, first.cached) == (2, 0) and len(list(cache_dir.glob("*.npz"))) == 2
    again = run_all(sources[:1], ["ekf", "batch"], cache=RunCache(cache_dir), workers=1)
    assert (again.computed, again.cached) == (0, 2)
    for a, b in zip(first.benchmarks[0].results, again.benchmarks[0].results):
        assert_same_run(a, b)
        assert a.seconds == b.seconds  # the seconds measured when it was computed
    other_seed = run_all(sources[1:], ["ekf"], cache=RunCache(cache_dir), workers=1)
    assert (other_seed.computed, other_seed.cached) == (1, 0)
    forced = run_all(sources[:1], ["ekf"], cache=RunCache(cache_dir, read=False), workers=1)
    assert (forced.computed, forced.cached) == (1, 0)


def test_factories_and_failures_are_never_cached(sources, tmp_path):
    cache = RunCache(tmp_path / "runs")
    run_all(sources[:1], [("exploding", Exploding), ("ekf-factory", lambda: __import__("estimators").create("ekf"))],
            cache=cache, workers=1)
    assert not (tmp_path / "runs").exists() or not list((tmp_path / "runs").glob("*.npz"))


def test_an_unreadable_entry_is_a_reported_miss_and_is_rewritten(sources, tmp_path):
    cache_dir = tmp_path / "runs"
    run_all(sources[:1], ["ekf"], cache=RunCache(cache_dir), workers=1)
    (entry,) = cache_dir.glob("*.npz")
    entry.write_bytes(b"not an npz file")
    cache = RunCache(cache_dir)
    outcome = run_all(sources[:1], ["ekf"], cache=cache, workers=1)
    assert (outcome.computed, outcome.cached) == (1, 0)
    assert len(outcome.cache_notes) == 1 and entry.name in outcome.cache_notes[0]
    assert run_all(sources[:1], ["ekf"], cache=RunCache(cache_dir), workers=1).cached == 1


def test_the_fingerprint_follows_the_estimators_source(tmp_path, monkeypatch):
    package = tmp_path / "fp_plugin"
    package.mkdir()
    (package / "__init__.py").write_text("")
    module = package / "model.py"
    module.write_text("class Model:\n    gain = 1.0\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(run_cache, "target", lambda name: "fp_plugin.model:Model")
    code_fingerprint.cache_clear()
    before = code_fingerprint("plugin")
    module.write_text("class Model:\n    gain = 2.0\n")
    code_fingerprint.cache_clear()
    after = code_fingerprint("plugin")
    code_fingerprint.cache_clear()
    assert before != after
    cache = RunCache(tmp_path / "runs")
    assert cache.key("ekf", "aaaa", "huber:1.345") != cache.key("ekf", "bbbb", "huber:1.345") \
        != cache.key("ckf", "bbbb", "huber:1.345") != cache.key("ckf", "bbbb", "none")
    assert RunCache(None).key("ekf", "aaaa", "none") is None


def test_the_fingerprint_finds_the_feeding_modules_by_module(tmp_path, monkeypatch):
    (tmp_path / "fp_feeding.py").write_text("LOOP = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(run_cache, "FEEDING_MODULES", ("fp_feeding",))
    code_fingerprint.cache_clear()
    before = code_fingerprint("ekf")
    (tmp_path / "fp_feeding.py").write_text("LOOP = 2\n")
    code_fingerprint.cache_clear()
    after = code_fingerprint("ekf")
    code_fingerprint.cache_clear()
    assert before != after
    monkeypatch.setattr(run_cache, "FEEDING_MODULES", ("no_such_module_here",))
    assert RunCache(tmp_path / "runs").key("ekf", "aaaa", "none") is None  # no source: not cached
    code_fingerprint.cache_clear()


def test_runs_fed_through_the_association_stage_are_cached_with_their_score(scenario, tmp_path):
    cluttered = scenario.sources(scenario.stream(quiet=True), (0,), clutter=True)
    cache_dir = tmp_path / "runs"
    first = run_all(cluttered, fed_through(["ekf"], "nn", DEFAULT), cache=RunCache(cache_dir), workers=1)
    again = run_all(cluttered, fed_through(["ekf"], "nn", DEFAULT), cache=RunCache(cache_dir), workers=1)
    assert (first.computed, first.cached, again.computed, again.cached) == (1, 0, 0, 1)
    (made,), (read,) = first.benchmarks[0].results, again.benchmarks[0].results
    assert made.name == "ekf+nn" and made.association["paired"] > 0 and len(made.association_links) > 0
    assert_same_run(made, read)
    other = run_all(cluttered, fed_through(["ekf"], "jcbb", DEFAULT), cache=RunCache(cache_dir), workers=1)
    assert (other.computed, other.cached) == (1, 0)  # another associator: another run
    handed_in = fed_through([("ekf-factory", lambda: __import__("estimators").create("ekf"))], "nn", DEFAULT)
    assert run_all(cluttered, handed_in, cache=RunCache(cache_dir), workers=1).computed == 1
    assert len(list(cache_dir.glob("*.npz"))) == 2  # a factory handed in has no fingerprint: not kept
    # the same detections without the circle score's verdict (synthetic clutter of share 0: the
    # tentative rule) are another data set to the cache, not a hit on the run made at once
    (scored,) = [s.dataset() for s in cluttered]
    unscored = with_clutter(scored, 0.0)
    assert unscored.steps[0].observations == scored.steps[0].observations and unscored.meta == {}
    assert unscored.stream_hash() != scored.stream_hash()
    again_unscored = run_all([Built(unscored)], fed_through(["ekf"], "nn", DEFAULT), cache=RunCache(cache_dir),
                             workers=1)
    assert (again_unscored.computed, again_unscored.cached) == (1, 0)
    cache = RunCache(cache_dir)
    assert len({cache.key("ekf", "aaaa", "none"), cache.key("ekf+nn", "aaaa", "none", "ekf", "nn"),
                cache.key("ekf+jcbb", "aaaa", "none", "ekf", "jcbb")}) == 3
    assert cache.key("ekf+no-such", "aaaa", "none", "ekf", "no-such") is None  # not an associator here


@pytest.mark.parametrize("part", ["associator", "stage"])
def test_the_fingerprint_follows_the_associator_and_the_stage(tmp_path, monkeypatch, part):
    (tmp_path / "fp_assoc.py").write_text("GATE = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    if part == "associator":
        monkeypatch.setattr(run_cache, "associator_target", lambda name: "fp_assoc:associate")
    else:
        monkeypatch.setattr(run_cache, "ASSOCIATING_MODULES", ("fp_assoc",))
    code_fingerprint.cache_clear()
    plain, before = code_fingerprint("ekf"), code_fingerprint("ekf", "nn")
    (tmp_path / "fp_assoc.py").write_text("GATE = 2\n")
    code_fingerprint.cache_clear()
    after = code_fingerprint("ekf", "nn")
    assert code_fingerprint("ekf") == plain != before != after
    code_fingerprint.cache_clear()


def test_table2_twice_reads_every_run_from_the_cache_with_identical_numbers(scenario, tmp_path, capsys):
    cache = tmp_path / "cache"
    args = ["table2", "--steps", str(STEPS), "--seeds", "2", "--estimator", "ekf", "--no-victoria",
            "--no-rerun", "--workers", "1", "--cache", str(cache)]
    assert main(args + ["--out", str(tmp_path / "a")]) == 0
    capsys.readouterr()
    assert main(args + ["--out", str(tmp_path / "b")]) == 0
    err = capsys.readouterr().err
    assert "2 of 2 runs read from the run cache" in err
    a, b = (json.loads((tmp_path / d / "table2.json").read_text()) for d in "ab")
    assert (a["computed_runs"], a["cached_runs"]) == (2, 0) and (b["computed_runs"], b["cached_runs"]) == (0, 2)
    assert a["simulated"]["rows"] == b["simulated"]["rows"]
    assert "2 read from the run cache" in (tmp_path / "b" / "table2.md").read_text()
    assert main(args + ["--out", str(tmp_path / "c"), "--recompute"]) == 0
    c = json.loads((tmp_path / "c" / "table2.json").read_text())
    assert (c["computed_runs"], c["cached_runs"]) == (2, 0)
    assert [r["rmse_mean"] for r in c["simulated"]["rows"]] == [r["rmse_mean"] for r in a["simulated"]["rows"]]
