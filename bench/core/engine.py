"""Dask distributed, the engine of every command that runs many things at once (the estimator
runs of table2, sweep and the other Monte Carlo commands; navigate's drives; the observation
stream's chunks; the calibration's samples; the recording's frames).

An `Engine` is a Dask client: on a `LocalCluster` it starts itself, one single-threaded process
per CPU by default (single-threaded BLAS: two processes each spinning two OpenBLAS threads on a
2-core machine ran a seed several times slower), or on a cluster already running, named by its
scheduler's address (`--scheduler ADDRESS`, else the DASK_SCHEDULER_ADDRESS variable, Dask's own).
Everything a task needs travels with it (what many tasks take, e.g. a data set, is sent to
every worker once: `Shared`, `bench.core.held`; nothing is read from a disk the workers would
have to share), and everything it returns comes back to this process, which keeps the run cache.

What Dask does not do, this module adds:

- a time limit per task counted from the moment it starts on a worker (the worker says so
  through Dask's event log): past it, the task is cancelled and its worker killed, which Dask's
  nanny replaces; on a cluster not started here the worker is restarted through its nanny;
- every task's end as a `Finished` (its value, or why there is none: it raised, it ran past the
  time limit, every worker it was given died, which Dask retries `allowed-failures` times);
- an end at once when an exception (a signal's `Interrupted`) leaves the engine: the workers of
  a cluster started here are killed, not waited for; none outlives the command;
- workers that ignore Ctrl-C (a terminal sends it to every process of the group; what it ends
  is this process's decision) and stay quiet: Dask's own logging below errors is silenced.

`session` makes one engine the one every step of a command shares (its cluster starts at the
first step that needs one); outside a session, `lease` starts a cluster for one step. Each
engine keeps a `Ledger` of what it cost (results/perf_table2.md and results/engine.md quote it).
"""

from __future__ import annotations

import copy
import hashlib
import json
import logging
import os
import pickle
import queue
import re
import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from typing import Any, TypeVar

from bench.core.errors import BenchError

BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
SCHEDULER_VARIABLE = "DASK_SCHEDULER_ADDRESS"
LEDGER_VARIABLE = "VSLAM_BENCH_ENGINE_LEDGER"  # a file an engine appends its `Ledger` to, as a JSON line, as it closes
STARTED_TOPIC = "vslam-bench-started"  # the event a task logs as it starts (its time limit counts from there)
HELD_PREFIX = "vslam-bench-held-"  # the worker plugins holding `Shared` values
CONNECT_TIMEOUT = 10.0  # seconds to reach a scheduler named by its address
RESTART_TIMEOUT = 2.0  # seconds a nanny may take to restart a worker running a task past its limit
K = TypeVar("K")
# What a cluster started here changes in Dask's defaults, for its workers and its scheduler.
# A task is on a worker only while it runs (Dask's default queues a second one behind it): a
# worker's death then fails its running task alone, and a queued task's clock does not start
# early. The workers' statistical profiler (a stack sample every 10 ms, holding the GIL) and the
# event loops' 20 ms health tick made an EKF run 15-35 % slower in a worker than in a plain
# process (results/engine.md); nothing here reads the profiles, and a 1 s tick still finds a
# blocked loop.
LOCAL_CONFIG = {
    "distributed.scheduler.worker-saturation": 1.0,
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
}


class EngineError(BenchError):
    """The cluster cannot be used (its scheduler cannot be reached, it has no workers)."""


@dataclass(frozen=True)
class Finished:
    """How a task ended: its value, or why there is none (`failure`)."""

    value: Any = None
    failure: str | None = None


