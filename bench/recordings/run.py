"""The Rerun recording of one `vslam-bench run`: the data set's truth (where it has one) and
every estimator's path, pose covariances and final landmarks."""

from __future__ import annotations

from pathlib import Path

from bench.core.dataset import Dataset
from bench.core.runner import Benchmark
from bench.recordings.rerun import tracks_of, write_recording


def record_run(benchmark: Benchmark, dataset: Dataset, path: Path) -> Path:
    return write_recording(path, name=f"vslam-bench run {benchmark.stream_hash}", truth=dataset.truth,
                           landmarks_truth=dataset.landmarks_truth, walls=None, tracks=tracks_of(benchmark))
