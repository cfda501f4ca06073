"""How big and how slow a full-length Rerun recording is (target: < 100 MB, well under 30 s).

`measure_recording(steps, repeats)` writes recordings of a synthetic run in the simulated
building (its walls, circles and free-floor grid; the route sampled at `steps` poses; five
estimators whose estimates are the truth plus seeded noise; landmark snapshots every 25 steps;
a synthetic 320 x 240 camera frame every 5 steps) and returns a `RecordingSize`: the file size
and the write times. `markdown` turns it into results/recording_size.md with the machine and the
command (`vslam-bench perf-recording [--steps 3300] [--repeats 3]`). Only `write_recording` is
timed, frames being drawn lazily inside it as in a real run. (The measuring needs the recorder,
so it lives here, beside it; reports may not import recordings.)
"""

from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from bench.core.machine import machine_line, package
from bench.recordings.rerun import ELLIPSE_BUDGET, CameraFrame, EstimatorTrack, PlanLayer, thinned, write_recording
from bench.sim.building import Building, build, route_waypoints

DEFAULT_STEPS = 3300
DEFAULT_REPEATS = 3
ESTIMATORS = ("ekf", "ckf", "srckf", "isam2", "batch")
SNAPSHOT_EVERY = 25
FRAME_EVERY = 5
SENSOR_RANGE = 12.0


def route_poses(steps: int) -> np.ndarray:
    """(steps + 1, 3) poses evenly spaced along the building's route, heading along it."""
    way = route_waypoints()
    seg = np.hypot(*np.diff(way, axis=0).T)
    s = np.linspace(0.0, seg.sum(), steps + 1)
    at = np.concatenate([[0.0], np.cumsum(seg)])
    xy = np.stack([np.interp(s, at, way[:, 0]), np.interp(s, at, way[:, 1])], axis=1)
    d = np.gradient(xy, axis=0)
    return np.column_stack([xy, np.arctan2(d[:, 1], d[:, 0])])


def synthetic_track(name: str, truth: np.ndarray, building: Building, rng: np.random.Generator) -> EstimatorTrack:
    """Truth plus a random-walk error; landmarks seen so far (within sensor range) at snapshots."""
    n = len(truth)
    poses = truth + np.cumsum(rng.normal(0.0, 0.003, (n, 3)), axis=0)
    covs = np.tile(np.diag([0.04, 0.02, 0.001]), (n, 1, 1))
    near = np.hypot(*(building.landmarks[None] - truth[:, None, :2]).transpose(2, 0, 1)) < SENSOR_RANGE
    first_seen = np.where(near.any(axis=0), near.argmax(axis=0), n)
    steps = sorted({*range(0, n, SNAPSHOT_EVERY), n - 1})
    snapshots = {}
    for k in steps:
        seen = np.flatnonzero(first_seen <= k)
        noise = rng.normal(0.0, 0.05, (len(seen), 2))
        snapshots[k] = {int(building.ids[i]): (building.landmarks[i] + e, np.diag([0.01, 0.004]))
                        for i, e in zip(seen, noise)}
    return EstimatorTrack(name, poses, covs, snapshots)