def _describe(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


def scheduler_address(address: str | None = None) -> str | None:
    """The scheduler to run on: `address`, else DASK_SCHEDULER_ADDRESS, else None (a
    LocalCluster started here)."""
    return address or os.environ.get(SCHEDULER_VARIABLE) or None


# -- the worker side --------------------------------------------------------------------------
def dask_setup(worker: Any) -> None:
    """Run by every worker of a cluster started here as it starts (Dask's preload): Ctrl-C is
    ignored (a worker restarted by its nanny did not inherit that), BLAS single-threaded."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    single_threaded()


def single_threaded() -> None:
    """BLAS single-threaded in this process (before numpy loads: this module does not load it)."""
    os.environ.update({k: "1" for k in BLAS_THREADS})


@dataclass(frozen=True)
class Shared:
    """A value many tasks take, by its token: `Engine.share` sent it to every worker once
    (`bench.core.held`), and a task's `Shared` argument is that value on the worker."""

    token: str

    def value(self) -> Any:
        from bench.core import held

        return held.value(self.token)


@dataclass(frozen=True)
class _Done:
    """A task's value and its account: the worker, when it was handed over (here), started
    and ended (there: one clock on a cluster started here) and the seconds it spent
    unpickling `Shared` arguments."""

    value: Any
    worker: str
    submitted: float
    started: float
    ended: float
    unpickling: float


def _call(function: Callable[..., Any], submitted: float, timed: bool, *args: Any) -> _Done:
    """`function(*args)` on a worker, its `Shared` arguments unpickled, having said that it
    starts (key, worker, process) if it is `timed` (its time limit counts from there; each such
    event costs the scheduler and this process a message); `submitted`: when it was handed over
    (this machine's clock)."""
    from distributed import get_worker

    started = time.time()
    worker = get_worker()
    if timed:
        worker.log_event(STARTED_TOPIC, {"key": worker.get_current_task(), "worker": worker.address,
                                         "pid": os.getpid()})
    values = [a.value() if isinstance(a, Shared) else a for a in args]
    unpickled = time.time()
    value = function(*values)
    return _Done(value, worker.address, submitted, started, time.time(), unpickled - started)


@dataclass
class Ledger:
    """What the engine cost, in seconds: starting (or reaching) the cluster, pickling shared
    values and handing tasks over here, the workers' unpickling, and their idle time between
    two tasks (from the end of one, or the next's hand-over if later, to the next's start: a
    task was waiting, the worker had none; the clocks of a cluster started here); and the
    tasks' own time."""

    starting: float = 0.0
    handing_over: float = 0.0
    unpickling: float = 0.0
    idle: float = 0.0
    working: float = 0.0
    tasks: int = 0
    workers: int = 0

    def add(self, done: Sequence[_Done]) -> None:
        """Account for one batch of tasks."""
        by_worker: dict[str, list[_Done]] = {}
        for d in done:
            by_worker.setdefault(d.worker, []).append(d)
            self.unpickling += d.unpickling
            self.working += d.ended - d.started - d.unpickling
        for tasks in by_worker.values():
            tasks.sort(key=lambda d: d.started)
            self.idle += sum(max(0.0, b.started - max(a.ended, b.submitted)) for a, b in zip(tasks, tasks[1:]))
        self.tasks += len(done)

    @property
    def cost(self) -> float:
        """The wall seconds the engine added: what this process did, plus the workers' share
        of theirs."""
        return self.starting + self.handing_over + (self.unpickling + self.idle) / max(1, self.workers)


# -- the client side --------------------------------------------------------------------------
@contextmanager
def _ctrl_c_ignored_by_children() -> Iterator[None]:
    """Processes started inside ignore SIGINT from their first instruction (an ignored signal
    stays ignored across exec), so a Ctrl-C of the terminal, sent to every process of the
    group, never prints a worker's traceback, not even while it starts. Meanwhile SIGINT is
    blocked here, not ignored: one arriving now is delivered to this process afterwards."""
    if threading.current_thread() is not threading.main_thread():  # signal.signal needs it
        yield
        return
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    handler = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler if handler is None else handler)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


class _Deaths(logging.Handler):
    """How the worker processes of a cluster started here ended, by process id, as their
    nannies (in this process) log it: "Worker process 123 exited with status 5"."""

    PATTERN = re.compile(r"Worker process (\d+) (exited with status (-?\d+)|was killed by signal (\d+))")

    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.ends: dict[int, str] = {}

    def emit(self, record: logging.LogRecord) -> None:
        said = self.PATTERN.search(record.getMessage())
        if said is not None:
            pid, _, code, signum = said.groups()
            self.ends[int(pid)] = (f"exited with code {code}" if code is not None
                                   else f"was killed by {signal.Signals(int(signum)).name}")

    def of(self, pid: int, wait: float = 1.0) -> str | None:
        """How process `pid` ended, waiting up to `wait` s for its nanny to notice."""
        deadline = time.monotonic() + wait
        while pid not in self.ends and time.monotonic() < deadline:
            time.sleep(0.02)
        return self.ends.get(pid)


