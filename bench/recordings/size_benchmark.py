"""How big and how slow a full-length Rerun recording is (target: < 100 MB, well under 30 s).

`python -m bench.recordings.size_benchmark [--steps 3300] [--repeats 3]` writes recordings of a synthetic
run in the simulated building (its walls, circles and free-floor grid; the route sampled at
`steps` poses; five estimators whose estimates are the truth plus seeded noise; landmark
snapshots every 25 steps; a synthetic 320 x 240 camera frame every 5 steps) and writes
results/recording_size.md with the file size, the median write time, the machine and the
command. Only `write_recording` is timed, frames being drawn lazily inside it as in a real run.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from bench.core.machine import machine_line, package
from bench.recordings.rerun import ELLIPSE_BUDGET, CameraFrame, EstimatorTrack, PlanLayer, thinned, write_recording
from bench.sim.building import Building, build, route_waypoints

OUT = Path("results/recording_size.md")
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3300)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    building = build()
    truth = route_poses(args.steps)
    rng = np.random.default_rng(0)
    tracks = [synthetic_track(name, truth, building, rng) for name in ESTIMATORS]
    plan = PlanLayer(~building.free, building.resolution, building.origin, route_waypoints())
    seconds, sizes = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            start = time.perf_counter()
            path = write_recording(
                Path(tmp) / f"run{r}.rrd", name="synthetic", truth=truth, landmarks_truth=building.landmark_map,
                walls=building.walls, tracks=tracks, frames=synthetic_frames(args.steps, np.random.default_rng(1)),
                plan=plan, frame_every=FRAME_EVERY)
            seconds.append(time.perf_counter() - start)
            sizes.append(path.stat().st_size)
    median = statistics.median(seconds)
    megabytes = sizes[-1] / 1e6
    n_snap = len(tracks[0].landmark_snapshots)
    counts = [len(tracks[0].landmark_snapshots[k]) for k in sorted(tracks[0].landmark_snapshots)]
    n_ellipse_steps = len(thinned(sorted(tracks[0].landmark_snapshots), counts, ELLIPSE_BUDGET // len(tracks)))
    lines = [
        "# Rerun recording of a full-length run: size and write time",
        "",
        f"Command: `python -m bench.recordings.size_benchmark --steps {args.steps} --repeats {args.repeats}`",
        f"Machine: {machine_line([package('rerun-sdk')])}",
        f"Data: synthetic, {args.steps} steps, {len(tracks)} estimators, {n_snap} landmark snapshots "
        f"({sum(counts)} landmark estimates each; ellipses at {n_ellipse_steps} of them, ellipse_budget "
        f"{ELLIPSE_BUDGET}), {len(building.landmarks)} truth landmarks, "
        f"a 320x240 frame every {FRAME_EVERY} steps (JPEG quality 75, mask PNG)",
        "",
        "| runs | size MB | median s | min s | max s | targets |",
        "|---:|---:|---:|---:|---:|---|",
        f"| {len(seconds)} | {megabytes:.1f} | {median:.2f} | {min(seconds):.2f} | {max(seconds):.2f} | "
        f"< 100 MB: {'met' if megabytes < 100 else 'MISSED'}, < 30 s: {'met' if median < 30 else 'MISSED'} |",
        "",
    ]
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text("\n".join(lines))
    sys.stdout.write("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
