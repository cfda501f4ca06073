"""Dask as the engine (issue 13): the same numbers in this process, on a LocalCluster started by
the command and on a cluster named by its scheduler's address; a worker process killed in the
middle of a sweep costs nothing (its runs are retried, the table equals the uninterrupted one);
values shared by many tasks are unpickled once per worker; a scheduler that cannot be reached is
a one-line error naming it."""

from __future__ import annotations

import json
import os
import shutil
import signal
import threading
import time
from pathlib import Path

import pytest
from conftest import stream_cache
from plugin_support import install_misbehaving, worker_processes

from bench.cli.main import main
from bench.core import engine
from bench.core.engine import Engine, SCHEDULER_VARIABLE, Shared

STEPS = 30
WAIT = 60.0


def numbers(value):
    """`value` (parsed JSON) without what may differ between two runs of the same command:
    seconds, the command line, the machine."""
    if isinstance(value, dict):
        return {k: numbers(v) for k, v in value.items()
                if "second" not in k and k not in ("command", "machine")}
    if isinstance(value, list):
        return [numbers(v) for v in value]
    return value


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    return stream_cache(tmp_path_factory.mktemp("cache"), STEPS)


@pytest.fixture(scope="module")
def slow_site(tmp_path_factory) -> Path:
    return install_misbehaving(tmp_path_factory.mktemp("misbehaving"))


def table2(cache: Path, out: Path, *options: str) -> dict:
    code = main(["table2", "--steps", str(STEPS), "--seeds", "2", "--estimator", "ekf", "--estimator", "isam2",
                 "--no-victoria", "--no-rerun", "--recompute", "--cache", str(cache), "--out", str(out), *options])
    assert code == 0
    return numbers(json.loads((out / "table2.json").read_text()))


def test_table2_has_the_same_numbers_in_this_process_on_a_local_cluster_and_on_a_named_one(
        cache, tmp_path, monkeypatch):
    here = table2(cache, tmp_path / "here", "--workers", "1")
    assert table2(cache, tmp_path / "local", "--workers", "2") == here
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster:
        assert table2(cache, tmp_path / "named", "--scheduler", cluster.scheduler_address) == here
        monkeypatch.setenv(SCHEDULER_VARIABLE, cluster.scheduler_address)
        assert table2(cache, tmp_path / "from-env", "--workers", "1") == here  # never inline on a named cluster
    assert here["simulated"]["rows"][0]["rmse_mean"] > 0


def test_a_worker_killed_in_the_middle_of_a_sweep_costs_nothing(cache, slow_site, tmp_path, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(slow_site))  # the slow plug-in, here and in the workers
    command = ["sweep", "--lights", "1", "--steps", str(STEPS), "--seeds", "2", "--estimator", "slow",
               "--estimator", "ekf", "--workers", "2"]

    def sweep(name: str, kill: bool) -> dict:
        runs = tmp_path / name
        shutil.copytree(cache / "streams", runs / "streams")
        killed = []

        def killer() -> None:  # one worker, once the first run is in the cache and others still run
            deadline = time.monotonic() + WAIT
            while not list((runs / "runs").glob("*.npz")) and time.monotonic() < deadline:
                time.sleep(0.02)
            workers = worker_processes(os.getpid())
            if workers:
                workers[0].send_signal(signal.SIGKILL)
                killed.append(workers[0].pid)

        thread = threading.Thread(target=killer) if kill else None
        if thread:
            thread.start()
        code = main([*command, "--cache", str(runs), "--out", str(runs / "out")])
        if thread:
            thread.join()
            assert killed, "no worker to kill"
        assert code == 0, capsys.readouterr().err
        return numbers(json.loads((runs / "out" / "light_ablation.json").read_text()))

    whole = sweep("whole", kill=False)
    assert sweep("killed", kill=True) == whole
    assert all(not row["failures"] for cell in whole["cells"] for row in cell["rows"])


def _pid_and_id(value: object, _: int) -> tuple[int, int]:
    return os.getpid(), id(value)


