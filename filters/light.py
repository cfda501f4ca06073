"""The paper's light-intensity filter: dark channel (eq. 1), valley-emphasis threshold (eq. 2),
light mask (eq. 3) and, end to end, specular-to-diffuse on the masked pixels (eq. 4).

A specular highlight adds the same white light to every channel, so it lifts the weakest
channel: the dark channel (the minimum over the channels and a square patch) is high where
light falls, and a threshold chosen automatically on its histogram separates those pixels.
On a camera frame the threshold is taken over a region of interest (the floor) and two measured
additions keep pale walls out and highlights whole (`light_mask`, `remove_light`).
"""

from __future__ import annotations

import cv2
import numpy as np

from filters.specular import SATURATED, Settings, channel_max, channel_min, chroma, specular_to_diffuse
from filters.validation import check_patch, check_rgb, check_roi, check_signal, to_float


def dark_channel(image: np.ndarray, patch: int = 15) -> np.ndarray:
    """Eq. 1: I_dark(x) = min over the patch x patch window at x of min over c of I_c (H x W,
    the image's dtype). Outside the image counts as +infinity (the window shrinks)."""
    image = check_rgb(image)
    patch = check_patch(patch)
    darkest = channel_min(image)
    if patch == 1:
        return darkest
    return cv2.erode(darkest, np.ones((patch, patch), np.uint8), borderType=cv2.BORDER_REPLICATE)


def valley_emphasis_threshold(values: np.ndarray, bins: int = 256) -> float:
    """Eq. 2 (Ng 2006): t* = argmax_t (1 - p(t)) (w1(t) mu1(t)^2 + w2(t) mu2(t)^2) over a
    `bins`-bin histogram spanning [min, max] of `values` (bin of v: floor((v - min) bins /
    (max - min)), the maximum in the last); class 1 is the bins up to t. Returns the upper
    edge of bin t*, so `values > t*` is exactly class 2. A class with no weight contributes
    zero; constant values return that value (nothing lies above it)."""
    if isinstance(bins, bool) or not isinstance(bins, (int, np.integer)) or bins < 2:
        raise ValueError(f"bins must be an integer >= 2, got {bins!r}")
    values = np.asarray(values)
    if values.size == 0:
        raise ValueError("valley_emphasis_threshold needs at least one value, got none")
    if values.dtype != np.uint8 and not np.all(np.isfinite(values)):
        raise ValueError("valley_emphasis_threshold got NaN or infinite values")
    low, high = float(values.min()), float(values.max())
    if high <= low:
        return high
    span = high - low

    def bin_of(v: np.ndarray) -> np.ndarray:
        return np.minimum(((v - low) / span * bins).astype(np.intp), bins - 1)

    if values.dtype == np.uint8:  # count the 256 levels once, then fold them into bins
        levels = np.bincount(values.ravel(), minlength=256)[int(low) : int(high) + 1]
        counts = np.bincount(bin_of(np.arange(int(low), int(high) + 1.0)), weights=levels, minlength=bins)
    else:
        counts = np.bincount(bin_of(values.ravel().astype(np.float64)), minlength=bins).astype(np.float64)
    edges = low + span * (np.arange(bins + 1) / bins)
    p = counts / values.size
    level = 0.5 * (edges[:-1] + edges[1:])
    w1 = np.cumsum(p)
    w2 = np.clip(1.0 - w1, 0.0, None)
    m1 = np.cumsum(p * level)  # w1 * mu1
    m2 = np.sum(p * level) - m1  # w2 * mu2
    # w mu^2 = (w mu)^2 / w, and zero for an empty class
    between = _weighted_square(m1, w1) + _weighted_square(m2, w2)
    score = (1.0 - p) * between
    score[-1] = -np.inf  # class 2 would be empty: not a split
    return float(edges[int(np.argmax(score)) + 1])


