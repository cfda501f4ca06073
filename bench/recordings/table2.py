"""The Rerun recording of a Table 2 run: the building, the A* plan, the truth, every estimator of
seed 0 and, every few steps, the camera (raw, light mask, filtered, detections).

Camera frames are re-rendered for display at the selected steps exactly as the observation
stream rendered them (its per-frame seeds and exposures), so the recording shows what the
estimators saw and never holds the whole image sequence.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

from bench.frontend.frames import frame_record
from bench.frontend.stream import render_frame, stream_exposures
from bench.core import engine
from bench.experiments.table2 import Table2Result
from bench.frontend.frames import CameraFrame
from bench.recordings.rerun import PlanLayer, tracks_of, write_recording
from bench.frontend.scenario import Scenario


def camera_frame(scenario: Scenario, k: int, exposure: float) -> CameraFrame:
    """Step k's frame as the stream saw it: raw, light mask, filtered and the detections."""
    config = scenario.stream_config
    pose = scenario.route.truth[k]
    frame = render_frame(scenario.world, pose, k, config, exposure)
    return frame_record(frame, pose, k, scenario.world, config)[0]


def camera_frames(scenario: Scenario, every: int, workers: int = 1) -> Iterator[CameraFrame]:
    """Every `every`-th frame of the route in order, rendered in `workers` processes."""
    steps = list(range(0, len(scenario.route.truth), every))
    exposure = stream_exposures(len(scenario.route.truth), scenario.stream_config)[steps]
    if engine.inline(workers):
        yield from (camera_frame(scenario, k, e) for k, e in zip(steps, exposure))
        return
    with engine.lease(workers) as runner:
        yield from runner.map(camera_frame, steps, exposure, shared=scenario)


def record_table2(result: Table2Result, path: Path, frame_every: int = 5, workers: int = 1) -> Path:
    """Seed 0 of `result` at `path`, with every `frame_every`-th camera frame."""
    scenario, benchmark = result.scenario, result.seeds[0][1]
    grid = scenario.route.grid
    return write_recording(
        path,
        name=f"vslam-bench table2 {benchmark.stream_hash}",
        truth=scenario.route.truth,
        landmarks_truth=scenario.building.landmark_map,
        walls=scenario.building.walls,
        tracks=tracks_of(benchmark),
        frames=camera_frames(scenario, frame_every, workers),
        plan=PlanLayer(grid.occupied, grid.resolution, grid.origin, scenario.route.plan),
        frame_every=1,
    )