class _SaidInTheRow(logging.Filter):
    """Drops the scheduler's error for a task whose every worker died: its failure row says so."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "workers died while trying to run it" not in record.getMessage()


_SAID_IN_THE_ROW = _SaidInTheRow()


def _quiet() -> None:
    """Dask's logging in this process: errors only (its warnings of cancelled tasks and
    restarted workers are this module's doing, and what went wrong is in the failure rows)."""
    logging.getLogger("distributed").setLevel(logging.ERROR)
    logging.getLogger("distributed.scheduler").addFilter(_SAID_IN_THE_ROW)  # once: a filter is a set member


class Engine:
    """A Dask client on the cluster at `address` or on a LocalCluster of `workers` processes
    started here (at the first use; None: one per CPU). Use it as a context: leaving it closes
    the client, and a cluster started here is ended, its workers killed if an exception leaves."""

    def __init__(self, address: str | None = None, workers: int | None = None) -> None:
        if workers is not None and workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.address, self.workers = address, workers
        self._client: Any = None
        self._cluster: Any = None
        self._started: dict[str, tuple[float, str, int]] = {}  # key -> (when, worker, pid) as it started
        self._pids: dict[str, int] = {}  # key -> the process it last started in
        self._deaths = _Deaths()
        self._lock = threading.Lock()
        self.ledger = Ledger()
        self._held: set[str] = set()  # the tokens of the values the workers hold
        self.in_process = True  # whether one worker's work without a time limit is done here (`inline`)

    # -- life --------------------------------------------------------------------------------
    @property
    def local(self) -> bool:
        """Whether the workers are processes started here (a LocalCluster)."""
        return self.address is None

    @property
    def client(self) -> Any:
        if self._client is None:
            self._start()
        return self._client

    def _start(self) -> None:
        import dask
        from distributed import Client, LocalCluster

        _quiet()
        start = time.perf_counter()
        if self.address is not None:
            try:
                self._client = Client(self.address, timeout=CONNECT_TIMEOUT)
            except OSError as exc:
                raise EngineError(f"cannot reach the Dask scheduler at {self.address} (--scheduler or "
                                  f"{SCHEDULER_VARIABLE}): {exc}") from None
        else:
            nannies = logging.getLogger("distributed.nanny")
            nannies.addHandler(self._deaths)
            nannies.setLevel(logging.INFO)
            with _ctrl_c_ignored_by_children(), dask.config.set(LOCAL_CONFIG):
                self._cluster = LocalCluster(
                    n_workers=self.workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                    # no dashboard; the scheduler's own HTTP server (health, metrics) on a free port,
                    # not Dask's 8787, which a second command at the same time would find taken
                    dashboard_address=None, scheduler_kwargs={"dashboard_address": ":0"},
                    silence_logs=logging.ERROR, preload=[__name__],
                    # a copy: each nanny keeps this process's config by reference, undone when the
                    # block ends, and a worker it restarts later would start with Dask's defaults
                    config=copy.deepcopy(dask.config.config),
                    env={k: "1" for k in BLAS_THREADS})
            self._client = Client(self._cluster)
        self._client.subscribe_topic(STARTED_TOPIC, self._on_start)
        self.ledger.starting += time.perf_counter() - start
        self.ledger.workers = self._threads()

    def _threads(self) -> int:
        """The worker threads of the cluster (one per worker process started here)."""
        return sum(w["nthreads"] for w in self._client.scheduler_info()["workers"].values())

    def _on_start(self, event: tuple[float, dict]) -> None:
        _, said = event
        with self._lock:
            self._started[said["key"]] = (time.monotonic(), said["worker"], said["pid"])
            self._pids[said["key"]] = said["pid"]

    def grow(self, workers: int) -> None:
        """At least `workers` workers in a cluster started here (one on a cluster elsewhere is
        what it is)."""
        if self._cluster is not None and workers > len(self._cluster.workers):
            start = time.perf_counter()
            self._cluster.scale(workers)
            self._client.wait_for_workers(workers)
            self.ledger.starting += time.perf_counter() - start
            self.ledger.workers = self._threads()
        elif self._cluster is None and self.local:
            self.workers = max(self.workers or 0, workers)

    @staticmethod
    def _kill_local_workers(cluster: Any) -> None:
        """Kill the worker processes of the cluster started here (their nannies are in this
        process and end with the cluster)."""
        for nanny in list(cluster.workers.values()):
            pid = getattr(nanny, "pid", None)
            if pid is not None:
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass

    def close(self, now: bool = False) -> None:
        """Close the client; end a cluster started here (`now`: its workers killed first)."""
        if self._client is None:
            return
        if os.environ.get(LEDGER_VARIABLE):
            with open(os.environ[LEDGER_VARIABLE], "a") as ledger:
                ledger.write(json.dumps({**asdict(self.ledger), "cost": self.ledger.cost}) + "\n")
        client, cluster, self._client, self._cluster = self._client, self._cluster, None, None
        if now and cluster is not None:
            self._kill_local_workers(cluster)
        try:
            client.close()
        finally:
            if cluster is not None:
                cluster.close()
                logging.getLogger("distributed.nanny").removeHandler(self._deaths)

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, kind: type[BaseException] | None, *rest: object) -> None:
        self.close(now=kind is not None)

    # -- work --------------------------------------------------------------------------------
    def map(self, function: Callable[..., Any], *iterables: Iterable[Any], shared: Any = None) -> Iterator[Any]:
        """`function(*args)` for the arguments of `iterables` taken together, as `map` does,
        run by the workers; the values in order, the first exception raised here. `shared` (not
        None): passed as the first argument of every call, sent to the cluster once. Some calls
        per worker run ahead of the one awaited (the workers keep working while the values are
        used here), and no more: values not yet taken stay few."""
        client = self.client
        first = () if shared is None else (self.share(shared),)
        calls = iter(zip(*iterables))
        ahead = 16 * max(1, self._threads())
        futures: deque[Any] = deque()
        done: list[_Done] = []
        try:
            while True:
                while len(futures) < ahead and (args := next(calls, None)) is not None:
                    futures.append(self._submit(function, (*first, *args)))
                if not futures:
                    return
                done.append(futures.popleft().result())
                yield done[-1].value
        finally:
            client.cancel(list(futures), force=True)
            self.ledger.add(done)
            self.release(first)

    def share(self, value: Any) -> Shared:
        """`value` sent to every worker once (a worker joining later gets it too), as the
        `Shared` to hand to tasks in its place; `release` frees it."""
        from bench.core.held import Holding

        start = time.perf_counter()
        data = pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
        token = hashlib.blake2b(data, digest_size=16).hexdigest()
        if token not in self._held:
            self.client.register_plugin(Holding(token, data), name=f"{HELD_PREFIX}{token}")
            self._held.add(token)
        self.ledger.handing_over += time.perf_counter() - start
        return Shared(token)

    def release(self, shared: Iterable[Shared]) -> None:
        """The workers hold these values no more."""
        for s in shared:
            if s.token in self._held:
                self._held.discard(s.token)
                try:
                    self.client.unregister_worker_plugin(f"{HELD_PREFIX}{s.token}")
                except OSError:  # Dask's CommClosedError: seen under load just after workers were killed past
                    pass  # their time limit; the work is done, and the value goes with the cluster

    def _submit(self, function: Callable[..., Any], args: tuple, timed: bool = False) -> Any:
        start = time.perf_counter()
        future = self.client.submit(_call, function, time.time(), timed, *args, pure=False)
        self.ledger.handing_over += time.perf_counter() - start
        return future

    def run(self, function: Callable[..., Any], tasks: Iterable[tuple[K, tuple]], timeout: float | None = None
            ) -> Iterator[tuple[K, Finished]]:
        """`function(*args)` for every (label, args) of `tasks` (a `Shared` among the args is its
        value on the worker), each label with how its task ended, in the order
        they end. A task running longer than `timeout` seconds (None: no limit) is cancelled
        and its worker killed."""
        # Each future says it ended through a queue (waiting on every running future at each end
        # cost this process time quadratic in their number: 5 s of a 510-run sweep)
        ends: queue.SimpleQueue[Any] = queue.SimpleQueue()
        running: dict[Any, K] = {}
        for label, args in tasks:  # the cluster starts with the first
            future = self._submit(function, args, timed=timeout is not None)
            running[future] = label
            future.add_done_callback(ends.put)
        done: list[_Done] = []
        try:
            while running:
                try:
                    ended = [ends.get(timeout=self._poll(running, timeout))]
                except queue.Empty:
                    ended = []
                for future in ended:
                    if future not in running:  # cancelled here past its time limit: its row is made
                        continue
                    end = self._ended(future)
                    if isinstance(end.value, _Done):
                        done.append(end.value)
                        end = Finished(end.value.value)
                    yield running.pop(future), end
                for future in self._overdue(running, timeout):
                    yield running.pop(future), Finished(failure=self._kill(future, timeout))
        finally:
            if running:
                self._client.cancel(list(running), force=True)
            self.ledger.add(done)

    def _poll(self, running: dict[Any, Any], timeout: float | None) -> float | None:
        """How long to wait for an end before looking at the clocks (None: no limit to watch)."""
        if timeout is None:
            return None
        keys = {f.key for f in running}
        with self._lock:
            for key in [k for k in self._started if k not in keys]:  # ended before it said it started
                del self._started[key]
            starts = [when for when, _, _ in self._started.values()]
        return max(0.05, min([timeout / 4, 1.0] + [when + timeout - time.monotonic() for when in starts]))

    def _overdue(self, running: dict[Any, Any], timeout: float | None) -> list[Any]:
        if timeout is None:
            return []
        now = time.monotonic()
        with self._lock:
            return [f for f in running if f.key in self._started and now - self._started[f.key][0] >= timeout]

    def _ended(self, future: Any) -> Finished:
        from distributed import KilledWorker

        with self._lock:
            self._started.pop(future.key, None)
            pid = self._pids.pop(future.key, None)
        if future.status == "cancelled":  # by the scheduler: its client's connection was lost
            return Finished(failure="cancelled by the Dask scheduler")
        if future.status == "finished":
            try:
                return Finished(future.result())
            except Exception as exc:  # its value cannot be read back here
                return Finished(failure=f"cannot send its result back: {_describe(exc)}")
        exc = future.exception()
        if isinstance(exc, KilledWorker):
            pid = getattr(exc.last_worker, "pid", None) or pid  # its start may have died unsaid
            end = None if pid is None or not self.local else self._deaths.of(pid)
            return Finished(failure=f"its worker process {end or 'died'} (each of the {exc.allowed_failures + 1} "
                                    "times it ran: a crash, or the process killed from outside)")
        return Finished(failure=f"worker: {_describe(exc)}")

    def _kill(self, future: Any, timeout: float) -> str:
        """Cancel `future`, past its time limit, and end the worker running it; why it failed."""
        with self._lock:
            _, worker, pid = self._started.pop(future.key)
        self._client.cancel([future], force=True)
        failure = f"timed out after {timeout:g} s (killed)"
        if self.local:
            try:
                os.kill(pid, signal.SIGKILL)  # its nanny starts another
            except ProcessLookupError:
                pass
            return failure
        try:
            self._client.restart_workers([worker], timeout=RESTART_TIMEOUT)
        except Exception as exc:
            return f"timed out after {timeout:g} s (cancelled; its worker {worker} could not be restarted: " \
                   f"{_describe(exc)}, and may still be running it)"
        return failure


