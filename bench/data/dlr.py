"""The DLR Spatial Cognition data set format (Kurlbaum & Frese): a reader and a writer.

Lines (real samples in ../shared/data/dlr/real_excerpt.txt):
    STEP <image> dX dY dPhi cXX cXY cYY cXPhi cYPhi cPhiPhi
    LANDMARK   pX pY quality cXX cXY cYY ID     (older files)
    LANDMARK_C pX pY quality cXX cXY cYY ID     (newer files, same fields)
    LANDMARK_L ...                              (door frames: counted, not used)
A STEP is the pose after it in the frame of the pose before it, with the upper triangle of its
covariance in the order shown; a landmark line is a circle seen at the pose the previous STEP
reached (before the first STEP: at the first pose), quality 0 (bad) .. 1 (good), ID the true
data association (0..2**56 - 1, the ids GTSAM can key: `bench.data.parsing.LANDMARK_ID`). Image
names and qualities are kept in `Dataset.meta` ("images", "quality", "initial_quality"); the
LANDMARK_L count in meta["skipped_lines"]. Numbers and ids follow `bench.data.parsing`'s grammar.

Frame conversion, done once here. DLR's robot frame has X right and -Y forward, so a vector
(X, Y) of it is, in ours (x forward, y left), x = -Y and y = -X:

    (x, y) = M (X, Y),   M = [[0, -1], [-1, 0]],   det M = -1: a mirror.

DLR composes poses in its own coordinates, p_world = t + R(Phi) p_robot with
R(Phi) = [[cos Phi, -sin Phi], [sin Phi, cos Phi]] (the real excerpt bears this out: landmark 4,
seen before and after the step with dPhi = +0.068, lands on the same world point to 4 cm this
way and misses by 37 cm with the other sign; see tests/test_dlr.py). Multiplying by M,

    M p_world = M t + (M R(Phi) M^-1) M p_robot,   and   M R(Phi) M^-1 = R(-Phi)

for every mirror M (a mirror reverses the sense of rotation: M R(Phi) M^-1 has determinant 1,
the same trace 2 cos Phi, and its (1, 0) entry is -sin Phi). So in our frame the step
translates by M t and turns by -Phi, and every vector and covariance takes one linear map:

    (dx, dy, dtheta) = J (dX, dY, dPhi),   J = [[0, -1, 0], [-1, 0, 0], [0, 0, -1]],
    C = J C_dlr J^T;   for a landmark  p = M p_dlr,  C = M C_dlr M^T.

J and M are their own inverses, so the writer applies the same maps; they only permute and
negate numbers, and numbers are written with Python's shortest round-trip repr, so writing and
reading back is exact.

DLR files carry no ground truth. A companion file `<path>.truth` (our own, in our frame) holds
what the format cannot: `PRIOR x y theta c11 c12 c13 c22 c23 c33` (the upper triangle of the
prior covariance), `TRUTH x y theta` once per pose in order (T + 1 lines) and
`LANDMARK_TRUTH id x y`. `write_dlr` writes it when the data set has any of these (a default
prior is not written), `read_dlr` reads it when it exists.
"""

from __future__ import annotations

from array import array
from collections import Counter
from pathlib import Path

import numpy as np

from bench.core.dataset import Dataset, RaggedRows, StepsBuilder
from bench.core.errors import DataError
from bench.data.parsing import LANDMARK_ID, decimals, read_lines, record, unknown_tag
from estimators import Observation, Odometry

J = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
M = J[:2, :2]

# (field name, row, column) of each covariance entry, in file order.
STEP_COV = (("cXX", 0, 0), ("cXY", 0, 1), ("cYY", 1, 1), ("cXPhi", 0, 2), ("cYPhi", 1, 2), ("cPhiPhi", 2, 2))
LANDMARK_COV = (("cXX", 0, 0), ("cXY", 0, 1), ("cYY", 1, 1))
PRIOR_COV = (("c11", 0, 0), ("c12", 0, 1), ("c13", 0, 2), ("c22", 1, 1), ("c23", 1, 2), ("c33", 2, 2))

STEP_FIELDS = ("image", "dX", "dY", "dPhi", *(n for n, _, _ in STEP_COV))
LANDMARK_FIELDS = ("pX", "pY", "quality", *(n for n, _, _ in LANDMARK_COV), "ID")
LANDMARK_TAGS = ("LANDMARK", "LANDMARK_C")
SKIPPED_TAGS = ("LANDMARK_L",)
WRITTEN_LANDMARK_TAG = "LANDMARK_C"

PRIOR_FIELDS = ("x", "y", "theta", *(n for n, _, _ in PRIOR_COV))
TRUTH_FIELDS = ("x", "y", "theta")
LANDMARK_TRUTH_FIELDS = ("id", "x", "y")
DEFAULT_PRIOR = Dataset("default", ())  # holds the default prior_pose and prior_cov


