"""How long the paper's EKF takes on the full Victoria Park run (target: <= 2 s).

`python -m bench.ekf_timing [--repeats N]` loads the data set once, times complete runs
(reset, every predict and update) and writes results/ekf_timing.md with the median, the
machine and the command. Loading the file is not timed.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from bench.datasets import Dataset, load
from estimators import create

OUT = Path("results/ekf_timing.md")


def timed_run(data: Dataset) -> tuple[float, object]:
    """Seconds for one complete EKF run over `data`, and the estimator after it."""
    start = time.perf_counter()
    ekf = create("ekf")
    ekf.reset(data.prior_pose, data.prior_cov)
    ekf.update(data.initial_observations)
    for step in data.steps:
        ekf.predict(step.odometry)
        ekf.update(step.observations)
    return time.perf_counter() - start, ekf


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args(argv)
    data = load("victoria-park")
    runs = [timed_run(data) for _ in range(args.repeats)]
    seconds = sorted(s for s, _ in runs)
    ekf = runs[-1][1]
    median = statistics.median(seconds)
    mean, _ = ekf.pose()
    lines = [
        "# EKF-SLAM on Victoria Park: run time",
        "",
        f"Command: `python -m bench.ekf_timing --repeats {args.repeats}`",
        f"Machine: {platform.platform()}, {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} CPUs (shared), Python {platform.python_version()}, numpy {np.__version__}",
        f"Data: {data.name}, stream {data.stream_hash()}, {len(data.steps)} predicts, "
        f"{data.n_observations} observations, {len(data.landmark_ids())} landmarks",
        "",
        "| runs | median s | min s | max s | median us/step | target |",
        "|---:|---:|---:|---:|---:|---|",
        f"| {len(seconds)} | {median:.3f} | {seconds[0]:.3f} | {seconds[-1]:.3f} | "
        f"{1e6 * median / len(data.steps):.1f} | <= 2 s: {'met' if median <= 2.0 else 'MISSED'} |",
        "",
        f"Final state: {len(ekf.landmarks())} landmarks, state size {3 + 2 * len(ekf.landmarks())}, "
        f"pose ({mean[0]:.3f}, {mean[1]:.3f}, {mean[2]:.3f}).",
        "",
    ]
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text("\n".join(lines))
    sys.stdout.write("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
