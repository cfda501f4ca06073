"""Victoria Park, from the copy inside the installed gtsam package (never copied here).

Format (gtsam's load2D): `ODOMETRY i j dx dy dtheta c_xx c_xy c_xt c_yy c_yt c_tt` (covariance,
upper triangle row by row) and `LANDMARK i l x y c_xx c_xy c_yy` (landmark l in the frame of
pose i, with its covariance). Pose and landmark ids share one id space; landmark ids are kept.
The data set has no ground truth: its reference is the batch optimum.
"""

from __future__ import annotations

from pathlib import Path


from bench.core.dataset import Dataset, Step
from bench.data.parsing import expect_fields, integer, message, numbers, read_lines
from bench.core.errors import DataError
from estimators import Observation, Odometry

ODOMETRY_FIELDS = ("from", "to", "dx", "dy", "dtheta", "c_xx", "c_xy", "c_xt", "c_yy", "c_yt", "c_tt")
LANDMARK_FIELDS = ("pose", "landmark", "x", "y", "c_xx", "c_xy", "c_yy")


def victoria_park_path() -> Path:
    """Where the installed gtsam keeps victoria_park.txt."""
    try:
        import gtsam
    except ImportError as exc:  # pragma: no cover - gtsam is a dependency
        raise DataError(f"victoria-park needs gtsam installed ({exc})") from None
    path = Path(gtsam.__file__).parent / "Data" / "victoria_park.txt"
    if not path.is_file():
        raise DataError("the installed gtsam has no Data/victoria_park.txt", path=str(path))
    return path


def read_g2d(path: str | Path, name: str) -> Dataset:
    """A file of gtsam's ODOMETRY / LANDMARK lines as a Dataset."""
    path = str(path)
    steps_odometry: list[Odometry] = []
    pose_index: dict[int, int] = {}  # file pose id -> index along the path
    by_pose: dict[int, list[Observation]] = {}
    pending: list[tuple[int, int, Observation]] = []  # (line, pose id, observation)
    for lineno, tokens in read_lines(path):
        tag = tokens[0]
        where = dict(path=path, line=lineno, tag=tag)
        if tag == "ODOMETRY":
            expect_fields(tokens, ODOMETRY_FIELDS, **where)
            ids = [integer(t, n, **where) for t, n in zip(tokens[1:3], ODOMETRY_FIELDS[:2])]
            v = numbers(tokens[2:], ODOMETRY_FIELDS[2:], **where)
            a, b = ids
            if not pose_index:
                pose_index[a] = 0
            if a not in pose_index or pose_index[a] != len(steps_odometry):
                raise DataError(
                    f"{tag}: pose {a} does not continue the path (expected the last pose, "
                    f"{next(reversed(pose_index))})",
                    path=path,
                    line=lineno,
                )
            cov = [[v["c_xx"], v["c_xy"], v["c_xt"]], [v["c_xy"], v["c_yy"], v["c_yt"]],
                   [v["c_xt"], v["c_yt"], v["c_tt"]]]
            steps_odometry.append(
                message(lambda: Odometry([v["dx"], v["dy"], v["dtheta"]], cov), **where)
            )
            pose_index[b] = len(steps_odometry)
        elif tag == "LANDMARK":
            expect_fields(tokens, LANDMARK_FIELDS, **where)
            ids = [integer(t, n, **where) for t, n in zip(tokens[1:3], LANDMARK_FIELDS[:2])]
            v = numbers(tokens[2:], LANDMARK_FIELDS[2:], **where)
            pose_id, lid = ids
            cov = [[v["c_xx"], v["c_xy"]], [v["c_xy"], v["c_yy"]]]
            obs = message(lambda: Observation(lid, [v["x"], v["y"]], cov), **where)
            pending.append((lineno, pose_id, obs))
        else:
            raise DataError(f"unknown tag {tag!r} (expected ODOMETRY or LANDMARK)", path=path, line=lineno)
    if not steps_odometry:
        raise DataError("no ODOMETRY line", path=path)
    for lineno, pose_id, obs in pending:
        if pose_id not in pose_index:
            raise DataError(f"LANDMARK: pose {pose_id} is not on the path", path=path, line=lineno)
        by_pose.setdefault(pose_index[pose_id], []).append(obs)
    steps = tuple(
        Step(odo, tuple(by_pose.get(k + 1, ()))) for k, odo in enumerate(steps_odometry)
    )
    return Dataset(
        name=name,
        steps=steps,
        initial_observations=tuple(by_pose.get(0, ())),
    )


def load_victoria_park() -> Dataset:
    return read_g2d(victoria_park_path(), "victoria-park")
