"""A path of odometry edges between numbered poses, and the sightings made from them: what the
readers of graph files (gtsam's ODOMETRY / LANDMARK lines, g2o's EDGE_SE2 / EDGE_SE2_XY) share.

Our estimators take one path: each edge must start at the pose the last one reached and reach a
pose not yet on it; an edge between two poses already on the path is a loop closure, which no
estimator here takes, so it is an error at its line. Sightings may name a pose before the edge
reaching it; they are placed once the whole file is read.
"""

from __future__ import annotations

from pathlib import Path

from bench.core.dataset import Dataset, Step
from bench.core.errors import DataError
from bench.data.parsing import Record
from estimators import Observation, Odometry


class Chain:
    """The steps of one path as a file's lines give them, keyed by the file's pose ids."""

    def __init__(self) -> None:
        self.odometry: list[Odometry] = []
        self.index: dict[int, int] = {}  # file pose id -> index along the path
        self._pending: list[tuple[Record, int, Observation]] = []  # (its line, pose id, observation)

    def extend(self, r: Record, start: int, end: int, odometry: Odometry) -> None:
        """The edge of line `r`, from pose `start` to pose `end`, as the path's next step."""
        if not self.index:
            self.index[start] = 0
        last = next(reversed(self.index))
        if start in self.index and end in self.index:
            raise r.error(f"pose {end} is already on the path (at index {self.index[end]}): a loop closure between "
                          f"poses {start} and {end}, which the estimators here do not take (one path of steps)")
        if start != last:
            raise r.error(f"pose {start} does not continue the path (expected the last pose, {last})")
        self.odometry.append(odometry)
        self.index[end] = len(self.odometry)

    def observe(self, r: Record, pose: int, observation: Observation) -> None:
        """The sighting of line `r`, made from pose `pose` (placed by `dataset`)."""
        self._pending.append((r, pose, observation))

    def pose_ids(self) -> tuple[int, ...]:
        """The file's id of each pose along the path, the first pose's included."""
        return tuple(self.index)

    def dataset(self, path: str, name: str | None, edge_tag: str, **fields) -> Dataset:
        """The path as a Dataset (named `name`, else after the file; `fields` are further Dataset
        fields); no edge, or a sighting from a pose off the path, is a DataError."""
        if not self.odometry:
            raise DataError(f"no {edge_tag} line", path=path)
        by_pose: dict[int, list[Observation]] = {}
        for r, pose, obs in self._pending:
            if pose not in self.index:
                raise r.error(f"pose {pose} is not on the path")
            by_pose.setdefault(self.index[pose], []).append(obs)
        steps = tuple(Step(odo, tuple(by_pose.get(k + 1, ()))) for k, odo in enumerate(self.odometry))
        return Dataset(name=Path(path).stem if name is None else name, steps=steps,
                       initial_observations=tuple(by_pose.get(0, ())), **fields)
