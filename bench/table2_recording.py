"""The Rerun recording of a Table 2 run: the building, the A* plan, the truth, every estimator of
seed 0 and, every few steps, the camera (raw, light mask, filtered, detections).

Camera frames are re-rendered for display at the selected steps exactly as the observation
stream rendered them (its per-frame seeds and exposures), so the recording shows what the
estimators saw and never holds the whole image sequence.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np

from bench.frontend import floor_roi, process_frame, render_frame, stream_exposures
from bench.pool import parallel_pool
from bench.recording import CameraFrame, EstimatorTrack, PlanLayer, write_recording
from bench.runner import Benchmark
from bench.simulation import Scenario
from filters.light import frame_light_mask, remove_light


def camera_frame(scenario: Scenario, k: int, exposure: float) -> CameraFrame:
    """Step k's frame as the stream saw it: raw, light mask, filtered and the detections."""
    truth = scenario.route.truth
    config = scenario.stream_config
    roi = floor_roi(config.camera)
    frame = render_frame(scenario.world, truth[k], k, config, exposure)
    filtered = remove_light(frame.image, roi) if scenario.use_filter else frame.image
    found = process_frame(filtered, truth[k], scenario.world, frame.landmark_ids,
                          replace(config, use_filter=False)).detections
    return CameraFrame(
        step=k,
        raw=frame.image,
        mask=frame_light_mask(frame.image, roi),
        filtered=filtered,
        detections_px=np.array([d.centre for d in found], float).reshape(-1, 2),
        detection_radii=np.array([float(np.mean(d.axes)) for d in found], float),
        polarity=np.array([d.white for d in found], bool),
    )


_SCENARIO: list[Scenario] = []  # a worker's scenario (set once, at its start)


def _start(scenario: Scenario) -> None:
    _SCENARIO[:] = [scenario]


def _frame_in_worker(k: int, exposure: float) -> CameraFrame:
    return camera_frame(_SCENARIO[0], k, exposure)


def camera_frames(scenario: Scenario, every: int, workers: int = 1) -> Iterator[CameraFrame]:
    """Every `every`-th frame of the route in order, rendered in `workers` processes."""
    steps = list(range(0, len(scenario.route.truth), every))
    exposure = stream_exposures(len(scenario.route.truth), scenario.stream_config)[steps]
    if workers <= 1:
        yield from (camera_frame(scenario, k, e) for k, e in zip(steps, exposure))
        return
    with parallel_pool(workers, _start, (scenario,)) as pool:
        yield from pool.map(_frame_in_worker, steps, exposure, chunksize=8)


def tracks(benchmark: Benchmark) -> list[EstimatorTrack]:
    out = []
    for r in benchmark.results:
        if r.ok:
            covs = r.pose_covariances
            out.append(EstimatorTrack(r.name, r.trajectory, covs, {r.n_steps: r.landmarks}, None))
        else:
            out.append(EstimatorTrack(r.name, np.zeros((0, 3)), None, None, r.error))
    return out


def record_table2(scenario: Scenario, benchmark: Benchmark, path: Path, frame_every: int = 5,
                  workers: int = 1) -> Path:
    grid = scenario.route.grid
    return write_recording(
        path,
        name=f"vslam-bench table2 {benchmark.stream_hash}",
        truth=scenario.route.truth,
        landmarks_truth=scenario.building.landmark_map,
        walls=scenario.building.walls,
        tracks=tracks(benchmark),
        frames=camera_frames(scenario, frame_every, workers),
        plan=PlanLayer(grid.occupied, grid.resolution, grid.origin, scenario.route.plan),
        frame_every=1,
    )
