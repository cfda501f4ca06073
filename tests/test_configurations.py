"""Estimator configurations as names (issue 13, item 4): NAME[KEY=VALUE,...] builds NAME with
those constructor keywords, is checked against the constructor (an unknown key or a bad value is
one line listing what is accepted), names its row, its run-cache entry and its figure style, and
works for plug-ins' keywords alike."""

from __future__ import annotations

import json
from importlib.metadata import EntryPoint

import numpy as np
import pytest

import estimators
from bench.cli.main import main
from bench.core import style
from bench.core.jobs import run_all
from bench.core.run_cache import RunCache
from estimators import registry
from estimators.batch import OPTIMIZERS
from estimators.configuration import ConfigurationError, canonical, convert, parse
from estimators.robust import DEFAULT, NONE, Robust
from test_consistency import Inline, world


class Tunable:
    """A plug-in with keywords of its own, and no use for an outlier policy."""

    ignores_robust = True

    def __init__(self, *, gain: float = 1.0, steps: int = 3, verbose: bool = False, label: str = "x") -> None:
        if gain <= 0:
            raise ValueError(f"Tunable gain: expected > 0, got {gain}")
        self.gain, self.steps, self.verbose, self.label = gain, steps, verbose, label
        self._ekf = estimators.create("ekf")

    def __getattr__(self, name):
        return getattr(self._ekf, name)


@pytest.fixture
def tunable(monkeypatch) -> None:
    eps = [EntryPoint("tunable", "test_configurations:Tunable", estimators.ENTRY_POINT_GROUP)]
    monkeypatch.setattr(registry, "entry_points", lambda group: eps if group == estimators.ENTRY_POINT_GROUP else [])


def test_the_syntax_and_the_canonical_name():
    assert parse("isam2") == ("isam2", {})
    assert parse(" isam2[ relinearize_skip = 1 , relinearize_threshold=0.05 ] ") == (
        "isam2", {"relinearize_skip": "1", "relinearize_threshold": "0.05"})
    assert canonical("isam2", {"relinearize_threshold": "0.05", "relinearize_skip": "1"}) == (
        "isam2[relinearize_skip=1,relinearize_threshold=0.05]")
    for bad, words in (("ekf[a]", "is not KEY=VALUE"), ("ekf[]", "no KEY=VALUE"), ("ekf[a=1,a=2]", "given twice"),
                       ("ekf[1a=2]", "is not KEY=VALUE"), ("ekf[a=1", "expected NAME")):
        with pytest.raises(ConfigurationError, match=words):
            parse(bad)


def test_values_are_read_as_the_constructor_annotates_them():
    assert convert("3", int) == 3 and convert("3", float) == 3.0 and convert("0.05", float | None) == 0.05
    assert convert("none", int | None) is None and convert("yes", bool) is True and convert("0", bool) is False
    assert convert("huber:2", Robust | str | None) == "huber:2" and convert("none", Robust | str | None) is None
    assert convert("dogleg", str) == "dogleg" and convert("1", str) == "1"
    assert convert("7", None) == 7 and convert("true", None) is True and convert("2.5", None) == 2.5  # no annotation
    assert convert("x", None) == "x"
    with pytest.raises(ValueError, match="is not int or None"):
        convert("x", int | None)


def test_a_configuration_builds_its_base_with_those_keywords():
    name = registry.configure("isam2[relinearize_threshold=0.05, relinearize_skip=1, update_every=5]")
    assert name == "isam2[relinearize_skip=1,relinearize_threshold=0.05,update_every=5]"
    built = registry.create_under(name, DEFAULT)
    assert (built.params.relinearizeSkip, built.update_every, built.graph.robust) == (1, 5, DEFAULT)
    assert registry.target(name) == registry.target("isam2")  # one code fingerprint with its base
    assert registry.create_under("batch[optimizer=dogleg]", DEFAULT).optimizer == "dogleg"


def test_a_configured_policy_wins_over_the_commands_and_its_row_says_so():
    assert registry.create_under("ekf[robust=none]", DEFAULT).robust == NONE
    assert registry.policy_label("ekf[robust=none]", DEFAULT) == "none"
    assert registry.policy_label("ekf[robust=tukey:4]", NONE) == "tukey:4"
    assert registry.policy_label("ekf[local_landmarks=8]", DEFAULT) == str(DEFAULT)