def test_a_shared_value_is_unpickled_once_per_worker():
    with Engine(workers=2) as cluster:
        seen = list(cluster.map(_pid_and_id, range(40), shared=list(range(100_000))))
    by_worker: dict[int, set[int]] = {}
    for pid, ident in seen:
        by_worker.setdefault(pid, set()).add(ident)
    assert len(seen) == 40 and all(len(ids) == 1 for ids in by_worker.values())


def _worker_config(_: int) -> dict:
    import dask

    return {key: dask.config.get(key) for key in engine.LOCAL_CONFIG}


def test_the_workers_of_a_cluster_started_here_run_without_the_profiler_and_its_ticks():
    """What slowed a run in a worker by 15-35 % against a plain process is off in every worker,
    a restarted one too."""
    with Engine(workers=1) as cluster:
        assert list(cluster.map(_worker_config, range(1))) == [engine.LOCAL_CONFIG]
        os.kill(next(iter(cluster._cluster.workers.values())).pid, signal.SIGKILL)
        assert list(cluster.map(_worker_config, range(1))) == [engine.LOCAL_CONFIG]
        assert engine.LOCAL_CONFIG["distributed.worker.profile.enabled"] is False


def _square_or_fail(x: int) -> int:
    if x == 3:
        raise ValueError("three")
    return x * x


def test_map_keeps_the_order_and_raises_the_first_error_here():
    with Engine(workers=2) as cluster:
        assert list(cluster.map(_square_or_fail, range(3))) == [0, 1, 4]
        with pytest.raises(ValueError, match="three"):
            list(cluster.map(_square_or_fail, range(6)))


def test_run_says_how_each_task_ended():
    with Engine(workers=2) as cluster:
        ended = dict(cluster.run(_square_or_fail, [(x, (x,)) for x in range(5)]))
    assert {x: e.value for x, e in ended.items() if e.failure is None} == {0: 0, 1: 1, 2: 4, 4: 16}
    assert ended[3].failure == "worker: ValueError: three"


