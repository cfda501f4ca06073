"""TUM trajectory files: our writer and reader, and evo reading them to the same RMSE."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from evo.core import metrics as evo_metrics
from evo.core.trajectory import PoseTrajectory3D
from evo.tools import file_interface

from bench.core.errors import DataError
from bench.core.metrics import position_rmse
from bench.data.tum import read_tum, write_tum
from estimators.models import wrap_angle


def poses(seed: int, n: int = 200) -> np.ndarray:
    rng = np.random.default_rng(seed)
    p = np.cumsum(rng.normal(size=(n, 3)) * [0.5, 0.5, 0.3], axis=0)
    return p  # headings unwrapped on purpose: the file must carry them modulo 2 pi


def test_round_trip(tmp_path: Path) -> None:
    p = poses(0)
    write_tum(tmp_path / "a.tum", p)
    stamps, back = read_tum(tmp_path / "a.tum")
    np.testing.assert_array_equal(stamps, np.arange(len(p)))
    np.testing.assert_array_equal(back[:, :2], p[:, :2])
    np.testing.assert_allclose(wrap_angle(back[:, 2] - p[:, 2]), 0.0, atol=1e-12)


def test_lines_are_what_evo_expects(tmp_path: Path) -> None:
    write_tum(tmp_path / "a.tum", poses(1, 5))
    for line in (tmp_path / "a.tum").read_text().splitlines():
        fields = line.split(" ")
        assert len(fields) == 8 and float(fields[3]) == 0.0  # one space apart, z = 0


def test_evo_reads_our_yaw(tmp_path: Path) -> None:
    p = poses(2, 50)
    write_tum(tmp_path / "a.tum", p)
    traj = file_interface.read_tum_trajectory_file(str(tmp_path / "a.tum"))
    yaw = np.array([np.arctan2(m[1, 0], m[0, 0]) for m in traj.poses_se3])
    np.testing.assert_allclose(wrap_angle(yaw - p[:, 2]), 0.0, atol=1e-12)
    np.testing.assert_allclose(traj.positions_xyz[:, :2], p[:, :2], rtol=0, atol=0)


def test_our_rmse_equals_evo_ape(tmp_path: Path) -> None:
    ref = poses(3)
    est = ref + np.random.default_rng(4).normal(size=ref.shape) * [0.2, 0.4, 0.05]
    write_tum(tmp_path / "reference.tum", ref)
    write_tum(tmp_path / "est.tum", est)
    traj_ref = file_interface.read_tum_trajectory_file(str(tmp_path / "reference.tum"))
    traj_est = file_interface.read_tum_trajectory_file(str(tmp_path / "est.tum"))
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data((traj_ref, traj_est))
    assert position_rmse(est, ref) == pytest.approx(ape.get_statistic(evo_metrics.StatisticsType.rmse), rel=1e-12)


def test_reader_takes_a_full_quaternion_from_another_tool(tmp_path: Path) -> None:
    """A file evo writes (with the quaternion of a 3-D pose whose yaw is 0.7) reads as yaw 0.7."""
    angle = 0.7
    m = np.eye(4)
    m[:2, :2] = [[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]]
    m[:3, 3] = [1.0, 2.0, 0.0]
    traj = PoseTrajectory3D(poses_se3=[m], timestamps=np.array([5.0]))
    file_interface.write_tum_trajectory_file(str(tmp_path / "evo.tum"), traj)
    stamps, back = read_tum(tmp_path / "evo.tum")
    assert stamps[0] == 5.0
    np.testing.assert_allclose(back[0], [1.0, 2.0, angle], atol=1e-12)


@pytest.mark.parametrize(
    "line, pattern",
    [
        ("1 1 2 0 0 0 0", "truncated line.*qw"),
        ("1 1 2 0 0 0 0 1 9", "too many"),
        ("1 1 x 0 0 0 0 1", "field y is not a number"),
        ("1 1 2 0 0 0 0 0", "quaternion is zero"),
        ("0 1 2 0 0 0 0 1", r"timestamp 0\.0 does not follow 0\.0 of line 1"),
        ("-1 1 2 0 0 0 0 1", r"timestamp -1\.0 does not follow 0\.0 of line 1"),
        ("1 1 2 0 0 0 1e-300 1e-300", None),
    ],
)
def test_bad_lines(tmp_path: Path, line: str, pattern: str | None) -> None:
    """Each bad line is a DataError at its line; a tiny quaternion (pattern None) is no error:
    it is normalised without underflowing to zero (yaw pi/2)."""
    path = tmp_path / "bad.tum"
    path.write_text("0 0 0 0 0 0 0 1\n" + line + "\n")
    if pattern is None:
        assert read_tum(path)[1][1, 2] == pytest.approx(np.pi / 2)
        return
    with pytest.raises(DataError, match=pattern) as info:
        read_tum(path)
    assert str(info.value).startswith(f"{path}:2: ")


def test_only_comments_is_no_trajectory(tmp_path: Path) -> None:
    path = tmp_path / "c.tum"
    path.write_text("# timestamp x y z qx qy qz qw\n")
    with pytest.raises(DataError, match="no pose line"):
        read_tum(path)


def test_writer_refuses_timestamps_the_reader_would_refuse(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="increase strictly"):
        write_tum(tmp_path / "a.tum", poses(5, 3), np.array([0.0, 1.0, 1.0]))
