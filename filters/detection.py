"""Black and white floor circles found in an image, with sub-pixel centres and a quality.

A pure function of the image (numpy and OpenCV only, no camera): the perspective-correct
centre needs the floor homography, so the caller back-projects the ellipse returned here
(`bench.frontend.stream` does, exactly, through the conic).

Method ("moments", the default): a black-hat (closing minus image) and a top-hat (image
minus opening) with a square larger than any circle's image give each pixel's contrast against
its surroundings; they vanish along straight edges (walls, skirting boards, the robot's body),
so those never seed. Seeds are pixels whose hat and whose offset from the local mean both pass
a threshold (texture flecks pass the first, rarely the second). Each seed component, grown by
one pixel to take in its partly covered edge, is measured at once with coverage weights: how
far each pixel stands out from the floor around the blob (a plane fitted to the grey levels of
a ring just beyond it), above that floor's own ripple, over the blob's peak; the weighted first
moments give the sub-pixel centre, the second moments plus the 1/12 px^2 of the pixel box give the
ellipse, semi-axes 2 sqrt(eigenvalue). Blobs too faint, too small or large, too elongated or
too empty for their ellipse are dropped; the quality (0 bad .. 1 good, as in the DLR set)
combines fill, contrast and size. Everything after the four image filters is vectorised over
all blobs, so the cost hardly depends on how many there are.
Small, blurred circles far away often never seed: their hat stays under the threshold, or their
seed pixels join a large region beside them (glare, the dark far floor) and are dropped with it.
`BlobSeeds` adds a second seed stage for them: pixels where a difference of Gaussians (a blob
filter matched to a pixel-sized disc, zero on straight edges and flat floor) passes its own
threshold, measured the same way; a blob found by both stages is kept once.
"cv-blob" runs OpenCV's SimpleBlobDetector with matching limits, the baseline it was chosen
against (results/filters.md measures both).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from filters.ellipse_fit import EllipseFit
from filters.validation import check_rgb, check_roi

METHODS = ("moments", "cv-blob")


@dataclass(frozen=True, eq=False)
class Detection:
    """One circle's image: centre (u, v) px (sub-pixel, the centre of the imaged ellipse, not
    the image of the circle's centre); axes (major, minor) semi-axes px; angle rad of the
    major axis from the u axis; white (True) or black; quality 0..1; area px (weighted);
    contrast grey levels against the local background; skew, the size of the blob's third
    moments along its axes in units of its spread (0 for a clean ellipse; a blob cut by an
    edge or merged with a fleck is lopsided, and its centre is off); step, how much the floor
    around it changes across its major semi-axis, and clutter, the rms ripple of that floor,
    both in units of the blob's contrast against it (a wall, glare or texture beside a blob
    pulls its centre); fit, how the ellipse fit refined its centre (None: the moments' centre,
    see `filters.ellipse_fit`)."""

    centre: np.ndarray
    axes: np.ndarray
    angle: float
    white: bool
    quality: float
    area: float
    contrast: float
    skew: float = 0.0
    step: float = 0.0
    clutter: float = 0.0
    fit: EllipseFit | None = None

    @property
    def signed_contrast(self) -> float:
        """The contrast, positive for a white blob and negative for a black one."""
        return self.contrast if self.white else -self.contrast


@dataclass(frozen=True)
class Limits:
    """What counts as a circle: thresholds in grey levels (0..255) and pixels."""

    contrast: float = 28.0  # top-hat / black-hat grey levels to seed a blob
    min_contrast: float = 70.0  # a blob's peak hat; texture flecks rarely reach it
    window: int = 15  # px, side of the top-hat's square (larger than any circle's image);
    # the local mean is taken over twice that side
    min_area: float = 2.0  # px, weighted
    max_area: float = 400.0
    max_elongation: float = 4.0  # major / minor semi-axis
    min_fill: float = 0.4  # weighted area / ellipse area
    max_fill: float = 1.45
    min_quality: float = 0.0
    max_axis: float = np.inf  # px, semi-major axis: longer ellipses are merged or cut circles


@dataclass(frozen=True)
class BlobSeeds:
    """The second seed stage, for small blurred circles: seeds are pixels whose difference of
    Gaussians (sd `scales` px, grey levels) passes `contrast` and whose hat passes `min_hat` of
    the first stage's seeding contrast; their blobs need a peak hat of `min_contrast` and are
    kept only farther than `apart` px from every blob of the first stage."""

    contrast: float = 6.0
    scales: tuple[float, float] = (0.8, 2.5)
    min_hat: float = 0.5
    min_contrast: float = 25.0
    apart: float = 2.0


def grey_levels(image: np.ndarray) -> np.ndarray:
    """Luma (ITU-R 601) of a checked RGB image as float32 grey levels 0..255."""
    image = check_rgb(image)
    if image.dtype != np.uint8:
        image = (image * 255.0).astype(np.float32)
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float32)


def detect_circles(image: np.ndarray, limits: Limits = Limits(), roi: np.ndarray | None = None,
                   method: str = "moments", blobs: BlobSeeds | None = None) -> list[Detection]:
    """The black and white circles in an RGB image (uint8, or float in [0, 1]) whose centre
    lies inside `roi` (bool H x W; None: everywhere), e.g. the floor the camera sees in range
    and not the robot's own body; `blobs` adds the second seed stage (None: none)."""
    if method not in METHODS:
        raise ValueError(f"detect_circles: unknown method {method!r}; known: {METHODS}")
    grey = grey_levels(image)
    origin = (0, 0)
    if roi is not None:
        roi = check_roi(roi, grey.shape)
        rows, cols = np.flatnonzero(roi.any(axis=1)), np.flatnonzero(roi.any(axis=0))
        if len(rows) == 0:
            return []
        m = limits.window  # work on the region's bounding box, with room for the filters
        r0, c0 = max(rows[0] - m, 0), max(cols[0] - m, 0)
        grey = grey[r0 : rows[-1] + m + 1, c0 : cols[-1] + m + 1]
        origin = (c0, r0)
    if method == "cv-blob":
        return _inside(_cv_blob(grey, limits, origin), roi)
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (limits.window, limits.window))
    side = 2 * limits.window - 1
    offset = grey - cv2.blur(grey, (side, side), borderType=cv2.BORDER_REPLICATE)
    dog = None
    if blobs is not None:
        dog = (cv2.GaussianBlur(grey, (0, 0), blobs.scales[0], borderType=cv2.BORDER_REPLICATE)
               - cv2.GaussianBlur(grey, (0, 0), blobs.scales[1], borderType=cv2.BORDER_REPLICATE))
    found: list[Detection] = []
    for white in (False, True):
        # top-hat (white) or black-hat: the contrast of structures smaller than the window
        # against their surroundings, zero along straight edges (walls, skirting); seeds must
        # also stand out from the local mean, which texture flecks do not
        if white:
            hat = grey - cv2.morphologyEx(grey, cv2.MORPH_OPEN, kernel)
            seed = (hat > limits.contrast) & (offset > limits.contrast)
        else:
            hat = cv2.morphologyEx(grey, cv2.MORPH_CLOSE, kernel) - grey
            seed = (hat > limits.contrast) & (offset < -limits.contrast)
        mine = _blobs(grey, hat, seed, white, limits, origin)
        if blobs is not None:
            small = ((dog > blobs.contrast) if white else (dog < -blobs.contrast)) & (hat > blobs.min_hat * limits.contrast)
            have = np.array([d.centre for d in mine]).reshape(-1, 2)
            mine += [d for d in _blobs(grey, hat, small, white, replace(limits, min_contrast=blobs.min_contrast), origin)
                     if len(have) == 0 or np.min(np.hypot(*(have - d.centre).T)) > blobs.apart]
        found.extend(mine)
    return _inside(found, roi)


