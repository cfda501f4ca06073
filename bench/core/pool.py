"""Parallel processes for the benchmarks, every one a fresh (spawned) worker with single-threaded
BLAS that ignores Ctrl-C from birth (what a signal ends is the parent's decision, and it ends its
workers itself), in two kinds of pool:

- `parallel_pool`, a `concurrent.futures` pool for work that ends by itself (the stream build,
  the recording's frames, the closed-loop drives, the calibration's samples);
- `WorkerPool`, for estimator runs: each worker runs one task at a time and answers through a
  pipe of its own, so that a task past its time limit is ended by killing its worker (which
  `concurrent.futures` cannot do: it neither cancels a running task nor survives a killed
  worker) and a worker that dies fails its own task only.

Both end their workers at once, queued work cancelled, when an exception (a signal turned into
one, a Ctrl-C) leaves them: nothing is waited for, no worker outlives the pool.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from multiprocessing.context import SpawnContext, SpawnProcess
from multiprocessing.process import BaseProcess
from typing import Any, TypeVar

BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
STOP_WAIT = 5.0  # seconds a worker asked to stop may take before it is killed
T = TypeVar("T", bound=tuple)


@contextmanager
def _single_threaded_blas() -> Iterator[None]:
    """BLAS of one thread in the processes started inside: with one process per core, BLAS
    threads of their own only contend (measured: a Monte Carlo seed ran several times slower
    with two forked workers each spinning two OpenBLAS threads on this 2-core machine)."""
    saved = {k: os.environ.get(k) for k in BLAS_THREADS}
    os.environ.update({k: "1" for k in BLAS_THREADS})
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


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


class _WorkerProcess(SpawnProcess):
    """A spawned process started with single-threaded BLAS, ignoring Ctrl-C."""

    def start(self) -> None:
        with _single_threaded_blas(), _ctrl_c_ignored_by_children():
            super().start()


class _WorkerContext(SpawnContext):
    Process = _WorkerProcess


_CONTEXT = _WorkerContext()


def _end(process: BaseProcess) -> None:
    """Kill `process` if it runs and reap it."""
    if process.pid is None:  # never started
        return
    if process.is_alive():
        process.kill()
    process.join()


def _end_now(pool: ProcessPoolExecutor) -> None:
    """Cancel the queued work and kill the workers instead of waiting for what they run
    (Python 3.14's `kill_workers`; before it, from the executor's own table of processes)."""
    kill_workers = getattr(pool, "kill_workers", None)
    if kill_workers is not None:
        kill_workers()
        return
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        _end(process)


@contextmanager
def parallel_pool(workers: int, initializer: Callable[..., None] | None = None,
                  initargs: tuple = ()) -> Iterator[ProcessPoolExecutor]:
    """A pool of `workers` fresh processes (see the module docstring) that waits for its work
    when the block ends normally and kills its workers when an exception ends it."""
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=_CONTEXT, initializer=initializer,
                               initargs=initargs)
    try:
        yield pool
    except BaseException:
        _end_now(pool)
        raise
    finally:
        pool.shutdown()


# -- a pool whose tasks can be killed ---------------------------------------------------------
_STARTED, _DONE, _RAISED = "started", "done", "raised"


def _describe(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


def _serve(conn: Connection, function: Callable[..., Any], initializer: Callable[..., None] | None,
           initargs: tuple) -> None:
    """A worker's life: run `function(*args)` for every args tuple received until None or the
    parent's end; say when each task starts (its time limit counts from there) and send its
    value, or what it raised (anything, SystemExit included: the worker serves on)."""
    if initializer is not None:
        initializer(*initargs)
    while True:
        try:
            args = conn.recv()
        except (EOFError, OSError):  # the parent has gone
            return
        if args is None:
            return
        try:
            conn.send((_STARTED,))
            try:
                reply = (_DONE, function(*args))
            except BaseException as exc:
                reply = (_RAISED, _describe(exc))
            try:
                conn.send(reply)
            except Exception as exc:  # the value cannot be pickled
                conn.send((_RAISED, f"cannot send its result back: {_describe(exc)}"))
        except OSError:  # the parent has gone
            return


@dataclass(frozen=True)
class Finished:
    """How a task ended: its value, or why there is none (`failure`: it raised, it ran past the
    time limit, its worker died)."""

    value: Any = None
    failure: str | None = None


@dataclass(eq=False)
class _Worker:
    """A worker process, its end of the pipe and the task it runs (None: idle)."""

    process: BaseProcess
    conn: Connection
    task: tuple | None = None
    deadline: float | None = None  # when its task is past the time limit (from its start)


def _death(process: BaseProcess) -> str:
    process.join()
    code = process.exitcode
    if code is not None and code < 0:
        return f"its worker process was killed by {signal.Signals(-code).name}"
    return f"its worker process exited with code {code}"


class WorkerPool:
    """At most `workers` spawned processes, each calling `function` on one task (a tuple of its
    arguments) at a time; `initializer(*initargs)` runs once in each. A task running longer than
    `timeout` seconds (None: no limit) is ended by killing its worker; a killed or dead worker is
    replaced for the tasks still to come. Use it as a context: leaving it ends every worker,
    killing those still busy (an exception leaves them busy)."""

    def __init__(self, workers: int, function: Callable[..., Any], initializer: Callable[..., None] | None = None,
                 initargs: tuple = (), timeout: float | None = None) -> None:
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.size, self.function, self.initializer, self.initargs = workers, function, initializer, initargs
        self.timeout = timeout
        self._workers: list[_Worker] = []

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc_info: object) -> None:
        for worker in self._workers:
            if worker.task is None and worker.process.is_alive():
                try:
                    worker.conn.send(None)
                except OSError:
                    pass
        stop_by = time.monotonic() + STOP_WAIT
        for worker in self._workers:
            if worker.task is None:
                worker.process.join(max(0.0, stop_by - time.monotonic()))
            _end(worker.process)
            worker.conn.close()
        self._workers.clear()

    def _spawn(self) -> _Worker:
        mine, theirs = _CONTEXT.Pipe()
        process = _CONTEXT.Process(target=_serve, args=(theirs, self.function, self.initializer, self.initargs))
        worker = _Worker(process, mine)
        self._workers.append(worker)  # before it starts: an exception meanwhile still ends it
        process.start()
        theirs.close()
        return worker

    def _retire(self, worker: _Worker) -> None:
        _end(worker.process)
        worker.conn.close()
        self._workers.remove(worker)

    def _idle(self) -> _Worker | None:
        """An idle live worker, a new one if there is room, else None."""
        for worker in list(self._workers):
            if worker.task is None:
                if worker.process.is_alive():
                    return worker
                self._retire(worker)
        return self._spawn() if len(self._workers) < self.size else None

    def run(self, tasks: Iterable[T]) -> Iterator[tuple[T, Finished]]:
        """Each task with how it ended, in the order they end."""
        queue = deque(tasks)
        while queue or any(w.task is not None for w in self._workers):
            while queue and (worker := self._idle()) is not None:
                task = queue.popleft()
                try:
                    worker.conn.send(task)
                except OSError:  # it died idle: its death is seen below
                    pass
                except Exception as exc:  # the task cannot be pickled: nothing was sent
                    yield task, Finished(failure=f"cannot be sent to a worker: {_describe(exc)}")
                    continue
                worker.task, worker.deadline = task, None
            busy = [w for w in self._workers if w.task is not None]
            if not busy:
                continue
            deadlines = [w.deadline for w in busy if w.deadline is not None]
            wait([o for w in busy for o in (w.conn, w.process.sentinel)],
                 None if not deadlines else max(0.0, min(deadlines) - time.monotonic()))
            for worker in busy:
                ended = self._check(worker)
                if ended is not None:
                    task, worker.task = worker.task, None
                    yield task, ended

    def _check(self, worker: _Worker) -> Finished | None:
        """How `worker`'s task ended, if it has; reads what it said, kills it past its deadline."""
        try:
            while worker.conn.poll():
                message = worker.conn.recv()
                if message[0] == _STARTED:
                    worker.deadline = None if self.timeout is None else time.monotonic() + self.timeout
                elif message[0] == _DONE:
                    return Finished(message[1])
                else:
                    return Finished(failure=f"worker: {message[1]}")
        except (EOFError, OSError):  # died while talking: the sentinel says how
            pass
        if not worker.process.is_alive():
            failure = _death(worker.process)
            self._retire(worker)
            return Finished(failure=failure)
        if worker.deadline is not None and time.monotonic() >= worker.deadline:
            self._retire(worker)
            return Finished(failure=f"timed out after {self.timeout:g} s (killed)")
        return None
