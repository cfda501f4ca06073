"""Specular-to-diffuse (eq. 4) on synthetic dichromatic images with a known diffuse part, its
achromatic guard (black, white and grey stay finite and keep their contrast), its masks, bad
input, the bilateral grid under it, PSNR/SSIM against scikit-image, and the four standard
images with ground truth."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from skimage.metrics import peak_signal_noise_ratio, structural_similarity

from filters.bilateral import BilateralGrid
from filters.light import light_weight
from filters.quality import psnr, ssim
from filters.specular import YANG, Settings, specular_free_hue, specular_to_diffuse

COLOURS = np.array([(0.8, 0.3, 0.1), (0.2, 0.6, 0.3), (0.25, 0.3, 0.8), (0.7, 0.6, 0.15)])


def _dichromatic(height: int = 48, width: int = 64) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """I = m_d D + m_s (white light): four chromatic quadrants, smooth shading and a Gaussian
    highlight in each quadrant. Returns the image, its diffuse part and the highlight m_s."""
    yy, xx = np.mgrid[0:height, 0:width].astype(float)
    quadrant = (yy >= height / 2).astype(int) * 2 + (xx >= width / 2).astype(int)
    shading = 0.75 + 0.15 * np.cos(xx / width * np.pi) * np.sin(yy / height * np.pi)
    diffuse = shading[..., None] * COLOURS[quadrant]
    centres = [(height * a / 4, width * b / 4) for a in (1, 3) for b in (1, 3)]
    specular = sum(0.2 * np.exp(-((yy - cy) ** 2 + (xx - cx) ** 2) / (2 * 4.0**2)) for cy, cx in centres)
    return diffuse + specular[..., None], diffuse, specular


def _rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((np.asarray(a, float) - np.asarray(b, float)) ** 2)))


# -- eq. 4 on a dichromatic image -------------------------------------------------------------
CONVERGED = Settings(tolerance=1e-3, max_iterations=60)  # iterate until Lambda settles


@pytest.mark.parametrize("as_uint8", [False, True])
@pytest.mark.parametrize("config, left", [(Settings(), 0.5), (CONVERGED, 0.2)])
def test_recovers_the_diffuse_part_of_a_dichromatic_image(as_uint8, config, left):
    """Yang's 0.03 stopping rule (the default, best on real images) removes most of the
    highlight; iterated to convergence, the scheme approaches the true diffuse part."""
    image, diffuse, specular = _dichromatic()
    if as_uint8:
        image, diffuse = (np.rint(x * 255).astype(np.uint8) for x in (image, diffuse))
    out = specular_to_diffuse(image, settings=config)
    assert out.dtype == image.dtype and out.shape == image.shape
    scale = 255.0 if as_uint8 else 1.0
    lit = specular > 0.02
    assert _rmse(out[lit], diffuse[lit]) < left * _rmse(image[lit], diffuse[lit])
    assert (np.asarray(diffuse, float) - out).max() < 0.02 * scale  # never much more than the light


def test_plain_yang_also_recovers_it_and_the_guide_is_specular_free():
    image, diffuse, specular = _dichromatic()
    lit = specular > 0.02
    out = specular_to_diffuse(image, settings=YANG)
    assert _rmse(out[lit], diffuse[lit]) < 0.5 * _rmse(image[lit], diffuse[lit])
    np.testing.assert_allclose(specular_free_hue(image), specular_free_hue(diffuse), atol=1e-6)


def test_hue_runs_around_the_triangle():
    primaries = np.array([[1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 1, 1], [0, 0, 1], [1, 0, 1]], float)
    np.testing.assert_allclose(specular_free_hue(primaries), [0, 0.5, 1, 1.5, 2, 2.5])
    np.testing.assert_allclose(specular_free_hue(primaries * 0.5 + 0.3), [0, 0.5, 1, 1.5, 2, 2.5], atol=1e-6)


# -- achromatic pixels: finite, unchanged, contrast kept ---------------------------------------
def _landmark_frame() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A beige floor with a black and a white disc under a white highlight that covers both;
    returns the frame and the two disc masks."""
    height, width = 60, 80
    yy, xx = np.mgrid[0:height, 0:width].astype(float)
    floor = np.array([0.52, 0.40, 0.27]) * (0.8 + 0.1 * xx[..., None] / width)
    black = (yy - 30) ** 2 + (xx - 28) ** 2 < 8**2
    white = (yy - 30) ** 2 + (xx - 52) ** 2 < 8**2
    floor[black], floor[white] = 0.04, 0.92
    highlight = 0.25 * np.exp(-((yy - 30) ** 2 + (xx - 40) ** 2) / (2 * 15.0**2))
    frame = np.clip(floor + highlight[..., None], 0, 1)
    return np.rint(frame * 255).astype(np.uint8), black, white