def _inside(found: list[Detection], roi: np.ndarray | None) -> list[Detection]:
    if roi is None:
        return found
    h, w = roi.shape
    return [d for d in found
            if roi[min(max(int(round(d.centre[1])), 0), h - 1),
                   min(max(int(round(d.centre[0])), 0), w - 1)]]


def _blobs(grey: np.ndarray, hat: np.ndarray, seed: np.ndarray, white: bool, limits: Limits,
           origin: tuple[int, int]) -> list[Detection]:
    """Every blob of one polarity: components of the seed mask, grown by one pixel to take in
    their partly covered edge, measured all at once with coverage weights against the floor
    around each (`_against_floor`).
    Centres are in the full image, whose pixel `origin` (u, v) is the hat's first."""
    w = hat.shape[1]
    n, labels = cv2.connectedComponents(seed.view(np.uint8), connectivity=8)
    if n <= 1:
        return []
    grown = cv2.dilate(labels.astype(np.float32), np.ones((3, 3), np.uint8))
    idx = np.flatnonzero(grown)
    lab = grown.ravel()[idx].astype(np.int64)
    small = np.bincount(lab, minlength=n)[lab] <= limits.max_area
    idx, lab = idx[small], lab[small]  # large regions (glare, walls) are no circle
    val = hat.ravel()[idx].astype(np.float64)
    peak = np.zeros(n)
    np.maximum.at(peak, lab, val)
    bright = peak >= limits.min_contrast  # the others are never kept: not worth measuring
    idx, lab, val = idx[bright[lab]], lab[bright[lab]], val[bright[lab]]
    u = (idx % w + origin[0]).astype(np.float64)
    v = (idx // w + origin[1]).astype(np.float64)
    stand_out, rms, slope = _against_floor(grey, labels, grown, idx, lab, n, white, bright)
    top = np.zeros(n)
    np.maximum.at(top, lab, stand_out)
    top = np.maximum(top, 1e-9)
    # coverage: how far a pixel stands out from the floor, above the floor's own ripple and at
    # least half the seeding contrast (measured on the building: half the centre error of
    # weighing the hat above a fixed level)
    level = np.maximum(rms, 0.5 * limits.contrast)
    wgt = np.clip((stand_out - level[lab]) / np.maximum(top[lab] - level[lab], 1e-9), 0.0, 1.0)

    def total(x: np.ndarray) -> np.ndarray:
        return np.bincount(lab, x, n)

    m00 = total(wgt)
    ok = m00 > 0
    m00 = np.where(ok, m00, 1.0)
    cu, cv_ = total(wgt * u) / m00, total(wgt * v) / m00
    du, dv = u - cu[lab], v - cv_[lab]
    a = total(wgt * du * du) / m00 + 1.0 / 12.0  # + the variance of the pixel box
    b = total(wgt * du * dv) / m00
    c = total(wgt * dv * dv) / m00 + 1.0 / 12.0
    half_sum, half_diff = 0.5 * (a + c), np.sqrt((0.5 * (a - c)) ** 2 + b * b)
    major = 2.0 * np.sqrt(half_sum + half_diff)
    minor = 2.0 * np.sqrt(np.maximum(half_sum - half_diff, 1e-12))
    angle = 0.5 * np.arctan2(2.0 * b, a - c)
    along = du * np.cos(angle)[lab] + dv * np.sin(angle)[lab]
    across = -du * np.sin(angle)[lab] + dv * np.cos(angle)[lab]
    skew = np.hypot(total(wgt * along**3) / m00 / (0.5 * major) ** 3,
                    total(wgt * across**3) / m00 / (0.5 * minor) ** 3)
    fill = m00 / (np.pi * major * minor)
    step = slope * major / top
    clutter = rms / top
    quality = _quality(fill, peak, m00, limits)
    keep = (
        ok
        & (np.arange(n) > 0)
        & bright
        & (m00 >= limits.min_area)
        & (m00 <= limits.max_area)
        & (major <= limits.max_elongation * minor)
        & (fill >= limits.min_fill)
        & (fill <= limits.max_fill)
        & (quality >= limits.min_quality)
        & (major <= limits.max_axis)
    )
    return [
        Detection(centre=np.array([cu[k], cv_[k]]), axes=np.array([major[k], minor[k]]),
                  angle=float(angle[k]), white=white, quality=float(quality[k]),
                  area=float(m00[k]), contrast=float(peak[k]), skew=float(skew[k]),
                  step=float(step[k]), clutter=float(clutter[k]))
        for k in np.flatnonzero(keep)
    ]


def _against_floor(grey: np.ndarray, labels: np.ndarray, grown: np.ndarray, idx: np.ndarray,
                   lab: np.ndarray, n: int, white: bool, wanted: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The floor around each component, as a plane of grey levels fitted to a ring 2-3 px
    beyond its seed (outside every grown blob); then per grown pixel (flat indices `idx`,
    labels `lab`) how far it stands out from that plane towards the blob's polarity, and per
    component the ring's rms residual (the floor's texture and clutter, grey levels) and the
    plane's slope (grey levels per px: a wall, glare or the robot's body beside the blob).
    Measured against the grey levels, not the hat: the hat of bright textured floor, or beside
    walls, is uneven and would weigh in as partial coverage on one side. Only the `wanted`
    components (bool per label) are measured."""
    w = grey.shape[1]
    outer = cv2.dilate(labels.astype(np.float32), np.ones((7, 7), np.uint8))
    ring = np.flatnonzero((outer > 0) & (grown == 0))
    ring_lab = outer.ravel()[ring].astype(np.int64)
    ring, ring_lab = ring[wanted[ring_lab]], ring_lab[wanted[ring_lab]]
    g = grey.ravel()[ring].astype(np.float64)
    count = np.maximum(np.bincount(ring_lab, minlength=n), 1).astype(np.float64)
    ru, rv = (ring % w).astype(np.float64), (ring // w).astype(np.float64)
    mu, mv = np.bincount(ring_lab, ru, n) / count, np.bincount(ring_lab, rv, n) / count
    terms = (np.ones_like(ru), ru - mu[ring_lab], rv - mv[ring_lab])
    normal = np.stack([np.stack([np.bincount(ring_lab, p * q, n) for q in terms], -1) for p in terms], -2)
    rhs = np.stack([np.bincount(ring_lab, p * g, n) for p in terms], -1)
    coef = np.linalg.solve(normal + 1e-6 * np.eye(3), rhs[..., None])[..., 0]
    residual = g - np.einsum("nk,kn->n", coef[ring_lab], np.stack(terms))
    rms = np.sqrt(np.bincount(ring_lab, residual**2, n) / count)
    plane = coef[lab, 0] + coef[lab, 1] * (idx % w - mu[lab]) + coef[lab, 2] * (idx // w - mv[lab])
    stand_out = grey.ravel()[idx].astype(np.float64) - plane
    return (stand_out if white else -stand_out), rms, np.hypot(coef[:, 1], coef[:, 2])


def _quality(fill: np.ndarray, contrast: np.ndarray, area: np.ndarray, limits: Limits
             ) -> np.ndarray:
    """0..1: near 1 for a well-filled, high-contrast blob of several pixels; each factor falls
    off smoothly towards the limits."""
    shape = np.exp(-np.abs(1.0 - fill) / 0.25)
    strength = 1.0 - np.exp(-np.maximum(contrast - 0.5 * limits.contrast, 0.0)
                            / (2.0 * limits.contrast))
    size = 1.0 - np.exp(-area / 4.0)
    return np.clip(shape * strength * size, 0.0, 1.0)


def _cv_blob(grey: np.ndarray, limits: Limits, origin: tuple[int, int]) -> list[Detection]:
    """OpenCV's SimpleBlobDetector with the same area and elongation limits (the baseline; it
    gives no ellipse, contrast or quality, so those are a circle, 0 and 1)."""
    found = []
    for white in (False, True):
        params = cv2.SimpleBlobDetector_Params()
        params.filterByColor = True
        params.blobColor = 255 if white else 0
        params.minArea = limits.min_area
        params.maxArea = limits.max_area
        params.filterByCircularity = False
        params.filterByInertia = True
        params.minInertiaRatio = 1.0 / limits.max_elongation**2
        params.filterByConvexity = False
        params.minThreshold, params.maxThreshold, params.thresholdStep = 20, 240, 10
        params.minDistBetweenBlobs = 2.0
        detector = cv2.SimpleBlobDetector_create(params)
        for kp in detector.detect(np.clip(grey, 0, 255).astype(np.uint8)):
            r = kp.size / 2.0
            found.append(Detection(centre=np.array(kp.pt, float) + origin, axes=np.array([r, r]),
                                   angle=0.0, white=white, quality=1.0, area=np.pi * r * r,
                                   contrast=0.0))
    return found