# -- one engine per command --------------------------------------------------------------------
_SESSION: list[Engine] = []


@contextmanager
def session(address: str | None = None, in_process: bool = True) -> Iterator[Engine]:
    """Inside, every `lease` gets this engine: on the cluster at `address` (else
    DASK_SCHEDULER_ADDRESS), or on one LocalCluster started by the first lease. `in_process`
    False: even one worker's work goes to the cluster (a benchmark of the engine)."""
    with Engine(scheduler_address(address)) as engine:
        engine.in_process = in_process
        _SESSION.append(engine)
        try:
            yield engine
        finally:
            _SESSION.remove(engine)


def remote() -> bool:
    """Whether work goes to a cluster, whatever its size: one named by its address, or the
    session's when it keeps no work in this process."""
    if _SESSION:
        return not (_SESSION[-1].local and _SESSION[-1].in_process)
    return scheduler_address() is not None


def inline(workers: int, timeout: float | None = None) -> bool:
    """Whether work for `workers` workers is done here, in this process: one worker, no time
    limit (which needs a process to kill) and no cluster named."""
    return workers <= 1 and timeout is None and not remote()


@contextmanager
def lease(workers: int) -> Iterator[Engine]:
    """The session's engine (at least `workers` workers if its cluster is started here), or,
    outside a session, one for this block alone."""
    if _SESSION:
        engine = _SESSION[-1]
        engine.grow(workers)
        yield engine
        return
    with Engine(scheduler_address(), workers) as engine:
        yield engine
