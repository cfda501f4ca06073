"""Data sets as one stream of steps: odometry, then the observations made at the pose after it.

`load(spec)` understands:
- "victoria-park": gtsam's own Data/victoria_park.txt, found inside the installed gtsam package;
- "city-trees-1k", "victoria-park-1k": gtsam's Data/cityTrees_reduced_1k.g2o and
  victoriaPark_reduced_1k.g2o, 2-D landmark graphs in g2o form (see `bench.data.g2o`);
- "dlr:PATH": a file in the DLR Spatial Cognition format (see `bench.data.dlr`);
- "g2d:PATH": a file of gtsam's ODOMETRY / LANDMARK lines, Victoria Park's format (see
  `bench.data.victoria`);
- "g2o:PATH": a g2o file of 2-D poses and landmarks (see `bench.data.g2o`).
Each loader converts its data set's conventions once, here at the edge, into ours
(x forward, y left, yaw counter-clockwise; SI units).
"""

from __future__ import annotations

from dataclasses import dataclass

from bench.core.dataset import Dataset, Step
from bench.core.errors import ConfigError

DATASETS = {
    "victoria-park": "gtsam's Data/victoria_park.txt (6968 steps, 151 landmarks, no ground truth)",
    "city-trees-1k": "gtsam's Data/cityTrees_reduced_1k.g2o (999 steps, 406 sightings of 66 landmarks, "
    "no ground truth)",
    "victoria-park-1k": "gtsam's Data/victoriaPark_reduced_1k.g2o (999 steps, 606 sightings of 48 landmarks, "
    "no ground truth)",
    "dlr:PATH": "a DLR Spatial Cognition data set file (STEP / LANDMARK / LANDMARK_C lines; "
    "ground truth from PATH.truth if present)",
    "g2d:PATH": "a file of gtsam's ODOMETRY / LANDMARK lines, the format of victoria_park.txt (no ground truth)",
    "g2o:PATH": "a g2o file of 2-D poses and landmarks (VERTEX_SE2 / VERTEX_XY / EDGE_SE2 / EDGE_SE2_XY or "
    "LANDMARK2 lines; no ground truth)",
}
# The named g2o graphs: data set name -> the file of gtsam's Data/ folder.
GTSAM_GRAPHS = {"city-trees-1k": "cityTrees_reduced_1k.g2o", "victoria-park-1k": "victoriaPark_reduced_1k.g2o"}


def load(spec: str) -> Dataset:
    """The data set named by `spec` (see the module docstring)."""
    if spec == "victoria-park":
        from bench.data.victoria import load_victoria_park

        return load_victoria_park()
    if spec in GTSAM_GRAPHS:
        from bench.data.g2o import read_g2o
        from bench.data.victoria import gtsam_data

        return read_g2o(gtsam_data(GTSAM_GRAPHS[spec]), spec)
    if spec.startswith("g2o:"):
        from bench.data.g2o import read_g2o

        return read_g2o(spec[4:])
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
