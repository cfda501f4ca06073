"""The light filter's equations on hand-made cases: dark channel (eq. 1), valley-emphasis
threshold (eq. 2, also against a brute-force transcription of Ng 2006), light mask (eq. 3),
the end-to-end `remove_light`, and its refusal of bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from filters.light import (
    FRAME_MIN_CHROMA,
    FRAME_PATCH,
    colourful,
    dark_channel,
    light_mask,
    light_weight,
    remove_light,
    valley_emphasis_threshold,
)


def _uniform(height: int, width: int, rgb) -> np.ndarray:
    return np.broadcast_to(np.asarray(rgb, np.uint8), (height, width, 3)).copy()


# -- eq. 1: dark channel ----------------------------------------------------------------------
def test_dark_channel_of_a_hand_made_patch():
    image = _uniform(5, 5, (200, 180, 160))
    image[2, 2] = (90, 10, 70)  # its darkest channel, 10, spreads over its 3 x 3 window
    image[0, 4] = (30, 250, 250)
    dark = dark_channel(image, patch=3)
    expected = np.full((5, 5), 160, np.uint8)
    expected[1:4, 1:4] = 10
    expected[0:2, 3:5] = 30  # the window shrinks at the border
    expected[1, 3] = 10  # inside both windows: the smaller wins
    assert dark.dtype == np.uint8
    np.testing.assert_array_equal(dark, expected)
    np.testing.assert_array_equal(dark_channel(image, patch=1), image.min(axis=2))


def test_dark_channel_equals_brute_force_and_keeps_float():
    rng = np.random.default_rng(1)
    image = rng.random((9, 12, 3))
    patch, r = 5, 2
    brute = np.array(
        [
            [image[max(y - r, 0) : y + r + 1, max(x - r, 0) : x + r + 1].min() for x in range(12)]
            for y in range(9)
        ]
    )
    dark = dark_channel(image, patch)
    assert dark.dtype == np.float64
    np.testing.assert_array_equal(dark, brute)


# -- eq. 2: valley-emphasis threshold ----------------------------------------------------------
def test_valley_emphasis_threshold_by_hand():
    # 5 bins over [0, 4] (width 0.8): p = [.4, .1, 0, .1, .4], centres .4, 1.2, 2.0, 2.8, 3.6.
    # eta(t) = (1 - p_t) (w1 mu1^2 + w2 mu2^2): t=0 3.424, t=1 5.466, t=2 6.074, t=3 5.136.
    # Otsu's term alone ties t = 1 and t = 2; the valley weight (1 - p) picks the empty bin 2,
    # whose upper edge is 2.4.
    values = np.array([0.0] * 4 + [1.0] + [3.0] + [4.0] * 4)
    assert valley_emphasis_threshold(values, bins=5) == pytest.approx(2.4)
    assert valley_emphasis_threshold(values.astype(np.uint8), bins=5) == pytest.approx(2.4)


def _brute_force_scores(values: np.ndarray, bins: int) -> np.ndarray:
    """Ng 2006 transcribed literally: the score of every split t from both classes' weights
    and means."""
    low, high = values.min(), values.max()
    width = (high - low) / bins
    index = np.minimum(((values - low) / (high - low) * bins).astype(int), bins - 1)
    centres = low + (np.arange(bins) + 0.5) * width
    scores = []
    for t in range(bins - 1):
        p_t = np.mean(index == t)
        score = 0.0
        for members in (index <= t, index > t):
            weight = members.mean()
            if weight > 0:
                score += weight * np.mean(centres[index[members]]) ** 2
        scores.append(score * (1.0 - p_t))
    return np.array(scores)


@settings(max_examples=40, deadline=None)
@given(
    hnp.arrays(np.float64, st.integers(2, 60), elements=st.floats(0, 1, allow_nan=False, allow_subnormal=False)),
    st.integers(2, 40),
)
def test_valley_emphasis_threshold_matches_brute_force(values, bins):
    if values.min() == values.max():
        assert valley_emphasis_threshold(values, bins) == values.max()
        return
    # the threshold is the upper edge of a best split (splits that tie in exact arithmetic may
    # differ in the last bit, so either is right)
    low, high = values.min(), values.max()
    split = (valley_emphasis_threshold(values, bins) - low) / ((high - low) / bins) - 1
    assert split == pytest.approx(round(split), abs=1e-6) and 0 <= round(split) < bins - 1
    scores = _brute_force_scores(values, bins)
    assert scores[round(split)] >= scores.max() * (1 - 1e-9), (round(split), scores)


def test_valley_emphasis_threshold_constant_and_bad_input():
    assert valley_emphasis_threshold(np.full(7, 0.25)) == 0.25
    with pytest.raises(ValueError, match="at least one value"):
        valley_emphasis_threshold(np.array([]))
    with pytest.raises(ValueError, match="NaN"):
        valley_emphasis_threshold(np.array([0.1, np.nan]))
    with pytest.raises(ValueError, match="bins"):
        valley_emphasis_threshold(np.array([0.1, 0.2]), bins=1)


# -- eq. 3: light mask -------------------------------------------------------------------------
def test_light_mask_marks_the_lit_square():
    image = _uniform(20, 20, (120, 60, 30))
    image[5:14, 6:15] = (250, 220, 200)  # a bright, light-lifted 9 x 9 square
    expected = np.zeros((20, 20), bool)
    expected[5:14, 6:15] = True
    np.testing.assert_array_equal(light_mask(image, patch=1), expected)
    eroded = np.zeros((20, 20), bool)
    eroded[6:13, 7:14] = True  # a 3 x 3 patch keeps only the square's interior
    np.testing.assert_array_equal(light_mask(image, patch=3), eroded)
    assert light_mask(_uniform(4, 4, (9, 9, 9))).sum() == 0  # nothing lies above a constant
    # Two levels, 30 and 200: every split between them separates the same classes, and
    # (1 - p) is largest from bin 1 on, so t* is the upper edge of bin 1 (2 of 256 bins up).
    low, high = 30 / 255, 200 / 255
    t = low + (high - low) * 2 / 256
    weight = light_weight(image, ramp=1.0)  # 0 at t/2, 1 at 3t/2
    assert weight.dtype == np.float32
    np.testing.assert_allclose(weight[~expected], (low - t / 2) / t, rtol=1e-5)
    np.testing.assert_array_equal(weight[expected], 1.0)


# -- the region of interest and the additions ------------------------------------------------
def _three_levels() -> tuple[np.ndarray, np.ndarray]:
    """Rows 0-8 (45 %) at 30, rows 9-10 (10 %) at 100, rows 11-19 (45 %) at 220 (grey: chroma
    plays no part), and an ROI holding the first two bands."""
    image = _uniform(20, 10, (30, 30, 30))
    image[9:11] = 100
    image[11:] = 220
    roi = np.zeros((20, 10), bool)
    roi[:11] = True
    return image, roi


def test_the_roi_threshold_comes_from_the_roi_pixels_only():
    image, roi = _three_levels()
    # Whole frame: the split above 100 gives w1 mu1^2 + w2 mu2^2 = .55 * 42.7^2 + .45 * 220^2 =
    # 22783 at p = 0 (an empty bin), the split above 30 only .55 * 22010: the 100 band stays
    # below t*. Inside the ROI only 30 and 100 remain, so t* falls between them.
    whole = np.zeros((20, 10), bool)
    whole[11:] = True
    np.testing.assert_array_equal(light_mask(image, patch=1), whole)
    inside = np.zeros((20, 10), bool)
    inside[9:11] = True
    np.testing.assert_array_equal(light_mask(image, patch=1, roi=roi), inside)
    dark = dark_channel(image, 1)
    assert 30 < valley_emphasis_threshold(dark[roi]) < 100 < valley_emphasis_threshold(dark) < 220


@settings(max_examples=30, deadline=None)
@given(
    hnp.arrays(np.uint8, (10, 12, 3)),
    hnp.arrays(np.bool_, (10, 12)),
    st.sampled_from([1, 3, 5]),
    st.booleans(),
)
def test_pixels_outside_the_roi_are_never_masked_nor_changed(image, roi, patch, reopen):
    mask = light_mask(image, patch, roi, min_chroma=0.05, reopen=reopen)
    assert not mask[~roi].any()
    if image.any() and not np.all(image == 255):
        out = remove_light(image, roi, patch, reopen=reopen)
        np.testing.assert_array_equal(out[~roi], image[~roi])


def test_an_empty_roi_masks_nothing_and_a_bad_roi_is_refused():
    image, _ = _three_levels()
    assert not light_mask(image, roi=np.zeros((20, 10), bool)).any()
    with pytest.raises(ValueError, match="roi must have shape"):
        light_mask(image, roi=np.ones((10, 20), bool))
    with pytest.raises(ValueError, match="bool"):
        light_mask(image, roi=np.ones((20, 10), np.uint8))


def test_the_chroma_condition_spares_grey_pixels_but_keeps_clipped_ones():
    image = _uniform(20, 20, (120, 60, 30))  # a chromatic floor (chroma 90)
    image[2:8, 2:8] = (200, 196, 190)  # a pale wall: high dark channel, chroma 10
    image[12:18, 2:8] = (250, 220, 200)  # a highlight on the floor: chroma 50
    image[12:18, 12:18] = (255, 255, 252)  # a clipped highlight: chroma 3, but saturated
    plain = light_mask(image, patch=1)
    for box in ((slice(2, 8), slice(2, 8)), (slice(12, 18), slice(2, 8)), (slice(12, 18), slice(12, 18))):
        assert plain[box].all()
    coloured = light_mask(image, patch=1, min_chroma=30 / 255)
    np.testing.assert_array_equal(coloured, plain & colourful(image, 30 / 255))
    assert not coloured[2:8, 2:8].any() and coloured[12:18].sum() == plain[12:18].sum()
    as_float = light_mask(image.astype(np.float64) / 255, patch=1, min_chroma=30 / 255)
    np.testing.assert_array_equal(as_float, coloured)


def test_reopening_gives_back_what_the_patch_eroded():
    image = _uniform(20, 20, (120, 60, 30))
    image[5:14, 6:15] = (250, 220, 200)
    expected = np.zeros((20, 20), bool)
    expected[5:14, 6:15] = True
    assert light_mask(image, patch=3).sum() == 49  # the eroded interior
    np.testing.assert_array_equal(light_mask(image, patch=3, reopen=True), expected)
    np.testing.assert_array_equal(light_mask(image, patch=5, reopen=True), expected)


# -- end to end and bad input ------------------------------------------------------------------
def test_remove_light_changes_only_masked_pixels_and_keeps_dtype():
    rng = np.random.default_rng(2)
    image = rng.integers(20, 200, (24, 32, 3), dtype=np.uint8)
    image[8:16, 10:20] = np.clip(image[8:16, 10:20].astype(int) + 60, 0, 255)
    out = remove_light(image)
    mask = light_mask(image, FRAME_PATCH, min_chroma=FRAME_MIN_CHROMA, reopen=True)
    assert out.dtype == np.uint8 and out.shape == image.shape
    np.testing.assert_array_equal(out[~mask], image[~mask])
    as_float = remove_light(image.astype(np.float32) / 255)
    assert as_float.dtype == np.float32 and np.all(np.isfinite(as_float))


@pytest.mark.parametrize(
    "image, message",
    [
        (np.zeros((4, 4), np.uint8), "H x W x 3"),
        (np.zeros((4, 4, 4), np.uint8), "H x W x 3"),
        (np.zeros((0, 4, 3), np.uint8), "empty"),
        (np.zeros((4, 4, 3), np.int16), "dtype"),
        (np.full((4, 4, 3), 1.5), r"\[0, 1\]"),
        (np.full((4, 4, 3), np.nan), "NaN"),
        ([[[0, 0, 0]]], "numpy array"),
    ],
)
def test_bad_images_are_refused(image, message):
    for function in (dark_channel, light_mask, remove_light):
        with pytest.raises(ValueError, match=message):
            function(image)


@pytest.mark.parametrize("patch", [0, 2, -3, 1.5, True])
def test_bad_patches_are_refused(patch):
    with pytest.raises(ValueError, match="patch"):
        dark_channel(np.ones((3, 3, 3)), patch)


def test_black_and_saturated_frames_are_refused():
    with pytest.raises(ValueError, match="all black"):
        remove_light(np.zeros((8, 8, 3), np.uint8))
    with pytest.raises(ValueError, match="all saturated"):
        remove_light(np.ones((8, 8, 3), np.float32))


@settings(max_examples=30, deadline=None)
@given(hnp.arrays(np.uint8, st.tuples(st.integers(1, 12), st.integers(1, 12), st.just(3))))
def test_remove_light_never_returns_nan_and_stays_in_range(image):
    if not image.any() or np.all(image == 255):
        with pytest.raises(ValueError):
            remove_light(image)
        return
    out = remove_light(image.astype(np.float64) / 255)
    assert out.shape == image.shape and np.all(np.isfinite(out))
    assert out.min() >= 0.0 and out.max() <= 1.0
