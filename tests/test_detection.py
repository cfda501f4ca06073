"""Circle detection: sub-pixel centres and ellipse axes of drawn ellipses, polarity, no
response to edges and flat images, the region of interest, input checks, and precision and
recall on rendered frames against the renderer's ground truth."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from bench.sim.camera import DEFAULT_CAMERA as CAM
from bench.sim.render import demo_world, render
from filters.detection import Detection, Limits, detect_circles

SHIFT = 4  # cv2 drawing with 1/16 px precision


def _canvas(level: int = 110, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = np.full((120, 160, 3), level, np.float64) + rng.normal(0, 2.0, (120, 160, 1))
    img = img * np.array([1.1, 0.95, 0.8])  # a chromatic floor
    return np.clip(img, 0, 255).astype(np.uint8)


def _supersampled_ellipse(img, centre, axes, angle_deg, value, k=8):
    """Draw an ellipse with exact area coverage: draw k times larger, then average down."""
    big = cv2.resize(img, None, fx=k, fy=k, interpolation=cv2.INTER_NEAREST)
    c = (int(round((centre[0] + 0.5) * k * 16 - 8)), int(round((centre[1] + 0.5) * k * 16 - 8)))
    a = (int(round(axes[0] * k * 16)), int(round(axes[1] * k * 16)))
    cv2.ellipse(big, c, a, angle_deg, 0, 360, (value, value, value), -1, cv2.LINE_8, SHIFT)
    return cv2.resize(big, (img.shape[1], img.shape[0]), interpolation=cv2.INTER_AREA)


@pytest.mark.parametrize(
    "centre, axes, angle, value",
    [((40.3, 50.7), (4.0, 2.5), 20.0, 5), ((100.6, 70.2), (3.0, 1.6), -35.0, 250),
     ((80.0, 30.45), (6.0, 5.0), 0.0, 10)],
)
def test_a_drawn_ellipse_is_found_with_sub_pixel_centre_and_its_axes(centre, axes, angle, value):
    img = _supersampled_ellipse(_canvas(), centre, axes, angle, value)
    found = detect_circles(img)
    assert len(found) == 1
    d = found[0]
    assert isinstance(d, Detection)
    assert np.linalg.norm(d.centre - centre) < 0.08
    assert d.axes == pytest.approx(axes, rel=0.15)
    if axes[0] / axes[1] > 1.3:
        diff = (np.degrees(d.angle) - angle + 90.0) % 180.0 - 90.0
        assert abs(diff) < 6.0
    assert d.white == (value > 128)
    assert 0.0 <= d.quality <= 1.0
    assert d.area == pytest.approx(np.pi * axes[0] * axes[1], rel=0.25)


def test_float_and_uint8_images_give_the_same_detections():
    img = _supersampled_ellipse(_canvas(), (60.2, 60.6), (4.0, 3.0), 10.0, 8)
    a = detect_circles(img)
    b = detect_circles(img.astype(np.float32) / 255.0)
    assert len(a) == len(b) == 1
    assert np.allclose(a[0].centre, b[0].centre, atol=1e-3)


def test_flat_images_and_straight_edges_give_nothing():
    assert detect_circles(_canvas()) == []
    img = _canvas()
    img[:, 80:] = 30  # a long dark edge, like a skirting board
    img[60:, :] = np.maximum(img[60:, :], 200)  # and a bright wall
    assert detect_circles(img) == []


def test_the_region_of_interest_keeps_only_blobs_centred_inside_it():
    img = _supersampled_ellipse(_canvas(), (40.0, 40.0), (3.0, 3.0), 0.0, 5)
    img = _supersampled_ellipse(img, (120.0, 80.0), (3.0, 3.0), 0.0, 5)
    roi = np.zeros(img.shape[:2], bool)
    roi[:, :80] = True
    found = detect_circles(img, roi=roi)
    assert len(found) == 1 and found[0].centre[0] < 80


@pytest.mark.parametrize("method", ["moments", "cv-blob"])
def test_the_region_of_interest_does_not_move_the_centres(method):
    img = _supersampled_ellipse(_canvas(), (70.3, 60.8), (4.0, 3.0), 15.0, 5)
    roi = np.zeros(img.shape[:2], bool)
    roi[50:75, 60:90] = True
    full = detect_circles(img, method=method)
    cropped = detect_circles(img, roi=roi, method=method)
    assert len(full) == len(cropped) == 1
    assert np.allclose(full[0].centre, cropped[0].centre, atol=1e-6)
    assert np.allclose(full[0].axes, cropped[0].axes, atol=1e-6)
    assert detect_circles(img, roi=np.zeros_like(roi)) == []


def test_the_opencv_blob_baseline_finds_a_drawn_circle_too():
    img = _supersampled_ellipse(_canvas(), (70.0, 60.0), (5.0, 5.0), 0.0, 5)
    found = detect_circles(img, method="cv-blob")
    assert len(found) == 1
    assert np.linalg.norm(found[0].centre - (70.0, 60.0)) < 0.6


@pytest.mark.parametrize(
    "image, message",
    [(np.zeros((10, 10), np.uint8), "H x W x 3"), (np.zeros((10, 10, 3), np.int32), "dtype"),
     (np.full((10, 10, 3), 2.0), r"\[0, 1\]"), ([[1, 2, 3]], "numpy array")],
)
def test_bad_images_are_refused(image, message):
    with pytest.raises(ValueError, match=message):
        detect_circles(image)


def test_bad_method_or_roi_is_refused():
    with pytest.raises(ValueError, match="method"):
        detect_circles(_canvas(), method="hough")
    with pytest.raises(ValueError, match="roi"):
        detect_circles(_canvas(), roi=np.ones((3, 3), bool))


def _match(found: list[Detection], truth_px: np.ndarray, gate: float = 2.0) -> int:
    hits = 0
    free = list(range(len(truth_px)))
    for d in found:
        if not free:
            break
        dist = np.linalg.norm(truth_px[free] - d.centre, axis=1)
        k = int(np.argmin(dist))
        if dist[k] <= gate:
            hits += 1
            free.pop(k)
    return hits


def test_rendered_circles_within_three_metres_are_found_and_little_else():
    world = demo_world(11)
    rng = np.random.default_rng(11)
    roi = CAM.floor_roi(max_range=3.0)
    found_total = matched = near_total = 0
    for x in np.linspace(1.0, 20.0, 8):
        pose = np.array([x, 0.2 * np.sin(x), 0.1 * np.cos(x)])
        frame = render(world, pose, 0.0, rng)
        found = detect_circles(frame.image, roi=roi)
        inside = np.array([roi[int(round(v)), int(round(u))] for u, v in frame.landmark_px],
                          bool).reshape(-1)
        truth = frame.landmark_px[inside]
        found_total += len(found)
        near_total += len(truth)
        matched += _match(found, truth)
    assert near_total >= 30
    assert matched / near_total >= 0.9  # recall
    assert matched / found_total >= 0.85  # precision


def test_glare_without_a_filter_costs_precision_on_rendered_frames():
    world = demo_world(11)
    roi = CAM.floor_roi()
    counts = {}
    for light in (0.0, 2.0):
        rng = np.random.default_rng(12)
        total = good = 0
        for x in np.linspace(1.0, 20.0, 8):
            frame = render(world, np.array([x, 0.0, 0.0]), light, rng)
            found = detect_circles(frame.image, roi=roi)
            total += len(found)
            good += _match(found, frame.landmark_px)
        counts[light] = (total - good, total)
    assert counts[2.0][0] > counts[0.0][0]  # more false detections under glare


def test_limits_change_what_counts_as_a_circle():
    img = _supersampled_ellipse(_canvas(), (60.0, 60.0), (7.0, 1.0), 0.0, 5)  # 7:1 streak
    assert detect_circles(img) == []
    assert len(detect_circles(img, Limits(max_elongation=8.0))) == 1


def test_a_cut_ellipse_is_lopsided_and_a_whole_one_is_not():
    whole = _supersampled_ellipse(_canvas(), (60.3, 50.2), (5.0, 3.0), 10.0, 5)
    cut = whole.copy()
    cut[:, 62:] = _canvas()[:, 62:]  # the right part of the same ellipse hidden
    (w,) = [d for d in detect_circles(whole) if abs(d.centre[0] - 60.3) < 3]
    (c,) = [d for d in detect_circles(cut) if abs(d.centre[0] - 60.3) < 4]
    assert w.skew < 0.15 < c.skew, (w.skew, c.skew)
    assert c.centre[0] < w.centre[0] - 0.5  # and its centre is off: what the noise model learns from skew
