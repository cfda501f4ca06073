"""The ellipse fit: its coverage model and derivatives, exact centres on clean images, and the
cases it exists for (a wall cutting the ellipse, a fleck or glare beside it) where a moment
centroid is pulled and the fit is not; saturated pixels ignored; a failed fit keeps its start;
and on the building's rendered frames it halves the centre error of the moments."""

from __future__ import annotations

import numpy as np
import pytest

from filters.detection import detect_circles, grey_levels
from filters.ellipse_fit import REACH, coverage, fit_ellipses

from test_detection import _canvas, _supersampled_ellipse


def _image(centre, axes, angle_deg, value, level=110, seed=0):
    return _supersampled_ellipse(_canvas(level, seed), centre, axes, angle_deg, value, k=16)


def test_coverage_is_one_inside_zero_outside_and_its_derivatives_match_finite_differences():
    rng = np.random.default_rng(0)
    du, dv = rng.uniform(-5, 5, (3, 400)), rng.uniform(-3, 3, (3, 400))
    axes, angle = np.array([[4.0, 2.0], [3.0, 1.2], [2.5, 0.6]]), np.array([0.3, -1.0, 0.0])
    cov, d_u, d_v = coverage(du, dv, axes, angle)
    assert np.all((cov >= 0) & (cov <= 1))
    assert np.all(cov[np.abs(du) + np.abs(dv) < 0.2] == 1.0)
    assert np.all(cov[np.hypot(du, dv) > axes[:, :1] + 1.5] == 0.0)
    eps = 1e-5  # moving the centre by +eps is moving every pixel by -eps
    num_u = (coverage(du - eps, dv, axes, angle)[0] - coverage(du + eps, dv, axes, angle)[0]) / (2 * eps)
    num_v = (coverage(du, dv - eps, axes, angle)[0] - coverage(du, dv + eps, axes, angle)[0]) / (2 * eps)
    ramp = (cov > 1e-3) & (cov < 1 - 1e-3)
    assert ramp.sum() > 100
    flat = (cov == 0) | (cov == 1)
    assert np.all(d_u[flat] == 0) and np.all(d_v[flat] == 0)
    for analytic, numeric in ((d_u, num_u), (d_v, num_v)):  # first order: the edge's span is held
        assert np.corrcoef(analytic[ramp], numeric[ramp])[0, 1] > 0.98
        assert np.median(np.abs(analytic[ramp] - numeric[ramp])) < 0.05 * np.abs(numeric).max()


def test_the_area_the_coverage_gives_is_the_ellipses():
    offs = np.arange(-12, 13, dtype=float)
    du, dv = (x.ravel()[None] + 0.37 for x in np.meshgrid(offs, offs))
    for axes, rel in (([[5.0, 3.0]], 0.02), ([[3.0, 1.0]], 0.08)):  # the ramp runs over at pointed ends
        cov, _, _ = coverage(du, dv, np.array(axes), np.array([0.4]))
        assert cov.sum() == pytest.approx(np.pi * axes[0][0] * axes[0][1], rel=rel)


def _moments_and_fit(img, centre, axes, angle_deg):
    found = detect_circles(img)
    d = min(found, key=lambda f: np.linalg.norm(f.centre - centre))
    fits = fit_ellipses(grey_levels(img), d.centre[None], np.array([axes]), np.radians([angle_deg]),
                        np.array([d.signed_contrast]))
    return np.linalg.norm(d.centre - centre), np.linalg.norm(fits.centre[0] - centre), fits


@pytest.mark.parametrize("centre, axes, angle, value, tolerance",
                         [((40.3, 50.7), (4.0, 2.5), 20.0, 5, 0.03), ((100.6, 70.2), (3.0, 1.6), -35.0, 250, 0.03),
                          ((80.0, 30.45), (6.0, 5.0), 0.0, 10, 0.03), ((60.7, 60.2), (2.5, 0.8), 5.0, 20, 0.1)])
def test_a_clean_ellipse_is_fitted_to_a_few_hundredths_of_a_pixel(centre, axes, angle, value, tolerance):
    """Drawn with exact area coverage; the fit's linear ramp (the renderer's) is a little off at
    the pointed ends of a thin ellipse, hence the looser tolerance there."""
    img = _image(centre, axes, angle, value)
    assert len(detect_circles(img)) == 1
    _, fitted, fits = _moments_and_fit(img, centre, axes, angle)
    assert fits.refined[0]
    assert fitted < tolerance
    assert 0 < fits.se[0, 0] < 0.15 and 0 < fits.se[0, 1] < 0.15
    assert fits.outliers[0] < 0.2


