"""The Rerun recording of one closed-loop drive: the building, the drive's true and estimated
paths, the A* plans it made (joined, on the inflated grid) and the camera frames it kept."""

from __future__ import annotations

from dataclasses import dataclass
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


@dataclass(frozen=True)
class DriveRecorder:
    """Writes each drive to DIRECTORY/navigate-<estimator>.rrd as it ends (picklable, so that
    a worker process that drove it writes it: `navigate_all(on_drive=...)`)."""

    directory: Path

    def __call__(self, result: NavigationResult, scenario: Scenario, tour: Tour) -> Path:
        return record_drive(result, scenario, tour, drive_path(self.directory, result.name))