def _michelson(image: np.ndarray, dark: np.ndarray, bright: np.ndarray) -> float:
    grey = image.astype(float).mean(axis=2)
    low, high = grey[dark].mean(), grey[bright].mean()
    return (high - low) / (high + low)


@pytest.mark.parametrize("config", [Settings(), YANG, Settings(scale=4, sigma_space=None)])
def test_black_and_white_discs_keep_their_contrast(config):
    frame, black, white = _landmark_frame()
    out = specular_to_diffuse(frame, settings=config)
    assert np.all(np.isfinite(out))
    np.testing.assert_array_equal(out[black], frame[black])  # achromatic: nothing to infer
    np.testing.assert_array_equal(out[white], frame[white])
    assert _michelson(out, black, white) >= _michelson(frame, black, white)
    floor = ~(black | white)
    assert out[floor].astype(int).sum() < frame[floor].astype(int).sum()  # the floor's highlight went


def test_grey_black_and_white_pixels_in_a_colour_image_stay_put():
    image, _, _ = _dichromatic()
    image[0:4, 0:4] = 0.0
    image[4:8, 0:4] = 1.0
    image[8:12, 0:4] = 0.5
    out = specular_to_diffuse(image)
    assert np.all(np.isfinite(out))
    np.testing.assert_array_equal(out[0:12, 0:4], image[0:12, 0:4])


# -- masks -------------------------------------------------------------------------------------
def test_hard_and_soft_masks():
    image, _, _ = _dichromatic()
    mask = np.zeros(image.shape[:2], bool)
    mask[:, : image.shape[1] // 2] = True
    hard = specular_to_diffuse(image, mask)
    np.testing.assert_array_equal(hard[~mask], image[~mask])
    assert np.any(hard[mask] != image[mask])
    half = specular_to_diffuse(image, mask * 0.5)
    np.testing.assert_allclose(half[mask], 0.5 * (hard[mask] + image[mask]), atol=1e-6)
    np.testing.assert_array_equal(specular_to_diffuse(image, np.zeros_like(mask)), image)


@pytest.mark.parametrize(
    "mask, message",
    [
        (np.ones((3, 3), bool), "shape"),
        (np.ones((48, 64), np.int32), "dtype"),
        (np.full((48, 64), 1.5), r"\[0, 1\]"),
        ("all", "numpy array"),
    ],
)
def test_bad_masks_are_refused(mask, message):
    image, _, _ = _dichromatic()
    with pytest.raises(ValueError, match=message):
        specular_to_diffuse(image, mask)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"guide": "rgb"}, "guide"),
        ({"sigma_range": 0.0}, "sigma_range"),
        ({"sigma_space": -1.0}, "sigma_space"),
        ({"noise": -0.1}, "noise"),
        ({"scale": 0}, "scale"),
        ({"max_iterations": 1.5}, "max_iterations"),
    ],
)
def test_bad_settings_are_refused(change, message):
    with pytest.raises(ValueError, match=message):
        dataclasses.replace(Settings(), **change)


def test_bad_images_are_refused():
    with pytest.raises(ValueError, match="all black"):
        specular_to_diffuse(np.zeros((5, 5, 3)))
    with pytest.raises(ValueError, match="all saturated"):
        specular_to_diffuse(np.full((5, 5, 3), 255, np.uint8))
    with pytest.raises(ValueError, match="H x W x 3"):
        specular_to_diffuse(np.ones((5, 5)))
    with pytest.raises(ValueError, match="dtype"):
        specular_to_diffuse(np.ones((5, 5, 3), np.float16))


LEVELS = st.sampled_from([0, 1, 2, 60, 128, 200, 254, 255])  # many greys, ties and clipped values


@settings(max_examples=40, deadline=None)
@given(
    hnp.arrays(np.uint8, st.tuples(st.integers(1, 10), st.integers(1, 10), st.just(3)), elements=LEVELS),
    st.sampled_from([Settings(), YANG, Settings(scale=2), Settings(sigma_space=None, stride=2)]),
)
def test_never_nan_and_always_in_range(image, config):
    if not image.any() or np.all(image == 255):
        return  # refused, tested above
    for version in (image, image.astype(np.float32) / 255):
        out = specular_to_diffuse(version, settings=config)
        assert out.dtype == version.dtype and out.shape == version.shape
        assert np.all(np.isfinite(out)) and out.min() >= 0
        assert np.all(out <= version)  # light is only ever taken away