def _weighted_square(weighted_mean: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """w mu^2 from w mu and w; zero where w (nearly) vanishes."""
    present = weight > 1e-12
    return np.where(present, weighted_mean**2 / np.where(present, weight, 1.0), 0.0)


def light_mask(
    image: np.ndarray,
    patch: int = 15,
    roi: np.ndarray | None = None,
    *,
    min_chroma: float = 0.0,
    reopen: bool = False,
) -> np.ndarray:
    """Eq. 3: the bool H x W mask of light-affected pixels, dark channel > t*.

    With a bool H x W `roi` (the floor region) t* is the threshold of the histogram of the
    ROI's dark channel only, and no pixel outside the ROI is masked. Two optional additions,
    each measured on rendered frames (`bench.experiments.frontend_eval`): `min_chroma` > 0 (fraction of
    full scale) leaves unmasked every pixel whose chroma max_c I_c - min_c I_c is below it
    unless it is saturated (see `colourful`): pale walls, the ceiling and grey landmarks have a
    high dark channel but little colour, while a white highlight leaves the floor's chroma as
    it is; `reopen` dilates the mask by the patch, giving back what the patch's minimum eroded
    (dark channel then dilation: an opening), so a highlight keeps its full extent."""
    dark = dark_channel(image, patch)
    if roi is None:
        mask = dark > valley_emphasis_threshold(dark)
    else:
        roi = check_roi(roi, image.shape)
        if not roi.any():
            return np.zeros(roi.shape, bool)
        mask = (dark > valley_emphasis_threshold(dark[roi])) & roi
    if reopen and patch > 1:
        mask = cv2.dilate(mask.view(np.uint8), np.ones((patch, patch), np.uint8)).view(np.bool_)
        if roi is not None:
            mask &= roi
    if min_chroma != 0:  # colourful refuses a negative or NaN one
        mask &= colourful(image, min_chroma)
    return mask


def colourful(image: np.ndarray, min_chroma: float) -> np.ndarray:
    """bool H x W: pixels whose chroma max_c I_c - min_c I_c is at least `min_chroma`
    (fraction of full scale), or whose brightest channel is saturated (clipping erases the
    chroma a highlight would otherwise keep)."""
    image = check_rgb(image)
    if not min_chroma >= 0:
        raise ValueError(f"min_chroma must be non-negative, got {min_chroma!r}")
    if image.dtype != np.uint8:
        return (chroma(image) >= min_chroma) | (channel_max(image) >= SATURATED)
    red, green, blue = cv2.split(image)  # in 8-bit levels with OpenCV: a frame's budget is 2 ms
    top = cv2.max(cv2.max(red, green), blue)
    spread = cv2.subtract(top, cv2.min(cv2.min(red, green), blue))
    return (spread >= min_chroma * 255.0) | (top >= SATURATED * 255.0)


def light_weight(image: np.ndarray, patch: int = 1, ramp: float = 1.0) -> np.ndarray:
    """A soft eq. 3: float32 H x W weights in [0, 1] rising linearly from 0 at
    dark = t* (1 - ramp / 2) to 1 at t* (1 + ramp / 2), t* the valley-emphasis threshold of
    the dark channel. Used as `specular_to_diffuse`'s mask, it spares the pixels the light
    does not reach without a hard seam at the threshold (measured in `bench.experiments.light_filter`)."""
    if not ramp > 0:
        raise ValueError(f"ramp must be positive, got {ramp!r}")
    dark = to_float(dark_channel(image, patch)[..., None])[..., 0]
    threshold = valley_emphasis_threshold(dark)
    if threshold <= 0:
        return (dark > 0).astype(np.float32)
    return np.clip((dark - threshold * (1.0 - ramp / 2.0)) / (threshold * ramp), 0.0, 1.0).astype(np.float32)


REMOVE_LIGHT = Settings(
    sigma_space=None, noise=0.01, min_chroma=10 / 255, ratio=2.0, guide_blur=1, scale=4, max_iterations=2,
    sensor_noise=0.01, noise_sds=1.0, opening_chroma=np.inf, opening_margin=0.0, snr=0.0, nearby=False,
)
"""The per-frame settings of `remove_light` (measured in `bench.experiments.light_filter`): the fast path
(the specular part estimated at a quarter of the resolution, where 4 x 4 averaging already
quiets the guide, with a global range-only filter and two iterations) for the simulated
camera, whose sensor noise is 0.01 of full scale (so the noise margin is 0.01, chroma below 10
levels is no colour on the shrunk image, and the no-harm rule keeps every full-resolution
pixel with less chroma than 5 noise sds, 12.75 levels, or a clipped channel; the noise is given,
not measured, which saves a frame 0.2 ms); a frame's walls are pale and share the floor's hue,
hence the ratio cap of 2; and the lift bound is the opening's everywhere, with no margin
(`filters.specular.lift`), the one that never harms a pale surface beside a saturated one of its
hue. The whole-image scheme's other bounds (`nearby`, `snr`, a margin of 1.75 sds) are off: the
mask's chroma floor of 30 levels already keeps the faint colours out, and the SLAM stream is
measured with these settings."""


FRAME_PATCH = 7
FRAME_MIN_CHROMA = 30 / 255
"""The light mask `remove_light` uses on camera frames (measured in `bench.experiments.frontend_eval`):
a 7 px patch (the paper's 15 px erodes the lamps' small highlights away), pixels with less
chroma than 30 levels (the pale walls and ceiling; the floor has 45 and more) never masked,
and the mask reopened by the patch."""


def frame_light_mask(image: np.ndarray, roi: np.ndarray | None = None) -> np.ndarray:
    """The mask `remove_light` uses on camera frames with its defaults (to show or score it)."""
    return light_mask(image, FRAME_PATCH, roi, min_chroma=FRAME_MIN_CHROMA, reopen=True)


def remove_light(
    image: np.ndarray,
    roi: np.ndarray | None = None,
    patch: int = FRAME_PATCH,
    settings: Settings = REMOVE_LIGHT,
    *,
    min_chroma: float = FRAME_MIN_CHROMA,
    reopen: bool = True,
) -> np.ndarray:
    """The paper's filter end to end: dark channel -> threshold -> mask -> specular-to-diffuse on
    the masked pixels; `roi`, `patch`, `min_chroma` and `reopen` go to `light_mask` (the
    threshold from the ROI's pixels, nothing outside it changed); masked pixels whose
    separation is ill-posed (clipped, grey, near grey: the no-harm rule of `filters.specular`)
    are kept as they are too. Same dtype out as in; ValueError on malformed, all-black or
    all-saturated images."""
    image = check_signal(check_rgb(image))
    mask = light_mask(image, patch, roi, min_chroma=min_chroma, reopen=reopen)
    return specular_to_diffuse(image, mask, settings)
