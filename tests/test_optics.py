"""A blurring lens and the front-end made for it (`Optics`): the renderer's point-spread function,
the ellipse fit that models the same blur, the small-blob seed stage that finds blurred circles
the first stage misses, and a stream hash that the default optics leave as it was."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from bench.core.errors import ConfigError
from bench.frontend import pipeline
from bench.frontend.pipeline import Optics, StreamConfig
from bench.sim.camera import DEFAULT_CAMERA as CAM
from bench.sim.render import demo_world, render
from filters.detection import BlobSeeds, detect_circles, grey_levels
from filters.ellipse_fit import REACH, blur_matrix, fit_ellipses

from test_detection import _canvas, _supersampled_ellipse
from test_frontend import _detection, _world


def _blurred(img: np.ndarray, psf: float = 0.7) -> np.ndarray:
    f = img.astype(np.float32)
    return np.stack([cv2.GaussianBlur(f[..., c], (0, 0), psf) for c in range(3)], -1)


@pytest.mark.parametrize("psf", [0.5, 0.7, 1.3])
def test_the_fits_blur_is_opencvs_gaussian_blur(psf):
    offsets = np.arange(-9, 10, dtype=float)
    window = np.random.default_rng(1).uniform(0, 1, (len(offsets), len(offsets))).astype(np.float32)
    window[:, :2] = window[:, -2:] = window[:2] = window[-2:] = 0  # the fit's coverage: nothing at the border
    want = cv2.GaussianBlur(window, (0, 0), psf, borderType=cv2.BORDER_CONSTANT)
    blur = blur_matrix(offsets, psf)  # rows are v, columns u
    np.testing.assert_allclose(blur @ window @ blur, want, atol=1e-5)


def test_a_thin_blurred_ellipse_is_fitted_with_the_blur_and_worse_without_it():
    rng = np.random.default_rng(0)
    errors = {0.0: [], 0.7: []}
    refined = {0.0: 0, 0.7: 0}
    axes = (2.5, 0.6)  # a far circle's image: thinner than two pixels
    for k in range(40):
        centre = np.array([50.0, 40.0]) + rng.uniform(0, 1, 2)
        angle = rng.uniform(-10, 10)
        img = _blurred(_supersampled_ellipse(np.full((120, 160, 3), 110, np.uint8), centre, axes, angle, 10, k=16))
        img = np.clip(img + rng.normal(0, 1.0, img.shape[:2] + (1,)), 0, 255).astype(np.uint8)
        start = centre + rng.normal(0, 0.05, 2)
        for psf in errors:
            fit = fit_ellipses(grey_levels(img), start[None], np.array([axes]), np.radians([angle]),
                               np.array([-60.0]), psf)
            refined[psf] += int(fit.refined[0])
            errors[psf].append(np.linalg.norm(fit.centre[0] - centre))
    assert refined[0.7] == 40
    assert np.median(errors[0.7]) < 0.06
    assert np.median(errors[0.0]) > 1.5 * np.median(errors[0.7])  # the sharp model is biased on a blurred image


def test_the_small_blob_stage_finds_blurred_circles_the_first_stage_misses_and_nothing_twice():
    img = _canvas()
    small = [(30.3, 40.6), (70.8, 40.2), (110.4, 80.7), (50.5, 90.1)]
    for i, centre in enumerate(small):
        img = _supersampled_ellipse(img, centre, (1.4, 0.5), 10 * i, 10 if i % 2 else 240, k=16)
    big = (130.2, 30.3)
    img = _supersampled_ellipse(img, big, (5.0, 3.0), 0, 10, k=16)
    img = np.clip(_blurred(img) + 0.5, 0, 255).astype(np.uint8)
    first = detect_circles(img)
    assert [tuple(np.round(d.centre)) for d in first] == [(130.0, 30.0)]  # the small ones peak under 70
    both = detect_circles(img, blobs=BlobSeeds())
    assert len(both) == 5
    for centre in small + [big]:
        assert min(np.linalg.norm(d.centre - centre) for d in both) < 0.15
    assert all(d.contrast >= BlobSeeds().min_contrast for d in both)
    assert detect_circles(np.clip(_blurred(_canvas(seed=3)), 0, 255).astype(np.uint8), blobs=BlobSeeds()) == []


def test_the_lens_blurs_the_light_but_not_the_sensor_noise_and_keeps_the_exposure():
    world = demo_world()
    pose = np.array([2.0, 0.0, 0.0])
    sharp = render(world, pose, 1.0, np.random.default_rng(4))
    soft = render(world, pose, 1.0, np.random.default_rng(4), psf=0.7)
    for a, b in ((sharp.diffuse, soft.diffuse), (sharp.image, soft.image)):
        assert abs(float(a.mean()) - float(b.mean())) < 0.5  # blur moves light, it does not make any

    def detail(img: np.ndarray) -> float:
        return float(np.var(cv2.Laplacian(grey_levels(img), cv2.CV_32F)))

    assert detail(soft.diffuse) < 0.6 * detail(sharp.diffuse)
    noise_only = render(demo_world(), pose, 0.0, np.random.default_rng(4), exposure=1e-6, psf=0.7)
    assert np.std(noise_only.image.astype(float)) > 1.0  # ~2.6 grey levels of noise, clipped at black
    assert np.array_equal(soft.landmark_ids, sharp.landmark_ids) and np.array_equal(soft.floor, sharp.floor)
    with pytest.raises(ValueError, match="psf >= 0"):
        render(world, pose, 1.0, np.random.default_rng(4), psf=-1.0)


def test_the_default_optics_leave_the_streams_hash_and_others_change_it():
    assert StreamConfig().hash_text() == repr(StreamConfig())
    assert StreamConfig().psf == 0.0 and StreamConfig(optics=Optics()).psf == Optics().psf > 0
    hashes = {StreamConfig(optics=o).hash_text() for o in (None, Optics(), Optics(psf=0.7), Optics(grow=0.0),
                                                           Optics(blobs=BlobSeeds(contrast=8.0)))}
    assert len(hashes) == 5
    with pytest.raises(ConfigError, match="Optics.psf"):
        Optics(psf=0.0)


def test_a_blurring_lens_widens_a_far_circles_image_by_grow_pixels_and_no_more():
    where = np.array([[7.5, 0.4]])  # a far circle: its image is thinner than a pixel
    world = _world(where.tolist())
    centre, axes, angle = CAM.circle_images(where, pipeline.CIRCLE_RADIUS)
    assert axes[0, 1] < 0.5
    px = CAM.project(where)[0]
    across = np.array([-np.sin(angle[0]), np.cos(angle[0])])
    for off, sharp, blurred in ((0.0, 100, 100), (axes[0, 1] + 0.4, -1, 100), (axes[0, 1] + 1.0, -1, -1)):
        det = [_detection(centre[0] + off * across, axes[0], angle[0])]
        floor = pipeline.floor_positions(det, CAM)
        args = (det, floor, np.zeros(3), world, np.array([100]), px, CAM)
        assert pipeline.associate(*args).tolist() == [sharp], off
        assert pipeline.associate(*args, grow=Optics().grow).tolist() == [blurred], off
    with pytest.raises(ConfigError, match="Optics.grow"):
        Optics(grow=-1.0)


def _circle_on_a_curved_floor(rng: np.random.Generator, axes=(4.0, 2.8), angle=15.0) -> tuple[np.ndarray, np.ndarray]:
    """A near circle's blurred image on a floor whose brightness curves across the window (a
    quadratic, the flank of a highlight), with sensor noise; and its true centre."""
    centre = np.array([60.0, 50.0]) + rng.uniform(0, 1, 2)
    disc = _supersampled_ellipse(np.zeros((100, 120, 3), np.uint8), centre, axes, angle, 70, k=16).astype(float)
    v, u = np.mgrid[:100, :120]
    du, dv = u - centre[0] - 6.0, v - centre[1] + 2.0
    img = 90.0 - disc + (0.5 * (du**2 + 0.6 * du * dv + 0.5 * dv**2))[..., None]
    img = _blurred(np.clip(img, 0, 255).astype(np.uint8), 0.9) + rng.normal(0, 1.0, (100, 120, 1))
    return np.clip(np.round(img), 0, 255).astype(np.uint8), centre


def test_a_quadratic_floor_holds_the_curve_a_plane_leaves_to_the_centre():
    rng = np.random.default_rng(3)
    axes, angle = (4.0, 2.8), 15.0
    errors: dict[int, list[float]] = {1: [], 2: []}
    residuals: dict[int, list[float]] = {1: [], 2: []}
    for _ in range(20):
        img, centre = _circle_on_a_curved_floor(rng, axes, angle)
        start = centre + rng.normal(0, 0.1, 2)
        for degree in errors:
            fit = fit_ellipses(grey_levels(img), start[None], np.array([axes]), np.radians([angle]),
                               np.array([-60.0]), 0.9, background=degree)
            errors[degree].append(np.linalg.norm(fit.centre[0] - centre))
            residuals[degree].append(fit.noise[0])
    assert np.median(errors[2]) < 0.02
    assert np.median(errors[1]) > 2.5 * np.median(errors[2])
    assert np.median(residuals[1]) > 2.0 * np.median(residuals[2])  # what the plane cannot hold stays in its residuals
    with pytest.raises(ValueError, match="background must be 1"):
        fit_ellipses(grey_levels(img), start[None], np.array([axes]), np.radians([angle]), np.array([-60.0]),
                     background=3)


def test_a_bounded_fit_keeps_its_bounded_optimum_where_the_plain_fit_falls_back_to_its_start():
    rng = np.random.default_rng(5)
    axes, angle = (3.0, 1.2), 0.0
    centre = np.array([50.3, 40.6])
    img = _blurred(_supersampled_ellipse(np.full((90, 110, 3), 110, np.uint8), centre, axes, angle, 20, k=16), 0.9)
    img = np.clip(img + rng.normal(0, 1.0, (90, 110, 1)), 0, 255).astype(np.uint8)
    reach = REACH * np.array(axes)

    def fits(start: np.ndarray) -> tuple:  # the plain fit and the bounded one
        return tuple(fit_ellipses(grey_levels(img), start[None], np.array([axes]), np.radians([angle]),
                                  np.array([-70.0]), 0.9, bounded=b) for b in (False, True))

    for off in (np.array([0.0, 0.5]), np.array([1.2, 0.0])):  # beyond reach across the ellipse, then along it
        start = centre + off
        plain, bounded = fits(start)
        assert not plain.refined[0] and np.array_equal(plain.centre[0], start)
        assert not bounded.refined[0]  # on its box's edge: not refined, but moved as far as it may
        moved = np.abs(bounded.centre[0] - start)  # the ellipse's axes are u and v here
        pinned = off > 0
        assert np.allclose(moved[pinned], reach[pinned], atol=1e-6) and np.all(moved[~pinned] < reach[~pinned])
        assert np.linalg.norm(bounded.centre[0] - centre) < np.linalg.norm(start - centre) - 0.9 * reach.min()
    plain, bounded = fits(centre + np.array([0.05, -0.05]))  # within reach both fits agree
    assert plain.refined[0] and bounded.refined[0]
    np.testing.assert_allclose(bounded.centre, plain.centre, atol=1e-9)
    with pytest.raises(ConfigError, match="Optics.background"):
        Optics(background=0)
