"""Runs that cannot hang (issue 11): with --timeout a run past its limit is killed, its row fails
saying so and the other rows finish, in `run`, `table2` and `sweep`, and no worker process
outlives the command. The estimators that hang are an installed plug-in (tests/plugin_support.py),
found by the spawned workers as by the command, and factories handed to `run_all`."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import pytest
from conftest import stream_cache
from plugin_support import install_misbehaving, worker_processes

from bench.cli.main import main
from bench.core.jobs import Built, run_all
from bench.data.dlr import write_dlr
from test_runner import DeadReckoning, simulated

LIMIT = 2.0
# seconds beyond the limit a command may take (workers start, the table is written): a hung run
# sleeps an hour, so any bound far below that proves it was killed; this is no speed measurement,
# and a loaded machine took 12.05 s where 10 s of slack allowed 12
SLACK = 45.0
TIMED_OUT = f"timed out after {LIMIT:g} s"
STEPS = 30


class HangsAtStep3(DeadReckoning):
    """Never returns from its update of step 3."""

    def update(self, observations) -> None:
        if len(self.history) == 3:
            time.sleep(3600)
        super().update(observations)


class DiesAtStep3(DeadReckoning):
    """Ends its process in its update of step 3, as a crash in compiled code would."""

    def update(self, observations) -> None:
        if len(self.history) == 3:
            os._exit(5)
        super().update(observations)


@pytest.fixture(autouse=True)
def bounded():
    """A regression that hangs fails the test after LIMIT + SLACK s instead of hanging the suite."""
    def expire(signum, frame):
        pytest.fail(f"still running after {LIMIT + SLACK:g} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(int(LIMIT + SLACK) + 5)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, previous)


@pytest.fixture(scope="module")
def misbehaving_site(tmp_path_factory) -> Path:
    return install_misbehaving(tmp_path_factory.mktemp("misbehaving"))


@pytest.fixture
def plugged(misbehaving_site, monkeypatch) -> None:
    """The misbehaving plug-ins installed here and in every worker (spawned with this sys.path)."""
    monkeypatch.syspath_prepend(str(misbehaving_site))


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    """A --cache holding the tiny scenario's observation streams, filter on and off (built once here)."""
    return stream_cache(tmp_path_factory.mktemp("cache"), STEPS)


def timed(argv: list[str], capsys) -> tuple[int, float, str, str]:
    """Exit code, wall seconds, stdout and stderr of the command `argv`, run here."""
    start = time.monotonic()
    code = main(argv)
    seconds = time.monotonic() - start
    out, err = capsys.readouterr()
    return code, seconds, out, err


def test_a_run_past_its_limit_is_killed_and_the_next_runs_go_on():
    before = {p.pid for p in worker_processes(os.getpid())}
    start = time.monotonic()
    outcome = run_all([Built(simulated(n_steps=20))], [("hangs", HangsAtStep3), ("dr", DeadReckoning)],
                      workers=1, timeout=LIMIT)
    seconds = time.monotonic() - start
    hangs, dr = outcome.benchmarks[0].results
    assert hangs.error == f"{TIMED_OUT} (killed)" and hangs.trajectory is None
    assert dr.ok and dr.trajectory.shape == (21, 3)  # run by the worker that replaced the killed one
    assert LIMIT <= seconds < LIMIT + SLACK
    assert {p.pid for p in worker_processes(os.getpid())} <= before  # the killed worker and its successor are gone


def test_a_worker_that_dies_fails_its_own_run_only(capfd, caplog):
    outcome = run_all([Built(simulated(n_steps=20))], [("dies", DiesAtStep3), ("dr", DeadReckoning)], workers=2)
    dies, dr = outcome.benchmarks[0].results
    assert dies.error == "its worker process exited with code 5 (each of the 4 times it ran: a crash, or the process killed from outside)"
    assert dr.ok
    logged = capfd.readouterr().err + "".join(r.getMessage() for r in caplog.records)  # as a command, or as here
    assert "workers died" not in logged  # the row says it; not Dask's scheduler too


def test_the_run_command_kills_a_hung_plugin_and_writes_the_others(plugged, tmp_path, capsys):
    data = tmp_path / "sim.txt"
    write_dlr(simulated(n_steps=20), data)
    out = tmp_path / "out"
    code, seconds, table, err = timed(["run", "--dataset", f"dlr:{data}", "--estimator", "hangs", "--estimator",
                                       "dead-reckoning", "--timeout", f"{LIMIT:g}", "--no-rerun", "--progress",
                                       "never", "--out", str(out)], capsys)
    assert code == 1, err
    assert seconds < LIMIT + SLACK
    assert f"| hangs | failed: {TIMED_OUT} (killed) |" in table
    assert f"vslam-bench: hangs failed: {TIMED_OUT}" in err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["hangs"]["rmse"] is None and metrics["dead-reckoning"]["rmse"] > 0


def test_table2_kills_a_hung_plugin_on_every_seed_and_the_rows_finish(plugged, cache, tmp_path, capsys):
    before = {p.pid for p in worker_processes(os.getpid())}
    code, seconds, _, err = timed(["table2", "--steps", str(STEPS), "--seeds", "2", "--estimator", "hangs",
                                   "--estimator", "ekf", "--no-victoria", "--no-rerun", "--workers", "2",
                                   "--timeout", f"{LIMIT:g}", "--cache", str(cache), "--out", str(tmp_path)], capsys)
    assert code == 1, err
    assert seconds < LIMIT + SLACK
    hangs, ekf = json.loads((tmp_path / "table2.json").read_text())["simulated"]["rows"]
    assert hangs["failures"] == [f"seed {s}: {TIMED_OUT} (killed)" for s in (0, 1)]
    assert ekf["runs"] == 2 and not ekf["failures"] and ekf["rmse_mean"] > 0
    assert {p.pid for p in worker_processes(os.getpid())} <= before


def test_sweep_passes_the_limit_on(plugged, cache, tmp_path, capsys):
    code, seconds, _, err = timed(["sweep", "--lights", "1", "--steps", str(STEPS), "--seeds", "1", "--estimator",
                                   "hangs", "--estimator", "ekf", "--workers", "2", "--timeout", f"{LIMIT:g}",
                                   "--cache", str(cache), "--out", str(tmp_path)], capsys)
    assert code == 1, err
    assert seconds < LIMIT + SLACK
    assert f"hangs failed: seed 0: {TIMED_OUT}" in err
    cells = json.loads((tmp_path / "light_ablation.json").read_text())["cells"]
    assert [(c["light"], c["use_filter"]) for c in cells] == [(1.0, True), (1.0, False)]
    assert all(bool(row["failures"]) == (row["name"] == "hangs") for cell in cells for row in cell["rows"])


@pytest.mark.parametrize("command", ["run", "table2", "sweep"])
def test_every_command_that_runs_estimators_states_the_default(command, capsys):
    with pytest.raises(SystemExit):
        main([command, "--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    assert "--timeout SECONDS time limit of each estimator run" in help_text and "default: no limit" in help_text
    with pytest.raises(SystemExit) as exited:
        main([command, "--timeout", "0"])
    assert exited.value.code == 2 and "must be a number of seconds > 0" in capsys.readouterr().err