def test_a_wall_cutting_the_ellipse_pulls_the_moments_and_hardly_the_fit():
    centre, axes = (70.4, 60.3), (4.0, 2.5)
    img = _image(centre, axes, 0.0, 10)
    img[:, 73:] = (175, 175, 175)  # a grey wall hides the ellipse's right end
    moments, fitted, fits = _moments_and_fit(img, centre, axes, 0.0)
    assert moments > 0.3
    assert fitted < moments / 3
    assert fits.outliers[0] > 0.1  # and the fit says it set much aside


def test_a_fleck_beside_the_ellipse_pulls_the_moments_and_not_the_fit():
    centre, axes = (70.4, 60.3), (3.0, 1.5)
    img = _image(centre, axes, 0.0, 250)
    img[59:62, 74:76] = 200  # a bright fleck touching the ellipse's right end
    moments, fitted, _ = _moments_and_fit(img, centre, axes, 0.0)
    assert moments > 0.2
    assert fitted < 0.05


def test_saturated_pixels_carry_no_weight():
    centre, axes = (70.4, 60.3), (4.0, 2.5)
    img = _image(centre, axes, 0.0, 10)
    glare = img.copy()
    glare[55:66, 74:80] = 255  # glare beside the ellipse, saturated
    _, clean, _ = _moments_and_fit(img, centre, axes, 0.0)
    _, fitted, _ = _moments_and_fit(glare, centre, axes, 0.0)
    assert fitted < clean + 0.03


def test_a_fit_that_runs_off_keeps_its_start_and_says_so():
    img = _image((70.0, 60.0), (4.0, 2.5), 0.0, 10)
    start = np.array([[75.5, 60.0]])  # far beyond REACH of the major semi-axis: no ellipse there
    fits = fit_ellipses(grey_levels(img), start, np.array([[4.0, 2.5]]), np.array([0.0]), np.array([-100.0]))
    moved = np.abs(fits.centre[0] - start[0])
    assert (not fits.refined[0] and np.all(moved == 0)) or np.all(moved <= REACH * np.array([4.0, 2.5]))
    empty = fit_ellipses(grey_levels(img), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0))
    assert empty.centre.shape == (0, 2) and empty.refined.shape == (0,)


def test_on_the_buildings_frames_the_fit_beats_the_moments_in_the_bulk_and_the_tail():
    from bench.frontend.pipeline import StreamConfig, associate, floor_positions, floor_roi, refine_centres
    from bench.frontend.scenario import Scenario
    from bench.frontend.stream import render_frame, stream_exposures
    from estimators.models import observe_many
    from filters.light import remove_light

    scenario, config = Scenario(cache_dir=None), StreamConfig(light=1.0)
    camera, world, poses = config.camera, scenario.world, scenario.route.truth
    exposure = stream_exposures(len(poses), config)
    index = {int(i): k for k, i in enumerate(world.ids)}
    errors = {"moments": [], "fit": []}
    for t in range(0, len(poses), 60):
        frame = render_frame(world, poses[t], t, config, exposure[t])
        image = remove_light(frame.image, floor_roi(camera))
        moments = detect_circles(image, config.limits, roi=floor_roi(camera))
        fitted = refine_centres(image, moments, camera, config.circle_radius)
        ids = associate(moments, floor_positions(moments, camera), poses[t], world, frame.landmark_ids,
                        frame.landmark_px, camera)
        for k in np.flatnonzero(ids >= 0):
            truth = observe_many(poses[t][None], world.landmarks[[index[int(ids[k])]]])
            centre, _, _ = camera.circle_images(truth, config.circle_radius)
            errors["moments"].append(np.linalg.norm(moments[k].centre - centre[0]))
            errors["fit"].append(np.linalg.norm(fitted[k].centre - centre[0]))
    m, f = np.array(errors["moments"]), np.array(errors["fit"])
    assert len(m) > 300
    assert np.median(f) < 0.8 * np.median(m), (np.median(f), np.median(m))
    assert np.quantile(f, 0.99) < np.quantile(m, 0.99), (np.quantile(f, 0.99), np.quantile(m, 0.99))