def test_a_scheduler_that_cannot_be_reached_is_a_one_line_error(cache, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(engine, "CONNECT_TIMEOUT", 1.0)
    code = main(["table2", "--steps", str(STEPS), "--seeds", "1", "--estimator", "ekf", "--no-victoria",
                 "--no-rerun", "--recompute", "--scheduler", "tcp://127.0.0.1:9", "--cache", str(cache),
                 "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.splitlines()[-1].startswith("vslam-bench: error: cannot reach the Dask scheduler at tcp://127.0.0.1:9")
    assert "Traceback" not in err


def test_work_is_done_here_only_with_one_worker_no_limit_and_no_cluster_named(monkeypatch):
    monkeypatch.delenv(SCHEDULER_VARIABLE, raising=False)
    assert engine.inline(1) and not engine.inline(2) and not engine.inline(1, timeout=5.0)
    monkeypatch.setenv(SCHEDULER_VARIABLE, "tcp://10.0.0.5:8786")
    assert not engine.inline(1)


def test_the_ledger_counts_idle_time_between_the_tasks_of_one_worker_only():
    from bench.core.engine import Ledger, _Done

    ledger = Ledger(starting=1.0, handing_over=0.5, workers=2)
    ledger.add([_Done(None, "a", 0.0, 0.0, 2.0, 0.25), _Done(None, "a", 0.0, 2.5, 4.0, 0.0),  # a: idle 0.5 s
                _Done(None, "a", 4.75, 5.0, 6.0, 0.0),  # handed over 0.75 s after a's task ended: 0.25 s idle
                _Done(None, "b", 0.0, 0.1, 5.0, 0.25)])  # b: one task, no gap
    assert ledger.tasks == 4 and ledger.idle == pytest.approx(0.75) and ledger.unpickling == pytest.approx(0.5)
    assert ledger.working == pytest.approx(2.0 - 0.25 + 1.5 + 1.0 + 4.9 - 0.25)
    assert ledger.cost == pytest.approx(1.0 + 0.5 + (0.5 + 0.75) / 2)


def test_a_command_writes_its_engines_ledger_where_the_variable_says(cache, tmp_path, monkeypatch):
    path = tmp_path / "ledger.jsonl"
    monkeypatch.setenv(engine.LEDGER_VARIABLE, str(path))
    table2(cache, tmp_path / "out", "--workers", "2")
    (line,) = path.read_text().splitlines()
    said = json.loads(line)
    assert said["tasks"] == 4 and said["workers"] == 2  # two seeds of two estimators, the stream cached
    assert said["working"] > 0 and said["starting"] > 0 and said["cost"] >= said["starting"]


def test_perf_engine_times_the_same_sweep_on_one_worker_and_on_two():
    from bench.experiments.perf_engine import run_perf_engine
    from bench.reports.perf_engine import markdown

    result = run_perf_engine(("ekf",), (1.0,), seeds=2, steps=STEPS, repeats=2)
    assert [(t.repeat, t.workers, t.runs, t.failed) for t in result.timings] == [
        (0, 1, 4, 0), (0, 2, 4, 0), (1, 1, 4, 0), (1, 2, 4, 0)]  # the worker counts take turns
    assert all(t.ledger.tasks == 4 and t.ledger.workers == t.workers for t in result.timings)  # on the cluster
    rates = sorted(t.per_minute for t in result.of(2))
    assert result.rate(2) == pytest.approx(sum(rates) / 2)  # the median of two
    assert result.efficiency(2) == pytest.approx(result.rate(2) / (2 * result.rate(1)))
    text = markdown(result, "vslam-bench perf-engine")
    assert "| 2 | 4 | 2 |" in text and "| 4 | 2 | 4 | 0 |" in text  # the summary row, the fourth sweep's
    assert "Target: scaling efficiency >= 90% at 2 workers" in text
    assert [(p.repeat, p.workers, p.runs) for p in result.plain] == [(0, 1, 4), (0, 2, 4), (1, 1, 4), (1, 2, 4)]
    assert result.plain_efficiency(2) == pytest.approx(result.plain_rate(2) / (2 * result.plain_rate(1)))
    assert "what this machine itself allows two processes at once" in text and "| 2 | 2 | 4 |" in text
    with pytest.raises(ValueError, match="must start with 1"):
        run_perf_engine(("ekf",), (1.0,), seeds=1, steps=STEPS, workers=(2,))
    with pytest.raises(ValueError, match="repeats must be >= 1"):
        run_perf_engine(("ekf",), (1.0,), seeds=1, steps=STEPS, repeats=0)


def _held_count() -> int:
    from bench.core import held

    return len(held.HELD)


def test_a_shared_value_reaches_a_worker_started_later_and_is_released_after():
    with Engine(workers=1) as cluster:
        shared = cluster.share(list(range(1000)))
        cluster.grow(2)  # a worker joining after the value was shared
        assert set(cluster.client.run(_held_count).values()) == {1}
        ends = dict(cluster.run(_pid_and_id, [(i, (shared, i)) for i in range(8)]))
        assert all(e.failure is None for e in ends.values())
        cluster.release([shared])
        assert set(cluster.client.run(_held_count).values()) == {0}


def test_two_commands_at_once_start_their_clusters_without_a_warning():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # Dask warns when its port 8787 is taken by another cluster
        with Engine(workers=1) as first, Engine(workers=1) as second:
            assert first.client.scheduler.address != second.client.scheduler.address


def test_a_value_whose_release_the_scheduler_cannot_confirm_is_let_go_and_the_command_goes_on():
    from distributed.comm.core import CommClosedError

    class Closed:
        def unregister_worker_plugin(self, name: str) -> None:
            raise CommClosedError("in <TCP (closed) ConnectionPool.unregister_worker_plugin>: Stream is closed")

    engine = Engine()
    engine._client, engine._held = Closed(), {"abc"}
    engine.release([Shared("abc")])
    assert engine._held == set()
    engine._client = None  # nothing to close