# -- the bilateral grid ------------------------------------------------------------------------
def _grid(guide: np.ndarray, period: float | None, sigma_space: float | None = 4.0) -> BilateralGrid:
    pixels = np.arange(guide.size)
    at = (pixels, guide.ravel())
    return BilateralGrid(guide.shape, sigma_space, 0.05, at, at, period=period)


def test_bilateral_grid_keeps_constants_and_separates_guides():
    guide = np.full((16, 16), 0.2)
    guide[:, 8:] = 0.8
    data = (guide > 0.5).astype(np.float32).ravel()
    for sigma_space in (4.0, None):
        grid = _grid(guide, None, sigma_space)
        constant = grid.filter(np.full(256, 0.7, np.float32), np.ones(256, np.float32), data)
        np.testing.assert_allclose(constant, 0.7, rtol=1e-5)
        np.testing.assert_allclose(grid.filter(data, np.ones(256, np.float32), data), data, atol=1e-6)


def test_bilateral_grid_wraps_a_circular_guide():
    guide = np.full((8, 8), 0.01)
    guide[:, 4:] = 2.99  # 0.02 apart on a circle of period 3
    data = (guide > 1).astype(np.float32).ravel()
    mixed = _grid(guide, 3.0, None).filter(data, np.ones(64, np.float32), data)
    np.testing.assert_allclose(mixed, 0.5, atol=0.05)
    apart = _grid(guide / 3.0, None, None).filter(data, np.ones(64, np.float32), data)  # 0.003 vs 0.997
    np.testing.assert_allclose(apart, data, atol=1e-6)


# -- PSNR and SSIM -----------------------------------------------------------------------------
def _load(folder, name: str) -> np.ndarray:
    return cv2.cvtColor(cv2.imread(str(folder / f"{name}.png")), cv2.COLOR_BGR2RGB)


def test_psnr_by_hand_and_against_scikit_image(shared_data):
    base = np.full((4, 5, 3), 100, np.uint8)
    assert psnr(base + 1, base) == pytest.approx(20 * np.log10(255))  # MSE 1
    assert psnr(base, base) == float("inf")
    image, truth = (_load(shared_data / "highlights", n) for n in ("animals", "animals_gt"))
    assert psnr(image, truth) == pytest.approx(peak_signal_noise_ratio(truth, image))
    as_float = image.astype(np.float64) / 255, truth.astype(np.float64) / 255
    assert psnr(*as_float) == pytest.approx(peak_signal_noise_ratio(as_float[1], as_float[0], data_range=1))


def test_ssim_matches_scikit_image(shared_data):
    image, truth = (_load(shared_data / "highlights", n) for n in ("masks", "masks_gt"))
    reference = structural_similarity(
        image, truth, gaussian_weights=True, sigma=1.5, use_sample_covariance=False, channel_axis=-1, data_range=255
    )
    assert ssim(image, truth) == pytest.approx(reference, abs=1e-3)
    rng = np.random.default_rng(3)
    a = rng.random((30, 40, 3))
    b = np.clip(a + rng.normal(0, 0.1, a.shape), 0, 1)
    reference = structural_similarity(
        a, b, gaussian_weights=True, sigma=1.5, use_sample_covariance=False, channel_axis=-1, data_range=1
    )
    assert ssim(a, b) == pytest.approx(reference, abs=1e-3)
    assert ssim(a, a) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="shape"):
        ssim(a, b[:-1])
    with pytest.raises(ValueError, match="dtype family"):
        psnr(image, truth.astype(np.float32) / 255)


# -- the four standard images ------------------------------------------------------------------
@pytest.mark.parametrize("name", ["animals", "cups", "fruit", "masks"])
def test_standard_images_improve_on_raw_and_on_plain_yang(shared_data, name):
    image, truth = (_load(shared_data / "highlights", n) for n in (name, f"{name}_gt"))
    raw = psnr(image, truth)
    ours = psnr(specular_to_diffuse(image), truth)
    gated = psnr(specular_to_diffuse(image, light_weight(image)), truth)
    yang = psnr(specular_to_diffuse(image, settings=YANG), truth)
    assert ours > raw and gated > raw
    assert ours > yang and gated > yang