def test_unknown_keys_and_bad_values_name_what_is_accepted():
    with pytest.raises(ConfigurationError, match="unknown key 'nope'; accepted keys: initial_capacity, robust, "
                                                 "local_landmarks"):
        registry.configure("ekf[nope=1]")
    with pytest.raises(ConfigurationError, match="local_landmarks=x: 'x' is not int or None"):
        registry.configure("ekf[local_landmarks=x]")
    with pytest.raises(ConfigurationError, match="expected a positive int or None, got 0"):
        registry.configure("ekf[local_landmarks=0]")  # the constructor's own check, run once
    with pytest.raises(ConfigurationError, match="'simplex' is not one of " + ", ".join(OPTIMIZERS)):
        registry.configure("batch[optimizer=simplex]")
    with pytest.raises(registry.UnknownEstimatorError, match="unknown estimator 'zzz'"):
        registry.configure("zzz[a=1]")


def test_a_plugins_keywords_configure_it_too(tunable):
    name = registry.configure("tunable[verbose=yes,gain=2.5,steps=4,label=abc]")
    built = registry.create_under(name, DEFAULT)
    assert (built.gain, built.steps, built.verbose, built.label) == (2.5, 4, True, "abc")
    assert registry.policy_label(name, DEFAULT) == "ignored"  # it keeps its base's ignores_robust
    with pytest.raises(ConfigurationError, match="Tunable gain: expected > 0"):
        registry.configure("tunable[gain=-1]")


def test_batch_solvers_reach_the_same_optimum():
    data = world(7, n_steps=40)
    paths = {}
    for optimizer in OPTIMIZERS:
        est = registry.create_under(f"batch[optimizer={optimizer}]", NONE)
        data.drive(est)
        paths[optimizer] = est.trajectory()
    for optimizer, path in paths.items():
        np.testing.assert_allclose(path, paths["levenberg-marquardt"], atol=1e-6, err_msg=optimizer)


def test_a_configuration_is_its_own_row_and_run_cache_entry(tmp_path):
    sources = [Inline(world(8, n_steps=30))]
    names = ["ekf", registry.configure("ekf[local_landmarks=1]"), registry.configure("ekf[robust=none]")]
    first = run_all(sources, names, cache=RunCache(tmp_path), workers=1)
    assert first.computed == 3 and len(list(tmp_path.glob("*.npz"))) == 3
    again = run_all(sources, names, cache=RunCache(tmp_path), workers=1)
    assert again.cached == 3
    rows = {r.name: r for r in again.benchmarks[0].results}
    assert set(rows) == set(names) and rows["ekf[robust=none]"].robust == "none"
    np.testing.assert_allclose(rows["ekf[local_landmarks=1]"].trajectory, rows["ekf"].trajectory, atol=1e-9)


def test_the_command_line_takes_configurations_and_refuses_bad_ones_in_one_line(sim_file, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["run", "--dataset", f"dlr:{sim_file}", "--out", str(out), "--progress", "never", "--no-rerun",
                 "--estimator", "ekf[robust=none]", "--estimator", "isam2[relinearize_skip=1,update_every=5]"])
    said = capsys.readouterr()
    assert code == 0, said.err
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) == {"ekf[robust=none]", "isam2[relinearize_skip=1,update_every=5]"}
    assert metrics["ekf[robust=none]"]["robust"] == "none"
    assert "| ekf[robust=none] | ok | none |" in said.out
    assert (out / "ekf[robust=none].tum").is_file()
    code = main(["run", "--dataset", f"dlr:{sim_file}", "--out", str(out), "--estimator", "isam2[relinearize=1]"])
    err = capsys.readouterr().err
    assert code == 2 and "unknown key 'relinearize'; accepted keys: relinearize_threshold" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_a_configuration_is_drawn_as_a_variant_of_its_base():
    name = "isam2[relinearize_skip=1]"
    assert style.base_of(name) == "isam2"
    assert style.line_style(name) == "--" and style.marker(name) == style.marker("isam2")
    assert style.colour_for(name) != style.colour_for("isam2")


def test_list_shows_the_keys_a_configuration_may_set(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "isam2  keys: relinearize_threshold, relinearize_skip," in out and "batch  keys: optimizer," in out
    assert "NAME[KEY=VALUE,...]" in out
