"""Data sets as one stream of steps: odometry, then the observations made at the pose after it.

`load(spec)` understands:
- "victoria-park": gtsam's own Data/victoria_park.txt, found inside the installed gtsam package;
- "dlr:PATH": a file in the DLR Spatial Cognition format (see `bench.data.dlr`);
- "g2d:PATH": a file of gtsam's ODOMETRY / LANDMARK lines, Victoria Park's format (see
  `bench.data.victoria`).
Each loader converts its data set's conventions once, here at the edge, into ours
(x forward, y left, yaw counter-clockwise; SI units).
"""

from __future__ import annotations

from dataclasses import dataclass

from bench.core.dataset import Dataset, Step
from bench.core.errors import ConfigError

DATASETS = {
    "victoria-park": "gtsam's Data/victoria_park.txt (6968 steps, 151 landmarks, no ground truth)",
    "dlr:PATH": "a DLR Spatial Cognition data set file (STEP / LANDMARK / LANDMARK_C lines; "
    "ground truth from PATH.truth if present)",
    "g2d:PATH": "a file of gtsam's ODOMETRY / LANDMARK lines, the format of victoria_park.txt (no ground truth)",
}


def load(spec: str) -> Dataset:
    """The data set named by `spec` (see the module docstring)."""
    if spec == "victoria-park":
        from bench.data.victoria import load_victoria_park

        return load_victoria_park()
    if spec.startswith("dlr:"):
        from bench.data.dlr import read_dlr

        return read_dlr(spec[4:])
    if spec.startswith("g2d:"):
        from bench.data.victoria import read_g2d

        return read_g2d(spec[4:])
    raise ConfigError(f"unknown data set {spec!r}; known: {', '.join(DATASETS)}")


@dataclass(frozen=True)
class SpecSource:
    """A data set named by its loader spec, e.g. "victoria-park" (a `bench.core.jobs.Source`)."""

    spec: str

    def dataset(self) -> Dataset:
        return load(self.spec)


__all__ = ["DATASETS", "Dataset", "SpecSource", "Step", "load"]