def mirror(vector: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A DLR (vector, covariance) in our frame, or ours in DLR's (the map is its own inverse):
    J for a 3-vector (dX, dY, dPhi), M for a 2-vector (pX, pY)."""
    L = J if len(vector) == 3 else M
    return L @ vector, L @ cov @ L.T


def _matrix(values: dict[str, float], layout, size: int) -> np.ndarray:
    cov = np.zeros((size, size))
    for name, i, j in layout:
        cov[i, j] = cov[j, i] = values[name]
    return cov


def _entries(cov: np.ndarray, layout) -> list[float]:
    return [cov[i, j] for _, i, j in layout]


def truth_path(path: str | Path) -> Path:
    """Where the companion truth file of a DLR file lives."""
    return Path(f"{path}.truth")


def read_dlr(path: str | Path) -> Dataset:
    """A DLR file (and its companion truth file, if any) as a Dataset in our frame."""
    path = str(path)
    steps = StepsBuilder()  # the steps' numbers in arrays, not a message object each
    images: list[str] = []
    initial: list[Observation] = []  # before the first STEP
    initial_quality: list[float] = []
    quality = array("d")  # of every observation after the first STEP, in order
    skipped: Counter[str] = Counter()
    for lineno, tokens in read_lines(path):
        tag = tokens[0]
        if tag == "STEP":
            r = record(tokens, STEP_FIELDS, path=path, line=lineno)
            v = r.numbers(STEP_FIELDS[1:])
            delta, cov = mirror(np.array([v["dX"], v["dY"], v["dPhi"]]), _matrix(v, STEP_COV, 3))
            steps.step(r.build(lambda: Odometry(delta, cov), _covariance_name(STEP_COV)))
            images.append(r.fields["image"])
        elif tag in LANDMARK_TAGS:
            r = record(tokens, LANDMARK_FIELDS, path=path, line=lineno)
            v = r.numbers(LANDMARK_FIELDS[:-1])
            lid = r.identifier("ID", LANDMARK_ID)
            if not 0.0 <= v["quality"] <= 1.0:
                raise r.error(f"field quality is {v['quality']}, outside 0..1")
            xy, cov = mirror(np.array([v["pX"], v["pY"]]), _matrix(v, LANDMARK_COV, 2))
            observation = r.build(lambda: Observation(lid, xy, cov), _covariance_name(LANDMARK_COV))
            if len(steps):
                steps.observe(observation)
                quality.append(v["quality"])
            else:
                initial.append(observation)
                initial_quality.append(v["quality"])
        elif tag in SKIPPED_TAGS:
            skipped[tag] += 1
        else:
            raise unknown_tag(tag, ("STEP", *LANDMARK_TAGS, *SKIPPED_TAGS), path=path, line=lineno)
    if not len(steps):
        raise DataError("no STEP line", path=path)
    companion = _read_truth(truth_path(path), len(steps)) if truth_path(path).is_file() else {}
    built = steps.build()
    return Dataset(
        name=Path(path).stem,
        steps=built,
        initial_observations=tuple(initial),
        meta={
            "images": tuple(images),
            "quality": RaggedRows(np.frombuffer(quality, float), built.starts),
            "initial_quality": tuple(initial_quality),
            "skipped_lines": dict(skipped),
        },
        **companion,
    )


def _covariance_name(layout: tuple[tuple[str, int, int], ...]) -> str:
    """How a covariance's fields are named in an error: "covariance (cXX cXY cYY)"."""
    return f"covariance ({' '.join(n for n, _, _ in layout)})"


def _read_truth(path: Path, n_steps: int) -> dict:
    """The Dataset fields a companion truth file gives (prior_pose, prior_cov, truth,
    landmarks_truth)."""
    path_s = str(path)
    out: dict = {}
    poses = array("d")  # x, y, theta of each pose in turn: 8 bytes a number, no list per pose
    landmarks: dict[int, np.ndarray] = {}
    for lineno, tokens in read_lines(path):
        tag = tokens[0]
        if tag == "PRIOR":
            r = record(tokens, PRIOR_FIELDS, path=path_s, line=lineno)
            v = r.numbers(PRIOR_FIELDS)
            cov = _matrix(v, PRIOR_COV, 3)
            if np.any(np.linalg.eigvalsh(cov) <= 0.0):
                raise r.error(f"covariance ({' '.join(PRIOR_FIELDS[3:])}) is not positive definite")
            out["prior_pose"] = np.array([v["x"], v["y"], v["theta"]])
            out["prior_cov"] = cov
        elif tag == "TRUTH":
            v = record(tokens, TRUTH_FIELDS, path=path_s, line=lineno).numbers(TRUTH_FIELDS)
            poses.extend((v["x"], v["y"], v["theta"]))
        elif tag == "LANDMARK_TRUTH":
            r = record(tokens, LANDMARK_TRUTH_FIELDS, path=path_s, line=lineno)
            lid = r.identifier("id", LANDMARK_ID)
            v = r.numbers(LANDMARK_TRUTH_FIELDS[1:])
            if lid in landmarks:
                raise r.error(f"landmark {lid} given twice")
            landmarks[lid] = np.array([v["x"], v["y"]])
        else:
            raise unknown_tag(tag, ("PRIOR", "TRUTH", "LANDMARK_TRUTH"), path=path_s, line=lineno)
    if poses:
        if len(poses) != 3 * (n_steps + 1):
            raise DataError(
                f"{len(poses) // 3} TRUTH lines for {n_steps} STEPs (expected {n_steps + 1}, one per pose)",
                path=path_s,
            )
        out["truth"] = np.frombuffer(poses, float).reshape(-1, 3)
    if landmarks:
        out["landmarks_truth"] = landmarks
    return out


def write_dlr(dataset: Dataset, path: str | Path) -> None:
    """`dataset` as a DLR file at `path` (LANDMARK_C lines), plus `<path>.truth` when it has a
    truth, a landmark truth or a non-default prior (a stale companion file is removed)."""
    n = len(dataset.steps)
    images = tuple(dataset.meta.get("images", (f"{dataset.name}.{k:04d}.pgm" for k in range(n))))
    quality = dataset.meta.get("quality", tuple((1.0,) * len(s.observations) for s in dataset.steps))
    initial_quality = dataset.meta.get("initial_quality", (1.0,) * len(dataset.initial_observations))
    if len(images) != n or len(quality) != n:
        raise ValueError(f"{dataset.name}: meta has {len(images)} images and {len(quality)} quality rows for {n} steps")
    bad = [name for name in images if not name or any(c.isspace() for c in name)]
    if bad:
        raise ValueError(f"{dataset.name}: image name {bad[0]!r} is empty or holds white space")
    lines = [f"# {dataset.name}: written by vslam-bench (DLR Spatial Cognition format)"]
    lines += _landmark_lines(dataset.initial_observations, initial_quality, "initial observations")
    for k, (step, image, q) in enumerate(zip(dataset.steps, images, quality), start=1):
        delta, cov = mirror(step.odometry.delta, step.odometry.cov)
        lines.append(f"STEP {image} {decimals([*delta, *_entries(cov, STEP_COV)])}")
        lines += _landmark_lines(step.observations, q, f"step {k}")
    Path(path).write_text("\n".join(lines) + "\n")
    _write_truth(dataset, truth_path(path))


def _landmark_lines(observations, quality, where: str) -> list[str]:
    if len(quality) != len(observations):
        raise ValueError(f"{where}: {len(quality)} quality values for {len(observations)} observations")
    lines = []
    for obs, q in zip(observations, quality):
        if not 0.0 <= q <= 1.0:
            raise ValueError(f"{where}: landmark {obs.landmark}: quality {q} outside 0..1")
        _check_id(obs.landmark, where)
        xy, cov = mirror(obs.xy, obs.cov)
        lines.append(f"{WRITTEN_LANDMARK_TAG} {decimals([*xy, q, *_entries(cov, LANDMARK_COV)])} {obs.landmark}")
    return lines


def _check_id(lid: int, where: str) -> None:
    """A ValueError for a landmark id the reader would refuse, so that what is written reads back."""
    if not LANDMARK_ID.low <= lid <= LANDMARK_ID.high:
        raise ValueError(f"{where}: landmark id {lid} outside {LANDMARK_ID}")


def _write_truth(dataset: Dataset, path: Path) -> None:
    lines = []
    default = np.array_equal(dataset.prior_pose, DEFAULT_PRIOR.prior_pose) and np.array_equal(
        dataset.prior_cov, DEFAULT_PRIOR.prior_cov
    )
    if not default:
        cov = np.asarray(dataset.prior_cov, float)
        lines.append(f"PRIOR {decimals([*dataset.prior_pose, *_entries(cov, PRIOR_COV)])}")
    if dataset.truth is not None:
        lines += [f"TRUTH {decimals(pose)}" for pose in np.asarray(dataset.truth, float)]
    for lid, xy in sorted((dataset.landmarks_truth or {}).items()):
        _check_id(int(lid), "landmark truth")
        lines.append(f"LANDMARK_TRUTH {int(lid)} {decimals(xy)}")
    if lines:
        header = f"# {dataset.name}: ground truth in vslam-bench's frame (x forward, y left, yaw CCW)"
        path.write_text("\n".join([header, *lines]) + "\n")
    elif path.exists():
        path.unlink()
