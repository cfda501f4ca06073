"""Alignment (none, first pose, the least-squares SE(2) fit) and the relative pose error, alone and
against evo: where evo's 3-D fit and a true SE(2) fit agree (a planar path that a rigid motion of
the plane explains) and where they differ (a mirrored path, computed by hand)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from evo.core import metrics as evo_metrics
from evo.core.trajectory import PosePath3D
from hypothesis import given, settings
from hypothesis import strategies as st

from bench.core.alignment import align, transform
from bench.core.metrics import Evaluation, compute_metrics, position_rmse
from bench.core.relative_error import pairs_by_path, relative_pose_error
from estimators.models import wrap_angle

DISTANCES = (0.5, 2.0, 7.0)


def walk(seed: int, n: int = 120) -> np.ndarray:
    """A planar path of n poses: steps of 0.1-0.5 m, turning as it goes (headings wrapped)."""
    rng = np.random.default_rng(seed)
    heading = np.cumsum(rng.normal(0.0, 0.3, n))
    step = rng.uniform(0.1, 0.5, n)
    xy = np.cumsum(np.column_stack([step * np.cos(heading), step * np.sin(heading)]), axis=0)
    return np.column_stack([xy, wrap_angle(heading)])


def noisy(poses: np.ndarray, seed: int, sigma: tuple[float, float, float] = (0.05, 0.05, 0.02)) -> np.ndarray:
    out = poses + np.random.default_rng(seed).normal(size=poses.shape) * sigma
    out[:, 2] = wrap_angle(out[:, 2])
    return out


def evo_path(poses: np.ndarray) -> PosePath3D:
    """The planar poses as evo's 3-D poses (z = 0, a rotation about z), as a TUM file gives them."""
    matrices = []
    for x, y, theta in poses:
        m = np.eye(4)
        m[:2, :2] = [[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]]
        m[:2, 3] = x, y
        matrices.append(m)
    return PosePath3D(poses_se3=matrices)


def evo_statistic(metric, reference: np.ndarray, estimate: np.ndarray) -> float:
    metric.process_data((evo_path(reference), evo_path(estimate)))
    return metric.get_statistic(evo_metrics.StatisticsType.rmse)


