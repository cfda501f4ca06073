"""The Victoria Park loader (gtsam's Data/victoria_park.txt) and its g2d parser on bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bench.data import load
from bench.data.victoria import read_g2d, victoria_park_path
from bench.core.errors import DataError
from estimators.models import compose


@pytest.fixture(scope="module")
def victoria():
    return load("victoria-park")


def raw_lines() -> list[list[str]]:
    return [line.split() for line in victoria_park_path().read_text().splitlines() if line.strip()]


def test_counts(victoria) -> None:
    assert victoria.name == "victoria-park"
    assert len(victoria.steps) == 6968
    assert victoria.n_observations == 3640
    assert len(victoria.landmark_ids()) == 151
    assert victoria.truth is None


def test_ids_and_frames_follow_the_file(victoria) -> None:
    rows = raw_lines()
    odometry = [r for r in rows if r[0] == "ODOMETRY"]
    landmark_rows = [r for r in rows if r[0] == "LANDMARK"]
    pose_ids = [int(odometry[0][1])] + [int(r[2]) for r in odometry]
    # Poses and landmarks share one id space: the landmark ids are kept and never name a pose.
    assert victoria.landmark_ids() == {int(r[2]) for r in landmark_rows}
    assert not victoria.landmark_ids() & set(pose_ids)
    # Each observation sits at the step reaching its pose, x, y in the robot frame as written.
    index = {pid: k for k, pid in enumerate(pose_ids)}
    per_pose = [victoria.initial_observations] + [s.observations for s in victoria.steps]
    for row in landmark_rows[::97]:
        obs = per_pose[index[int(row[1])]]
        match = [o for o in obs if o.landmark == int(row[2])]
        assert match and any(np.allclose(o.xy, [float(row[3]), float(row[4])]) for o in match)
    step = victoria.steps[100].odometry
    row = odometry[100]
    np.testing.assert_array_equal(step.delta, [float(v) for v in row[3:6]])
    c = [float(v) for v in row[6:12]]
    np.testing.assert_array_equal(step.cov, [[c[0], c[1], c[2]], [c[1], c[3], c[4]], [c[2], c[4], c[5]]])


def test_dead_reckoning_stays_in_the_park(victoria) -> None:
    """Integrated odometry stays within a few hundred metres (the park is ~300 m across): a
    swapped field or a wrong sign would send it far away or keep it at the origin."""
    pose, far = np.zeros(3), 0.0
    for s in victoria.steps:
        pose = compose(pose, s.odometry.delta)
        far = max(far, float(np.hypot(pose[0], pose[1])))
    assert 50.0 < far < 1000.0


G2D_BAD = {
    "truncated": ("ODOMETRY 0 1 0.1 0 0 0.01 0 0 0.01 0\n", 1, "truncated line.*c_tt"),
    "truncated ids": ("ODOMETRY 0\n", 1, "truncated line, 1 of 11 fields .missing: to, dx"),
    "trailing field": ("ODOMETRY 0 1 0.1 0 0 0.01 0 0 0.01 0 0.01 5\n", 1, "1 field.s. too many after c_tt"),
    "non-numeric": ("ODOMETRY 0 1 0.1 zero 0 0.01 0 0 0.01 0 0.01\n", 1, "field dy is not a number"),
    "nan": ("ODOMETRY 0 1 0.1 0 nan 0.01 0 0 0.01 0 0.01\n", 1, "field dtheta is not finite"),
    "not PSD": ("ODOMETRY 0 1 0.1 0 0 0.01 0 0 -0.01 0 0.01\n", 1, "positive definite"),
    "unknown tag": ("ODOMETRY 0 1 0.1 0 0 0.01 0 0 0.01 0 0.01\nPOINT 1 2\n", 2, "unknown tag 'POINT'"),
    "broken chain": (
        "ODOMETRY 0 1 0.1 0 0 0.01 0 0 0.01 0 0.01\nODOMETRY 5 6 0.1 0 0 0.01 0 0 0.01 0 0.01\n", 2,
        "pose 5 does not continue the path",
    ),
    "landmark off the path": (
        "ODOMETRY 0 1 0.1 0 0 0.01 0 0 0.01 0 0.01\nLANDMARK 9 7 1 2 0.4 0 0.4\n", 2, "pose 9 is not on the path",
    ),
}


@pytest.mark.parametrize("case", G2D_BAD)
def test_bad_g2d_input_names_file_and_line(tmp_path: Path, case: str) -> None:
    text, line, pattern = G2D_BAD[case]
    path = tmp_path / "bad.txt"
    path.write_text(text)
    with pytest.raises(DataError, match=pattern) as info:
        read_g2d(path, "bad")
    assert str(info.value).startswith(f"{path}:{line}: ")


def test_the_g2d_spec_reads_a_file_of_the_format_named_after_it(tmp_path: Path) -> None:
    path = tmp_path / "loop.txt"
    path.write_text("ODOMETRY 3 4 0.1 0 0 0.01 0 0 0.01 0 0.01\nLANDMARK 4 9 1 2 0.4 0 0.4\n"
                    "LANDMARK 3 9 1.1 2 0.4 0 0.4\n")
    d = load(f"g2d:{path}")
    assert d.name == "loop" and len(d.steps) == 1
    assert [o.landmark for o in d.initial_observations] == [9] and [o.landmark for o in d.steps[0].observations] == [9]


@pytest.mark.parametrize("second, pattern", [("ODOMETRY 1 0", "pose 0 is already on the path"),
                                             ("ODOMETRY 1 1", "pose 1 is already on the path")])
def test_a_path_never_revisits_a_pose_id(tmp_path: Path, second: str, pattern: str) -> None:
    """Before, a revisited id silently moved the observations made at it to the later pose."""
    rest = " 0.1 0 0 0.01 0 0 0.01 0 0.01\n"
    path = tmp_path / "bad.txt"
    path.write_text("ODOMETRY 0 1" + rest + second + rest)
    with pytest.raises(DataError, match=pattern) as info:
        read_g2d(path)
    assert str(info.value).startswith(f"{path}:2: ")
