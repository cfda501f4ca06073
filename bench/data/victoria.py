"""Victoria Park, from the copy inside the installed gtsam package (never copied here).

Format (gtsam's load2D): `ODOMETRY i j dx dy dtheta c_xx c_xy c_xt c_yy c_yt c_tt` (covariance,
upper triangle row by row) and `LANDMARK i l x y c_xx c_xy c_yy` (landmark l in the frame of
pose i, with its covariance). Pose and landmark ids share one id space; landmark ids are kept
(0..2**56 - 1, `bench.data.parsing.LANDMARK_ID`), pose ids are 0..2**64 - 1 as in gtsam.
The data set has no ground truth: its reference is the batch optimum. `read_g2d` reads any file
of this format (the `g2d:PATH` data set spec).
"""

from __future__ import annotations

from pathlib import Path

from bench.core.dataset import Dataset
from bench.core.errors import DataError
from bench.data.chain import Chain
from bench.data.parsing import LANDMARK_ID, POSE_ID, read_lines, record, unknown_tag
from estimators import Observation, Odometry

ODOMETRY_FIELDS = ("from", "to", "dx", "dy", "dtheta", "c_xx", "c_xy", "c_xt", "c_yy", "c_yt", "c_tt")
LANDMARK_FIELDS = ("pose", "landmark", "x", "y", "c_xx", "c_xy", "c_yy")


def gtsam_data(filename: str) -> Path:
    """Where the installed gtsam keeps `filename` of its Data/ folder."""
    try:
        import gtsam
    except ImportError as exc:  # pragma: no cover - gtsam is a dependency
        raise DataError(f"{filename} needs gtsam installed ({exc})") from None
    path = Path(gtsam.__file__).parent / "Data" / filename
    if not path.is_file():
        raise DataError(f"the installed gtsam has no Data/{filename}", path=str(path))
    return path


def victoria_park_path() -> Path:
    """Where the installed gtsam keeps victoria_park.txt."""
    return gtsam_data("victoria_park.txt")


def read_g2d(path: str | Path, name: str | None = None) -> Dataset:
    """A file of gtsam's ODOMETRY / LANDMARK lines as a Dataset (named `name`, else after the
    file). The ODOMETRY lines must chain into one path (`bench.data.chain`)."""
    path = str(path)
    chain = Chain()
    for lineno, tokens in read_lines(path):
        tag = tokens[0]
        if tag == "ODOMETRY":
            r = record(tokens, ODOMETRY_FIELDS, path=path, line=lineno)
            a, b = r.identifier("from", POSE_ID), r.identifier("to", POSE_ID)
            v = r.numbers(ODOMETRY_FIELDS[2:])
            cov = [[v["c_xx"], v["c_xy"], v["c_xt"]], [v["c_xy"], v["c_yy"], v["c_yt"]],
                   [v["c_xt"], v["c_yt"], v["c_tt"]]]
            chain.extend(r, a, b, r.build(lambda: Odometry([v["dx"], v["dy"], v["dtheta"]], cov)))
        elif tag == "LANDMARK":
            r = record(tokens, LANDMARK_FIELDS, path=path, line=lineno)
            pose_id, lid = r.identifier("pose", POSE_ID), r.identifier("landmark", LANDMARK_ID)
            v = r.numbers(LANDMARK_FIELDS[2:])
            cov = [[v["c_xx"], v["c_xy"]], [v["c_xy"], v["c_yy"]]]
            chain.observe(r, pose_id, r.build(lambda: Observation(lid, [v["x"], v["y"]], cov)))
        else:
            raise unknown_tag(tag, ("ODOMETRY", "LANDMARK"), path=path, line=lineno)
    return chain.dataset(path, name, "ODOMETRY")


def load_victoria_park() -> Dataset:
    """gtsam's Victoria Park, read from the installed gtsam package."""
    return read_g2d(victoria_park_path(), "victoria-park")
