"""The camera: field of view from the intrinsics, projection and back-projection as inverses,
the back-projection Jacobian against finite differences, the covariance against Monte Carlo,
and the floor-conic centre of an imaged circle against the circle's true centre."""

from __future__ import annotations

import numpy as np
import pytest

from bench.sim.camera import DEFAULT_CAMERA, Camera

CAM = DEFAULT_CAMERA
RNG = np.random.default_rng(31)


def _floor_points(n: int) -> np.ndarray:
    """Random floor points in front of the camera that it sees."""
    pts = np.column_stack([RNG.uniform(0.5, 8.0, 4 * n), RNG.uniform(-4.0, 4.0, 4 * n)])
    _, inside = CAM.project(pts)
    return pts[inside][:n]


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(a @ b / np.linalg.norm(a) / np.linalg.norm(b))))


def test_horizontal_field_of_view_is_150_degrees_across_the_image_edges():
    cy = CAM.centre[1]
    left, right = CAM.rays(np.array([[-0.5, cy], [CAM.width - 0.5, cy]]))
    axis = CAM.rotation[:, 2]
    assert _angle(left, axis) == pytest.approx(75.0, abs=1e-9)
    assert _angle(right, axis) == pytest.approx(75.0, abs=1e-9)
    assert CAM.focal == pytest.approx(CAM.K[1, 1])  # square pixels


def test_the_optical_axis_points_down_by_the_tilt_and_forward():
    axis = CAM.rotation[:, 2]
    assert np.degrees(np.arcsin(-axis[2])) == pytest.approx(CAM.tilt_deg)
    assert axis[0] > 0 and axis[1] == pytest.approx(0.0)
    assert np.allclose(CAM.rotation.T @ CAM.rotation, np.eye(3))
    assert np.linalg.det(CAM.rotation) == pytest.approx(1.0)


def test_projection_and_back_projection_are_inverses():
    pts = _floor_points(200)
    uv, inside = CAM.project(pts)
    assert inside.all()
    back, hits = CAM.backproject(uv)
    assert hits.all()
    assert np.allclose(back, pts, atol=1e-9)


def test_pixels_above_the_horizon_do_not_meet_the_floor():
    uv = np.array([[160.0, 0.0], [10.0, 2.0]])
    xy, hits = CAM.backproject(uv)
    assert not hits.any()
    assert np.isnan(xy).all()


def test_a_point_behind_the_camera_is_not_in_view():
    _, inside = CAM.project(np.array([[-3.0, 0.0], [0.2, 30.0]]))
    assert not inside.any()


def test_backprojection_jacobian_matches_finite_differences():
    uv, _ = CAM.project(_floor_points(30))
    jac = CAM.backproject_jacobian(uv)
    eps = 1e-4
    for k in range(2):
        step = np.zeros(2)
        step[k] = eps
        plus, _ = CAM.backproject(uv + step)
        minus, _ = CAM.backproject(uv - step)
        assert np.allclose(jac[:, :, k], (plus - minus) / (2 * eps), rtol=1e-5, atol=1e-9)


def test_covariance_matches_monte_carlo_of_pixel_noise():
    uv, _ = CAM.project(np.array([[2.0, 0.5]]))
    sigma = 0.3
    cov = CAM.backproject_covariance(uv, sigma**2 * np.eye(2))[0]
    noise = np.random.default_rng(5).normal(0.0, sigma, (40000, 2))
    samples, _ = CAM.backproject(uv + noise)
    empirical = np.cov(samples.T)
    assert np.allclose(empirical, cov, rtol=0.05, atol=1e-8)
    assert np.all(np.linalg.eigvalsh(cov) > 0)


def test_floor_uncertainty_grows_with_range():
    uv, _ = CAM.project(np.array([[1.0, 0.0], [3.0, 0.0], [6.0, 0.0]]))
    cov = CAM.backproject_covariance(uv, np.eye(2))
    spread = [np.trace(c) for c in cov]
    assert spread[0] < spread[1] < spread[2]


def _imaged_ellipse(centre: np.ndarray, radius: float):
    """The exact image of a floor circle: its conic mapped by the homography, as (centre,
    semi-axes, angle)."""
    c = np.diag([1.0, 1.0, 0.0])
    c[:2, 2] = c[2, :2] = -centre
    c[2, 2] = centre @ centre - radius**2
    h_inv = CAM.homography_inv
    img = h_inv.T @ c @ h_inv
    a, b = img[:2, :2], img[:2, 2]
    m = np.linalg.solve(a, -b)
    k = m @ a @ m - img[2, 2]
    evals, evecs = np.linalg.eigh(a / k)
    axes = 1.0 / np.sqrt(evals)
    order = np.argsort(-axes)
    major = evecs[:, order[0]]
    return m, axes[order], float(np.arctan2(major[1], major[0]))


@pytest.mark.parametrize("centre", [[1.0, 0.0], [2.5, -0.8], [4.0, 1.5]])
def test_the_circles_image_and_its_inverse_recover_a_circles_centre_and_the_ellipse_centre_is_biased(centre):
    centre = np.array(centre)
    m, axes, angle = _imaged_ellipse(centre, 0.1)
    got_m, got_axes, got_angle = CAM.circle_images(centre[None], 0.1)
    np.testing.assert_allclose(got_m[0], m, atol=1e-9)
    np.testing.assert_allclose(got_axes[0], axes, atol=1e-9)
    assert np.isclose(np.cos(2 * (got_angle[0] - angle)), 1.0)  # the same axis, either direction
    recovered = CAM.circle_centre_on_floor(m[None], 0.1)
    assert np.allclose(recovered[0], centre, atol=1e-9)
    true_px, _ = CAM.project(centre)
    assert np.linalg.norm(m - true_px[0]) > 1e-3  # the naive centre really is off
    naive, _ = CAM.backproject(m[None])
    assert np.linalg.norm(naive[0] - centre) > 1e-4


def test_floor_roi_excludes_the_body_the_far_rows_and_above_the_horizon():
    roi = CAM.floor_roi()
    assert roi.shape == (CAM.height, CAM.width)
    uv = np.argwhere(roi)[:, ::-1].astype(float)
    xy, hits = CAM.backproject(uv)
    assert hits.all()
    ahead = xy - CAM.position[:2]
    assert np.all(ahead[:, 0] > 0)
    assert np.all(np.hypot(*ahead.T) <= CAM.max_range + 1e-9)
    near = CAM.floor_roi(max_range=3.0)
    assert near.sum() < roi.sum() and not (near & ~roi).any()


@pytest.mark.parametrize(
    "kwargs", [{"width": 1}, {"hfov_deg": 180.0}, {"hfov_deg": 0.0}, {"mount_height": 0.0}]
)
def test_bad_camera_parameters_are_refused(kwargs):
    with pytest.raises(ValueError, match="Camera"):
        Camera(**kwargs)
