"""g2o's 2-D landmark graphs: a reader and a writer (the `g2o:PATH` data set spec).

Lines (information matrices: the upper triangle, row by row):
    VERTEX_SE2 id x y theta                              a pose's initial value
    VERTEX_XY id x y                                     a landmark's initial value
    EDGE_SE2 i j dx dy dtheta I11 I12 I13 I22 I23 I33    pose j in the frame of pose i
    EDGE_SE2_XY pose landmark x y I11 I12 I22            the landmark in the frame of the pose
    LANDMARK2 pose landmark x y I11 I12 I22              the same (GTSAM's Data/*_reduced_1k.g2o)
EDGE_SE2's (dx, dy, dtheta) is exactly our Odometry delta (GTSAM's BetweenFactorPose2:
`between(pose i, pose j)`), and EDGE_SE2_XY's (x, y) our Observation (`Pose2.transformTo(landmark)`).
Each information matrix must be symmetric positive definite; its inverse is the covariance. A
sighting's is ours as it stands. An edge's is not: g2o and GTSAM (readG2o hands it to the
BetweenFactorPose2 as it stands) perturb the measured pose in its own frame, the frame of pose j,
while our Odometry.cov is in the frame of pose i; it is turned by dtheta into ours
(`estimators.factors.pose_cov_from_gtsam`, the inverse of what iSAM2 and the batch optimum do
to put it back into GTSAM), so that every estimator here optimises GTSAM's problem of the file.
The EDGE_SE2 lines must
chain into one path (`bench.data.chain`); the first pose's VERTEX_SE2, if any, is the prior pose
(the prior covariance is the default, g2o has none).

Ids: the tag says what an id is (an edge's first id is a pose, a sighting's second a landmark),
as GTSAM's readG2o keys them: a pose as its id, a landmark as Symbol('l', id). So GTSAM's two
graphs, whose landmark ids overlap their pose ids (LANDMARK2 5 11 while pose 11 exists), read as
GTSAM reads them. In g2o itself vertices share one id space: an id declared by both a
VERTEX_SE2 and a VERTEX_XY is an error naming both lines, and so is a pose edge naming a
declared landmark or a sighting naming a declared pose (declared on a line before it: g2o
files declare their vertices first). GTSAM's writeG2o writes a pose and a landmark of the same
index under one id, so a graph of GTSAM's reads here only if its indices do not overlap. Landmark ids are 0..2**56 - 1
(`bench.data.parsing.LANDMARK_ID`), pose ids 0..2**64 - 1. `Dataset.meta` keeps the file's
"pose_ids" (one per pose along the path), "vertices" (pose id -> (3,)) and "landmark_vertices"
(landmark id -> (2,)). g2o files carry no ground truth: the reference is the batch optimum.

`write_g2o` writes any Dataset so that other tools (g2o, GTSAM's readG2o) can optimise the same
problem, and reads back to the same steps and ids.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bench.core.dataset import Dataset
from bench.data.chain import Chain
from bench.data.parsing import LANDMARK_ID, POSE_ID, Record, decimals, read_lines, record, unknown_tag
from estimators import Observation, Odometry
from estimators.factors import pose_cov_from_gtsam, pose_cov_to_gtsam
from estimators.models import compose, inverse_observe

# (field name, row, column) of each information entry, in file order.
POSE_INFORMATION = (("I11", 0, 0), ("I12", 0, 1), ("I13", 0, 2), ("I22", 1, 1), ("I23", 1, 2), ("I33", 2, 2))
POINT_INFORMATION = (("I11", 0, 0), ("I12", 0, 1), ("I22", 1, 1))

VERTEX_SE2_FIELDS = ("id", "x", "y", "theta")
VERTEX_XY_FIELDS = ("id", "x", "y")
EDGE_SE2_FIELDS = ("from", "to", "dx", "dy", "dtheta", *(n for n, _, _ in POSE_INFORMATION))
SIGHTING_FIELDS = ("pose", "landmark", "x", "y", *(n for n, _, _ in POINT_INFORMATION))
SIGHTING_TAGS = ("EDGE_SE2_XY", "LANDMARK2")
TAGS = ("VERTEX_SE2", "VERTEX_XY", "EDGE_SE2", *SIGHTING_TAGS)


def covariance(r: Record, values: dict[str, float], layout) -> np.ndarray:
    """The covariance of the information matrix `layout` of line `r`; one that is not symmetric
    positive definite is an error at the line."""
    size = max(i for _, i, _ in layout) + 1
    information = np.zeros((size, size))
    for name, i, j in layout:
        information[i, j] = information[j, i] = values[name]
    try:
        lower = np.linalg.cholesky(information)
    except np.linalg.LinAlgError:
        raise r.error(f"information ({' '.join(n for n, _, _ in layout)}) is not symmetric positive "
                      "definite") from None
    inverse = np.linalg.inv(lower)
    cov = inverse.T @ inverse
    return 0.5 * (cov + cov.T)


def information_entries(cov: np.ndarray, layout) -> list[float]:
    """The information matrix of `cov` (its inverse) in the file order of `layout`."""
    information = np.linalg.inv(cov)
    information = 0.5 * (information + information.T)
    return [information[i, j] for _, i, j in layout]


class _Vertices:
    """The VERTEX lines read so far, poses and landmarks, and the line that declared each id."""

    def __init__(self) -> None:
        self.poses: dict[int, np.ndarray] = {}
        self.landmarks: dict[int, np.ndarray] = {}
        self.lines: dict[int, tuple[str, int]] = {}  # id -> (tag, line) of its declaration

    def declare(self, r: Record, vid: int, value: np.ndarray, kind: dict[int, np.ndarray]) -> None:
        if vid in self.lines:
            tag, line = self.lines[vid]
            raise r.error(f"id {vid} is declared again (first by {tag} at line {line}); poses and landmarks "
                          "share one id space")
        self.lines[vid] = (r.tag, r.line)
        kind[vid] = value

    def refuse(self, r: Record, vid: int, kind: dict[int, np.ndarray], what: str) -> None:
        """An error if `vid`, used as a `what`, was declared as the other kind (`kind`)."""
        if vid in kind:
            tag, line = self.lines[vid]
            raise r.error(f"{what} {vid} is declared by {tag} at line {line}")


def read_g2o(path: str | Path, name: str | None = None) -> Dataset:
    """A g2o file of 2-D poses and landmarks as a Dataset (named `name`, else after the file)."""
    path = str(path)
    chain = Chain()
    vertices = _Vertices()
    for lineno, tokens in read_lines(path):
        tag = tokens[0]
        if tag == "VERTEX_SE2":
            r = record(tokens, VERTEX_SE2_FIELDS, path=path, line=lineno)
            v = r.numbers(VERTEX_SE2_FIELDS[1:])
            vertices.declare(r, r.identifier("id", POSE_ID), np.array([v["x"], v["y"], v["theta"]]), vertices.poses)
        elif tag == "VERTEX_XY":
            r = record(tokens, VERTEX_XY_FIELDS, path=path, line=lineno)
            v = r.numbers(VERTEX_XY_FIELDS[1:])
            vertices.declare(r, r.identifier("id", LANDMARK_ID), np.array([v["x"], v["y"]]), vertices.landmarks)
        elif tag == "EDGE_SE2":
            r = record(tokens, EDGE_SE2_FIELDS, path=path, line=lineno)
            a, b = r.identifier("from", POSE_ID), r.identifier("to", POSE_ID)
            for pose in (a, b):
                vertices.refuse(r, pose, vertices.landmarks, "pose")
            v = r.numbers(EDGE_SE2_FIELDS[2:])
            delta = np.array([v["dx"], v["dy"], v["dtheta"]])
            cov = pose_cov_from_gtsam(delta, covariance(r, v, POSE_INFORMATION))
            chain.extend(r, a, b, r.build(lambda: Odometry(delta, cov)))
        elif tag in SIGHTING_TAGS:
            r = record(tokens, SIGHTING_FIELDS, path=path, line=lineno)
            pose, lid = r.identifier("pose", POSE_ID), r.identifier("landmark", LANDMARK_ID)
            vertices.refuse(r, pose, vertices.landmarks, "pose")
            vertices.refuse(r, lid, vertices.poses, "landmark")
            v = r.numbers(SIGHTING_FIELDS[2:])
            cov = covariance(r, v, POINT_INFORMATION)
            chain.observe(r, pose, r.build(lambda: Observation(lid, [v["x"], v["y"]], cov)))
        else:
            raise unknown_tag(tag, TAGS, path=path, line=lineno)
    ids = chain.pose_ids()
    first = vertices.poses.get(ids[0]) if ids else None
    meta = {"pose_ids": ids, "vertices": vertices.poses, "landmark_vertices": vertices.landmarks}
    return chain.dataset(path, name, "EDGE_SE2", meta=meta, **({} if first is None else {"prior_pose": first}))


def write_g2o(dataset: Dataset, path: str | Path) -> None:
    """`dataset` as a g2o file at `path`: VERTEX_SE2 of every pose dead-reckoned from the prior,
    VERTEX_XY of every landmark where its first sighting puts it, EDGE_SE2 of each step and
    EDGE_SE2_XY of each sighting, with information matrices. Landmarks keep their ids; poses
    are numbered on from the largest landmark id, so that the file has one id space."""
    landmark_ids = dataset.landmark_ids()
    base = max(landmark_ids, default=-1) + 1
    if base + len(dataset.steps) > POSE_ID.high or any(lid < LANDMARK_ID.low or lid > LANDMARK_ID.high
                                                      for lid in landmark_ids):
        raise ValueError(f"{dataset.name}: landmark ids outside {LANDMARK_ID} or leaving no pose ids")
    poses = [np.asarray(dataset.prior_pose, float)]
    for step in dataset.steps:
        poses.append(compose(poses[-1], step.odometry.delta))
    sightings = [(0, dataset.initial_observations)] + [(k, s.observations) for k, s in enumerate(dataset.steps, 1)]
    first_seen: dict[int, np.ndarray] = {}
    for k, observations in sightings:
        for obs in observations:
            first_seen.setdefault(obs.landmark, inverse_observe(poses[k], obs.xy))
    # no comment line: GTSAM's readG2o (4.3) reads no edge after one
    lines = [f"VERTEX_SE2 {base + k} {decimals(pose)}" for k, pose in enumerate(poses)]
    lines += [f"VERTEX_XY {lid} {decimals(xy)}" for lid, xy in first_seen.items()]
    lines += _sighting_lines(base, dataset.initial_observations)
    for k, step in enumerate(dataset.steps):
        delta = step.odometry.delta
        information = information_entries(pose_cov_to_gtsam(delta, step.odometry.cov), POSE_INFORMATION)
        lines.append(f"EDGE_SE2 {base + k} {base + k + 1} {decimals([*delta, *information])}")
        lines += _sighting_lines(base + k + 1, step.observations)
    Path(path).write_text("\n".join(lines) + "\n")


def _sighting_lines(pose: int, observations) -> list[str]:
    return [f"EDGE_SE2_XY {pose} {obs.landmark} {decimals([*obs.xy, *information_entries(obs.cov, POINT_INFORMATION)])}"
            for obs in observations]
