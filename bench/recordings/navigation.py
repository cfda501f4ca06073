"""The Rerun recording of one closed-loop drive: the building, the drive's true and estimated
paths, the A* plans it made (joined, on the inflated grid) and the camera frames it kept."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from bench.experiments.navigation import NavigationResult, Tour
from bench.frontend.scenario import Scenario
from bench.recordings.rerun import EstimatorTrack, PlanLayer, write_recording


def drive_path(directory: Path, name: str) -> Path:
    return directory / f"navigate-{name}.rrd"


def record_drive(result: NavigationResult, scenario: Scenario, tour: Tour, path: Path) -> Path:
    """One drive as a Rerun recording at `path`."""
    track = EstimatorTrack(result.name, result.estimated_path, failed=result.error)
    plans = np.vstack(result.plans) if result.plans else np.zeros((0, 2))
    grid = tour.grid
    return write_recording(
        path,
        name=f"vslam-bench navigate {result.name}",
        truth=result.true_path,
        landmarks_truth=scenario.building.landmark_map,
        walls=scenario.building.walls,
        tracks=[track],
        frames=result.frames,
        plan=PlanLayer(grid.occupied, grid.resolution, grid.origin, plans),
        frame_every=1,
    )


def drive_recording(result: NavigationResult, scenario: Scenario, tour: Tour) -> bytes:
    """One drive's Rerun recording, as the bytes of its .rrd (made where the drive was driven,
    `navigate_all(on_drive=drive_recording)`, and written by the command, which keeps the
    outputs: a worker elsewhere shares no disk with it)."""
    with tempfile.TemporaryDirectory() as tmp:
        return record_drive(result, scenario, tour, Path(tmp) / "drive.rrd").read_bytes()