angles = st.floats(min_value=-math.pi, max_value=math.pi, allow_nan=False)
shifts = st.floats(min_value=-100.0, max_value=100.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(angles, shifts, shifts, st.integers(0, 10_000))
def test_se2_recovers_a_known_rigid_transform_exactly(phi: float, tx: float, ty: float, seed: int) -> None:
    reference = walk(seed, 30)
    # the estimate is the reference moved by the inverse of (phi, t): aligning must find (phi, t)
    estimate = transform(transform(reference, 0.0, -np.array([tx, ty])), -phi, np.zeros(2))
    found = align(estimate, reference, "se2")
    assert wrap_angle(found.rotation - phi) == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(found.translation, [tx, ty], atol=1e-8)
    np.testing.assert_allclose(found.poses[:, :2], reference[:, :2], atol=1e-8)
    np.testing.assert_allclose(wrap_angle(found.poses[:, 2] - reference[:, 2]), 0.0, atol=1e-9)


def test_se2_is_the_least_squares_fit_and_never_a_reflection() -> None:
    reference = walk(1)
    estimate = noisy(transform(reference, 0.8, np.array([3.0, -2.0])), 2, (0.3, 0.3, 0.1))
    found = align(estimate, reference, "se2")
    best = position_rmse(found.poses, reference)
    for dphi in (-1e-3, 1e-3):  # a nudge of the rotation or the translation only makes it worse
        assert position_rmse(transform(found.poses, dphi, np.zeros(2)), reference) > best
    for shift in ([1e-3, 0.0], [0.0, -1e-3]):
        assert position_rmse(transform(found.poses, 0.0, np.array(shift)), reference) > best


def test_first_puts_the_first_pose_on_the_references() -> None:
    reference = walk(3)
    estimate = noisy(transform(reference, -2.5, np.array([10.0, 4.0])), 4)
    found = align(estimate, reference, "first")
    np.testing.assert_allclose(found.poses[0], reference[0], atol=1e-12)
    # the rest moved rigidly with it: distances from the first pose are kept
    np.testing.assert_allclose(np.linalg.norm(found.poses[:, :2] - found.poses[0, :2], axis=1),
                               np.linalg.norm(estimate[:, :2] - estimate[0, :2], axis=1), atol=1e-9)


def test_none_leaves_the_estimate_where_it_is() -> None:
    estimate = walk(5)
    found = align(estimate, walk(6), "none")
    assert found.rotation == 0.0 and found.translation == (0.0, 0.0)
    np.testing.assert_array_equal(found.poses, estimate)


def test_an_unknown_alignment_is_refused() -> None:
    with pytest.raises(ValueError, match="none, first, se2"):
        align(walk(0, 5), walk(0, 5), "sim3")


def test_ate_under_se2_equals_evos_ape_with_alignment_on_a_planar_path() -> None:
    reference = walk(7)
    estimate = noisy(transform(reference, 1.1, np.array([-5.0, 8.0])), 8)
    ours = compute_metrics(estimate, None, reference=reference, reference_landmarks=None,
                           evaluation=Evaluation("se2")).rmse
    moved = evo_path(estimate)
    moved.align(evo_path(reference))  # evo_ape --align: Umeyama in 3-D
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data((evo_path(reference), moved))
    assert ours == pytest.approx(ape.get_statistic(evo_metrics.StatisticsType.rmse), rel=1e-9)
    assert ours < 0.2 < position_rmse(estimate, reference)  # the fit took the transform out


def test_evos_3d_fit_mirrors_what_a_true_se2_fit_cannot() -> None:
    """The estimate is the reference mirrored in the x axis. Centred reference points (2, 0),
    (-2, 0), (0, 1), (0, -1); the estimate's (2, 0), (-2, 0), (0, -1), (0, 1). By hand: the SE(2)
    fit's rotation is atan2(sum p x q, sum p . q) = atan2(2 xy summed = 0, (x^2 - y^2) summed =
    8 - 2 = 6) = 0 and its translation the difference of the means, 0: the two points on the y
    axis stay 2 m from theirs, RMSE sqrt((0 + 0 + 4 + 4) / 4) = sqrt(2). evo's 3-D fit turns the
    plane over (pi about the x axis), which seen in the plane is the mirror: RMSE 0."""
    reference = np.array([[2.0, 0.0, 0.0], [-2.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]) + [5.0, 5.0, 0.0]
    estimate = reference * [1.0, -1.0, 1.0] + [0.0, 10.0, 0.0]  # mirrored about y = 5
    found = align(estimate, reference, "se2")
    assert found.rotation == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(found.translation, [0.0, 0.0], atol=1e-12)
    ours = compute_metrics(estimate, None, reference=reference, reference_landmarks=None,
                           evaluation=Evaluation("se2")).rmse
    assert ours == pytest.approx(math.sqrt(2.0), rel=1e-12)
    moved = evo_path(estimate)
    rotation, _, _ = moved.align(evo_path(reference))
    assert np.linalg.det(rotation[:2, :2]) == pytest.approx(-1.0)  # a reflection of the plane
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data((evo_path(reference), moved))
    assert ape.get_statistic(evo_metrics.StatisticsType.rmse) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("distance", DISTANCES)
def test_rpe_equals_evos_with_pairs_from_the_reference(distance: float) -> None:
    reference = walk(9, 300)
    estimate = noisy(reference, 10)
    ours = relative_pose_error(estimate, reference, distance)
    assert ours.pairs > 3
    for relation, value in ((evo_metrics.PoseRelation.translation_part, ours.translation),
                            (evo_metrics.PoseRelation.rotation_angle_deg, ours.rotation)):
        rpe = evo_metrics.RPE(relation, delta=distance, delta_unit=evo_metrics.Unit.meters, all_pairs=False,
                              pairs_from_reference=True)
        assert value == pytest.approx(evo_statistic(rpe, reference, estimate), rel=1e-9)
        assert len(rpe.delta_ids) == ours.pairs


def test_pairs_follow_the_path_along_the_reference() -> None:
    reference = np.column_stack([[0.0, 0.4, 1.0, 1.3, 2.1, 2.2, 2.4], np.zeros(7), np.zeros(7)])
    assert pairs_by_path(reference, 1.0) == [(0, 2), (2, 4)]  # 1.0 reached at pose 2, then 1.1 at 4
    assert pairs_by_path(reference, 3.0) == []
    assert relative_pose_error(reference, reference, 3.0).translation is None


def test_rpe_does_not_depend_on_a_rigid_transform_of_the_estimate() -> None:
    reference = walk(11, 200)
    estimate = noisy(reference, 12)
    moved = transform(estimate, 2.0, np.array([-30.0, 12.0]))
    for d in DISTANCES:
        a, b = relative_pose_error(estimate, reference, d), relative_pose_error(moved, reference, d)
        assert a.pairs == b.pairs and a.translation > 0
        assert b.translation == pytest.approx(a.translation, rel=1e-9)
        assert b.rotation == pytest.approx(a.rotation, rel=1e-9)
    for how in ("none", "first", "se2"):  # so every alignment reports the same RPE
        m = compute_metrics(moved, None, reference=reference, reference_landmarks=None,
                            evaluation=Evaluation(how, DISTANCES))
        assert [r.translation for r in m.rpe] == pytest.approx([relative_pose_error(estimate, reference, d).translation
                                                                for d in DISTANCES], rel=1e-9)


def test_rpe_of_a_known_drift() -> None:
    """A straight reference in steps of 0.25 m, an estimate that travels 1 % too far: each pair
    1 m apart along the reference is 1.01 m apart in the estimate, an error of 0.01 m, no turn."""
    x = np.arange(0.0, 20.01, 0.25)
    reference = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    estimate = reference * [1.01, 1.0, 1.0]
    result = relative_pose_error(estimate, reference, 1.0)
    assert result.pairs == 20
    assert result.translation == pytest.approx(0.01, rel=1e-9)
    assert result.rotation == 0.0


def test_compute_metrics_moves_the_map_with_the_alignment() -> None:
    reference = walk(13, 40)
    estimate = transform(reference, 0.5, np.array([1.0, 2.0]))
    landmarks = {1: np.array([3.0, 4.0]), 2: np.array([-1.0, 0.5])}
    seen = {i: transform(np.array([[*p, 0.0]]), 0.5, np.array([1.0, 2.0]))[0, :2] for i, p in landmarks.items()}
    m = compute_metrics(estimate, seen, reference=reference, reference_landmarks=landmarks,
                        evaluation=Evaluation("se2"))
    assert m.rmse == pytest.approx(0.0, abs=1e-9) and m.landmark_rmse == pytest.approx(0.0, abs=1e-9)
    unaligned = compute_metrics(estimate, seen, reference=reference, reference_landmarks=landmarks)
    assert unaligned.rmse > 1.0 and unaligned.landmark_rmse > 1.0 and unaligned.alignment == "none"
