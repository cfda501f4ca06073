"""Signals that lose nothing (issue 11): SIGINT (a terminal's Ctrl-C, sent to every process of
the group) and SIGTERM (to the command alone) stop a command at once, end its worker processes,
keep the runs that finished in the run cache and say so on one line, exit 130 / 143, no
traceback; and an estimator that calls sys.exit() or raises KeyboardInterrupt itself fails its
own row only, in this process and in a worker, the table being written."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from plugin_support import REPO, gone, install_misbehaving, worker_processes

from bench.cli import run as run_command
from bench.cli.main import main
from bench.core.engine import Engine
from bench.core.run_cache import RunCache, code_fingerprint
from bench.core.runner import run_one
from bench.data.dlr import write_dlr
from bench.frontend.scenario import Scenario
from estimators.robust import DEFAULT
from test_runner import DeadReckoning, simulated

STEPS = 30
WAIT = 60.0  # seconds to wait for the command to reach a state before the test fails


@pytest.fixture(scope="module")
def misbehaving_site(tmp_path_factory) -> Path:
    return install_misbehaving(tmp_path_factory.mktemp("misbehaving"))


@pytest.fixture(scope="module")
def scenario(tmp_path_factory) -> Scenario:
    """The tiny scenario, its observation stream already in CACHE/streams (built once here)."""
    scenario = Scenario(max_steps=STEPS, cache_dir=tmp_path_factory.mktemp("cache") / "streams")
    scenario.stream(quiet=True)
    return scenario


def poll(condition, what: str) -> None:
    deadline = time.monotonic() + WAIT
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail(f"waited {WAIT:g} s for {what}")
        time.sleep(0.05)


def _entries(cache: Path) -> list[Path]:
    return list((cache / "runs").glob("*.npz"))


@pytest.mark.parametrize("signum, to_group", [(signal.SIGINT, True), (signal.SIGTERM, False)],
                         ids=["ctrl-c-to-the-group", "sigterm-to-the-command"])
def test_a_signal_stops_table2_keeps_the_finished_runs_and_leaves_no_process(
        signum, to_group, misbehaving_site, scenario, tmp_path):
    cache, out = tmp_path / "cache", tmp_path / "out"
    shutil.copytree(scenario.cache_dir, cache / "streams")  # the stream is read, the runs are made
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(misbehaving_site), os.environ.get("PYTHONPATH")])))
    # Two workers: ekf's runs finish, then both workers hang on the plug-in's until the signal.
    command = subprocess.Popen(
        [sys.executable, "-m", "bench", "table2", "--steps", str(STEPS), "--seeds", "2", "--estimator", "ekf",
         "--estimator", "hangs", "--no-victoria", "--no-rerun", "--workers", "2", "--cache", str(cache),
         "--out", str(out)],
        cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        poll(lambda: len(_entries(cache)) == 2 and len(worker_processes(command.pid)) == 2,
             "ekf's two runs in the cache and two busy workers")
        workers = worker_processes(command.pid)
        (os.killpg if to_group else os.kill)(command.pid, signum)
        _, err = command.communicate(timeout=WAIT)
    finally:
        if command.poll() is None:
            os.killpg(command.pid, signal.SIGKILL)
    assert command.returncode == 128 + signum, err
    lines = err.splitlines()
    assert lines[-1] == (f"vslam-bench: interrupted by {signal.Signals(signum).name}; 2 finished runs kept in the "
                         f"run cache {cache / 'runs'}")
    assert "Traceback" not in err
    assert all(line.startswith(("observation stream", "table2: ")) for line in lines[:-1]), err  # progress only
    assert not out.exists()  # no table of half the runs
    code_fingerprint.cache_clear()  # the code as the command saw it, not as this process first hashed it
    reader = RunCache(cache / "runs")
    stream = scenario.stream(quiet=True)
    keys = [reader.key("ekf", source.dataset().stream_hash(), str(DEFAULT)) for source in scenario.sources(stream, (0, 1))]
    assert sorted(f"{k}.npz" for k in keys) == sorted(p.name for p in _entries(cache))
    assert all(reader.get(key, "ekf") is not None for key in keys) and not reader.unreadable  # whole entries
    assert all(gone(w) for w in workers)  # ended by the command itself, before it exited


def test_an_exception_leaving_an_engine_ends_its_workers_without_waiting():
    class Stop(Exception):
        pass

    start = time.monotonic()
    with pytest.raises(Stop):
        with Engine(workers=2) as engine:
            futures = [engine.client.submit(time.sleep, 30, pure=False) for _ in range(4)]  # waiting: a minute
            poll(lambda: sum(map(len, engine.client.processing().values())) >= 2, "two running tasks")
            workers = worker_processes(os.getpid())
            assert len(workers) == 2 and futures
            raise Stop  # as a signal's Interrupted would
    assert time.monotonic() - start < 15
    assert all(gone(w) for w in workers)


@pytest.fixture
def plugged(misbehaving_site, monkeypatch) -> None:
    """The misbehaving plug-ins installed here and in every worker (spawned with this sys.path)."""
    monkeypatch.syspath_prepend(str(misbehaving_site))


@pytest.mark.parametrize("workers", ["1", "2"], ids=["in-this-process", "in-workers"])
def test_a_plugin_exiting_or_interrupting_itself_fails_its_row_and_the_table_is_written(
        workers, plugged, scenario, tmp_path, capsys):
    code = main(["table2", "--steps", str(STEPS), "--seeds", "1", "--estimator", "exits", "--estimator", "interrupts",
                 "--estimator", "ekf", "--no-victoria", "--no-rerun", "--workers", workers, "--recompute",
                 "--cache", str(scenario.cache_dir.parent), "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 1, err
    rows = {r["name"]: r for r in json.loads((tmp_path / "table2.json").read_text())["simulated"]["rows"]}
    assert rows["exits"]["failures"] == ["seed 0: step 3: called sys.exit(3)"]
    assert rows["interrupts"]["failures"] == ["seed 0: step 3: KeyboardInterrupt"]
    assert rows["ekf"]["runs"] == 1 and not rows["ekf"]["failures"]
    assert "called sys.exit(3)" in (tmp_path / "table2.md").read_text()
    assert "vslam-bench: exits failed: seed 0: step 3: called sys.exit(3)" in err and "Traceback" not in err


def test_the_run_command_writes_its_table_when_a_plugin_calls_sys_exit(plugged, tmp_path, capsys):
    data = tmp_path / "sim.txt"
    write_dlr(simulated(n_steps=10), data)
    code = main(["run", "--dataset", f"dlr:{data}", "--estimator", "exits", "--estimator", "dead-reckoning",
                 "--no-rerun", "--progress", "never", "--out", str(tmp_path / "out")])
    out, err = capsys.readouterr()
    assert code == 1, err
    assert "| exits | failed: step 3: called sys.exit(3) |" in out and "| dead-reckoning | ok |" in out
    assert (tmp_path / "out" / "table.md").read_text() == out


class ExitsWith(DeadReckoning):
    """Ends its first update with `exception` (a BaseException)."""

    exception: BaseException = SystemExit()

    def update(self, observations) -> None:
        raise self.exception


class Abort(BaseException):
    pass


@pytest.mark.parametrize("exception, reason", [(SystemExit(), "called sys.exit()"),
                                               (SystemExit("bye"), "called sys.exit('bye')"),
                                               (Abort("no more"), "Abort: no more")])
def test_any_base_exception_of_an_estimator_is_its_failure(exception, reason, monkeypatch):
    monkeypatch.setattr(ExitsWith, "exception", exception)
    assert run_one("x", ExitsWith, simulated(n_steps=3), progress="never").error == f"step 0: {reason}"


def test_a_keyboard_interrupt_is_the_users_while_nobody_took_ctrl_c_over(monkeypatch):
    monkeypatch.setattr(ExitsWith, "exception", KeyboardInterrupt())
    # as Python starts in a terminal (a shell's background job starts with SIGINT ignored)
    session = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):  # may be the user's Ctrl-C: it stops whatever runs
            run_one("x", ExitsWith, simulated(n_steps=3), progress="never")
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # as in a worker process (or taken over, as by main)
        assert run_one("x", ExitsWith, simulated(n_steps=3), progress="never").error == "step 0: KeyboardInterrupt"
    finally:
        signal.signal(signal.SIGINT, session)


@pytest.fixture
def guarded():
    """SIGINT and SIGTERM fail the test where the command does not take them (instead of ending
    the test session); the handlers of the session are back afterwards."""
    def guard(signum, frame):
        pytest.fail(f"{signal.Signals(signum).name} reached the handler outside the command")

    previous = {s: signal.signal(s, guard) for s in (signal.SIGINT, signal.SIGTERM)}
    yield guard
    for s, handler in previous.items():
        signal.signal(s, handler)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_to_any_command_is_one_line_and_128_plus_its_number(signum, guarded, monkeypatch, capsys):
    def signalled(args) -> int:
        os.kill(os.getpid(), signum)
        time.sleep(WAIT)  # the handler raises here
        pytest.fail("the signal did not stop the command")

    monkeypatch.setattr(run_command, "run", signalled)
    assert main(["run"]) == 128 + signum
    assert capsys.readouterr().err == f"vslam-bench: interrupted by {signal.Signals(signum).name}\n"
    assert all(signal.getsignal(s) is guarded for s in (signal.SIGINT, signal.SIGTERM))  # the handlers before are back


