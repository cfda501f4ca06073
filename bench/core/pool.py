"""Parallel processes for the benchmarks: a pool of fresh (spawned) workers with single-threaded
BLAS, shared by the stream build and the Monte Carlo runs."""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager

BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@contextmanager
def parallel_pool(workers: int, initializer: Callable[..., None] | None = None,
                  initargs: tuple = ()) -> Iterator[ProcessPoolExecutor]:
    """A pool of fresh processes with single-threaded BLAS: with one process per core, BLAS
    threads of their own only contend (measured: a Monte Carlo seed ran several times slower
    with two forked workers each spinning two OpenBLAS threads on this 2-core machine)."""
    saved = {k: os.environ.get(k) for k in BLAS_THREADS}
    os.environ.update({k: "1" for k in BLAS_THREADS})
    try:
        with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                 initializer=initializer, initargs=initargs) as pool:
            yield pool
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