def _synthetic_frame(k: int, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """A smooth floor-like 320 x 240 image with a light patch and four circles, its mask, a
    darkened 'filtered' copy and the circles (centres, radii, polarity)."""
    h, w = 240, 320
    v, u = np.mgrid[0:h, 0:w]
    base = 110 + 40 * np.sin(u / 37.0 + k / 50.0) * np.cos(v / 29.0)
    glow = 120 * np.exp(-((u - 160 - 80 * np.sin(k / 90.0)) ** 2 + (v - 90) ** 2) / 2000.0)
    grey = base + glow + rng.normal(0.0, 3.0, (h, w))
    raw = np.clip(np.stack([grey, grey * 0.97, grey * 0.92], axis=2), 0, 255).astype(np.uint8)
    centres = rng.uniform((20, 120), (300, 230), (4, 2))
    radii = rng.uniform(6, 14, 4)
    polarity = rng.random(4) < 0.5
    for (cu, cv), r, white in zip(centres, radii, polarity):
        cv2.circle(raw, (int(cu), int(cv)), int(r), (240, 240, 240) if white else (15, 15, 15), -1)
    mask = glow > 60
    filtered = raw.copy()
    filtered[mask] = (filtered[mask] * 0.6).astype(np.uint8)
    return raw, mask, filtered, centres, radii, polarity


def synthetic_frames(steps: int, rng: np.random.Generator, bank: int = 16) -> Iterator[CameraFrame]:
    """A frame every FRAME_EVERY steps, cycling through `bank` pre-drawn ones so that drawing
    them costs next to nothing inside the timed write (JPEG sizes are those of the bank)."""
    drawn = [_synthetic_frame(FRAME_EVERY * i, rng) for i in range(bank)]
    for i, k in enumerate(range(0, steps + 1, FRAME_EVERY)):
        yield CameraFrame(k, *drawn[i % bank])


@dataclass(frozen=True)
class RecordingSize:
    """What was recorded (per estimator: landmark snapshots, the landmark estimates in them, the
    snapshots drawn with ellipses under `ellipse_budget`) and the size (bytes, of the last
    recording; all are alike) and write seconds of each of the recordings."""

    steps: int
    estimators: int
    snapshots: int
    landmark_estimates: int
    ellipse_steps: int
    ellipse_budget: int
    truth_landmarks: int
    frame_every: int
    seconds: tuple[float, ...]
    size_bytes: int


def measure_recording(steps: int = DEFAULT_STEPS, repeats: int = DEFAULT_REPEATS) -> RecordingSize:
    """`repeats` recordings of the synthetic run over `steps` steps, written into a temporary folder."""
    building = build()
    truth = route_poses(steps)
    rng = np.random.default_rng(0)
    tracks = [synthetic_track(name, truth, building, rng) for name in ESTIMATORS]
    plan = PlanLayer(~building.free, building.resolution, building.origin, route_waypoints())
    seconds, sizes = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(repeats):
            start = time.perf_counter()
            path = write_recording(
                Path(tmp) / f"run{r}.rrd", name="synthetic", truth=truth, landmarks_truth=building.landmark_map,
                walls=building.walls, tracks=tracks, frames=synthetic_frames(steps, np.random.default_rng(1)),
                plan=plan, frame_every=FRAME_EVERY)
            seconds.append(time.perf_counter() - start)
            sizes.append(path.stat().st_size)
    snapshots = tracks[0].landmark_snapshots
    counts = [len(snapshots[k]) for k in sorted(snapshots)]
    ellipse_steps = len(thinned(sorted(snapshots), counts, ELLIPSE_BUDGET // len(tracks)))
    return RecordingSize(steps, len(tracks), len(snapshots), sum(counts), ellipse_steps, ELLIPSE_BUDGET,
                         len(building.landmarks), FRAME_EVERY, tuple(seconds), sizes[-1])


def markdown(result: RecordingSize, command: str) -> str:
    """results/recording_size.md: the size and write times against the targets."""
    median = statistics.median(result.seconds)
    megabytes = result.size_bytes / 1e6
    lines = [
        "# Rerun recording of a full-length run: size and write time",
        "",
        f"Command: `{command}`",
        f"Machine: {machine_line([package('rerun-sdk')])}",
        f"Data: synthetic, {result.steps} steps, {result.estimators} estimators, {result.snapshots} landmark snapshots "
        f"({result.landmark_estimates} landmark estimates each; ellipses at {result.ellipse_steps} of them, "
        f"ellipse_budget {result.ellipse_budget}), {result.truth_landmarks} truth landmarks, "
        f"a 320x240 frame every {result.frame_every} steps (JPEG quality 75, mask PNG)",
        "",
        "| runs | size MB | median s | min s | max s | targets |",
        "|---:|---:|---:|---:|---:|---|",
        f"| {len(result.seconds)} | {megabytes:.1f} | {median:.2f} | {min(result.seconds):.2f} | "
        f"{max(result.seconds):.2f} | "
        f"< 100 MB: {'met' if megabytes < 100 else 'MISSED'}, < 30 s: {'met' if median < 30 else 'MISSED'} |",
        "",
    ]
    return "\n".join(lines)
