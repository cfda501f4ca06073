"""Specular-to-diffuse (the paper's eq. 4) in the maximum-chromaticity form of Yang, Wang and
Ahuja 2010, "Real-time specular highlight removal using bilateral filtering" (ECCV).

Dichromatic model under a white light: I = D + s, with s the same in every channel. With
sigma_c = I_c / sum(I) the chromaticity and Lambda the maximum diffuse chromaticity of the
pixel, the specular part is s = (max_c I_c - Lambda sum_c I_c) / (1 - 3 Lambda) and
I_D = I - s. Lambda is unknown at a highlight: Yang estimates it by repeatedly replacing
max_c sigma_c by its joint bilateral average over pixels of the same specular-free
chromaticity, keeping the larger value, until nothing rises by more than a tolerance.

What we change, each measured on the four standard images (see `bench.experiments.light_filter`):
- the range guide is the specular-free *hue* (where a pixel sits on the boundary of the
  chromaticity triangle, a circular coordinate) rather than Yang's lambda_max, which maps a
  pure red and a pure green to the same value and so mixes their chromaticities;
- a noise margin: Lambda may rise only by more than `noise / sum(I)` (the chromaticity noise of
  a pixel grows as it gets darker), so diffuse pixels darker than their neighbourhood's mean
  are no longer stripped of their noise as if it were a highlight;
- the achromatic guard: eq. 4 divides by 1 - 3 Lambda, zero for grey, black and white. A
  pixel whose chroma max_c I_c - min_c I_c (invariant to a white highlight) is below
  `min_chroma` has no usable chromaticity: it is left as it is and lends nothing to others,
  so black and white landmarks keep their contrast; Lambda within 1e-4 of 1/3 also removes
  nothing; s is clipped to [0, min_c I_c], since no diffuse channel is negative;
- spike suppression: s is cut to its Gaussian-smoothed value where it exceeds it
  (`suppress_spikes`), since a highlight is smooth and inference errors are not;
- the no-harm rule: where the separation is ill-posed the pixel is kept as it is. A grey or
  white surface under a white highlight keeps the chroma of grey, which is sensor noise; its
  hue then points anywhere, the bilateral average hands it the Lambda of whichever coloured
  surface shares that hue, and eq. 4, which divides by 3 Lambda - 1, turns the mismatch into a
  large s (a grey pixel goes dark); a clipped channel has lost the chroma outright. So a pixel
  is kept, and lends nothing, where a channel is clipped (`saturated`) or its chroma is below
  `noise_chroma` sensor noise sds (`readable`); it is kept where the Lambda it receives would
  leave less than `share` sd / chroma of its light diffuse (`borrowed`: a near-grey surface
  next to a coloured one of its hue). A pale or near-grey surface beside a more saturated one
  of its hue looks like a highlight on that one to every test above, so four bounds follow,
  each measured (`bench.experiments.light_filter`): Lambda is at most the largest max
  chromaticity of a readable pixel within the lift patch (`nearby_chromaticity`: a highlight's
  own surface shows its colour beside it, a surface a patch away lends nothing; alone it keeps
  no scene within the target, but it gains cups 0.3 dB and masks 0.2, which the bounds below
  then spend); the noise margin is `noise_sds` sds; s is at most the lift of its weakest
  channel above that channel's surroundings (`lift`, eq. 1's dark channel: light lifts the weakest channel above
  its unlit surroundings), over its minimum in the patch plus `noise_chroma` sds where the
  chroma is at least `opening_chroma` sds, and, tighter, over its opening less
  `opening_margin` sds where it is less (a faint colour next to a darker surface); and s is at
  most chroma^2 / (`snr` sd) (`snr_cap`: the fainter a colour against the noise, the less
  light it can be read to carry). The sd is measured on the image (`noise_level`) unless
  `sensor_noise` gives it. Measured on seeded synthetic scenes of white, grey and near-grey
  objects with their true diffuse image (`bench.experiments.light_filter.achromatic_scene`):
  without the rule the filter lost up to 21 dB on them. What the bounds still miss: a pale
  surface on or beside a more saturated one of its hue over more than the patch, whose colour
  is well measured (a pale sphere on a coloured plane of its hue).
For noisy cameras (the front-end's frames, `filters.light.REMOVE_LIGHT`): s may be capped at
`ratio` times the chroma (a pale wall of the floor's hue is not a lit floor), the opening's
bound may serve everywhere, and the fast path (`scale` > 1) estimates s on the shrunk image
and interpolates it back.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from filters.bilateral import BilateralGrid
from filters.validation import check_mask, check_rgb, check_signal, like, to_float

GUIDES = ("hue", "lambda")
SATURATED = 0.98
"""A channel at or above this fraction of full scale is clipped: its pixel's chroma is lost."""


@dataclass(frozen=True)
class Settings:
    """Parameters of the specular filter; the defaults are the ones measured in
    `bench.experiments.light_filter`, the same for every image."""

    sigma_space: float | None = 0.25  # spatial sigma, fraction of min(H, W) (Yang: 0.25); None: global
    sigma_range: float = 0.02  # range sigma in guide units (Yang: 0.04 on lambda_max)
    guide: str = "hue"  # "hue" (ours) or "lambda" (Yang's lambda_max)
    noise: float = 0.003  # chromaticity noise times sum(I): the margin a rise must clear
    min_chroma: float = 2.0 / 255.0  # below this max - min a pixel counts as achromatic
    tolerance: float = 0.03  # stop once no Lambda rises by more (Yang: 0.03)
    max_iterations: int = 10
    stride: int = 1  # splat every stride-th pixel (a fast path)
    scale: int = 1  # estimate the specular part on the image shrunk by this factor (a fast path)
    smooth: float = 0.8  # sigma (px) of `suppress_spikes`; 0 turns it off
    guide_blur: int = 1  # box (px) over which the specular-free image is averaged for the guide
    ratio: float = np.inf  # the specular part may not exceed ratio * (max_c I_c - min_c I_c)
    saturated: float = SATURATED  # a pixel whose brightest channel reaches this is kept (inf: never)
    noise_chroma: float = 5.0  # chroma below this many sensor noise sds is noise: the pixel is kept
    share: float = 0.7  # kept if less than share * sd / chroma of its light would stay diffuse
    noise_sds: float = 1.75  # the noise margin is at least this many sensor noise sds
    lift_patch: int = 31  # px (full resolution): the patch of `lift` and `nearby_chromaticity`
    opening_chroma: float = 14.0  # sds of chroma below which `lift` is the opening's (inf: everywhere)
    opening_margin: float = 5.0  # sds taken off the opening's lift (see `lift`)
    snr: float = 2.0  # s <= chroma^2 / (snr sd) (`snr_cap`); 0 turns it off
    nearby: bool = True  # Lambda at most the largest max chromaticity within the patch (`nearby_chromaticity`)
    sensor_noise: float | None = None  # sd of the sensor noise (fraction of full scale); None: measured

    def __post_init__(self) -> None:
        if self.guide not in GUIDES:
            raise ValueError(f"guide must be one of {GUIDES}, got {self.guide!r}")
        if self.sigma_space is not None and not self.sigma_space > 0:
            raise ValueError(f"sigma_space must be positive or None, got {self.sigma_space!r}")
        for name in ("sigma_range", "tolerance"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if not self.saturated > 0:
            raise ValueError(f"saturated must be positive (inf: never), got {self.saturated!r}")
        if self.sensor_noise is not None and not self.sensor_noise >= 0:
            raise ValueError(f"sensor_noise must be non-negative or None, got {self.sensor_noise!r}")
        for name in ("noise", "min_chroma", "smooth", "ratio", "noise_chroma", "share", "noise_sds",
                     "opening_chroma", "opening_margin", "snr"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be non-negative, got {getattr(self, name)!r}")
        for name in ("max_iterations", "stride", "scale", "guide_blur", "lift_patch"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")


YANG = Settings(
    sigma_range=0.04, guide="lambda", noise=0.0, min_chroma=0.0, max_iterations=50, smooth=0.0,
    saturated=np.inf, share=0.0, lift_patch=1, sensor_noise=0.0,
)
"""Plain Yang 2010 as SIHR runs it (lambda_max guide, no noise margin, no achromatic guard, no
no-harm rule: clipped pixels are filtered and the sensor is taken to be noiseless)."""


def specular_free_hue(rgb: np.ndarray) -> np.ndarray:
    """Position of each pixel's specular-free chromaticity (I - min_c I_c, normalised) on the
    boundary of the chromaticity triangle: 0..1 from red to green, 1..2 green to blue, 2..3
    blue to red; circular with period 3 and unchanged by adding white light. Grey (no hue)
    maps to 1. `rgb` is (..., 3)."""
    free = rgb - channel_min(rgb)[..., None]
    free = free / _safe(channel_sum(free))[..., None]
    weakest = rgb.argmin(axis=-1)
    hue = np.choose(weakest, [1.0 + free[..., 2], 2.0 + free[..., 0], free[..., 1]])
    return np.mod(hue, 3.0).astype(np.float32)


def lambda_max(rgb: np.ndarray) -> np.ndarray:
    """Yang's approximate maximum diffuse chromaticity max_c (sigma_c - sigma_min) /
    (1 - 3 sigma_min); 1/3 for grey, where it is undefined."""
    low = channel_min(rgb)
    spread = channel_sum(rgb) - 3.0 * low
    return np.where(spread > 0, (channel_max(rgb) - low) / _safe(spread), 1.0 / 3.0).astype(np.float32)


def max_chromaticity(rgb: np.ndarray) -> np.ndarray:
    """max_c I_c / sum_c I_c, 1/3 where the pixel is black."""
    total = channel_sum(rgb)
    return np.where(total > 0, channel_max(rgb) / _safe(total), 1.0 / 3.0).astype(np.float32)


def channel_min(rgb: np.ndarray) -> np.ndarray:
    """min_c I_c of a (..., 3) array (channel slices: numpy's axis reduction is slow here)."""
    return np.minimum(np.minimum(rgb[..., 0], rgb[..., 1]), rgb[..., 2])


def channel_max(rgb: np.ndarray) -> np.ndarray:
    """max_c I_c of a (..., 3) array."""
    return np.maximum(np.maximum(rgb[..., 0], rgb[..., 1]), rgb[..., 2])


def chroma(rgb: np.ndarray) -> np.ndarray:
    """max_c I_c - min_c I_c, the colour a white highlight leaves unchanged."""
    return channel_max(rgb) - channel_min(rgb)


def channel_sum(rgb: np.ndarray) -> np.ndarray:
    """sum_c I_c of a (..., 3) array."""
    return rgb[..., 0] + rgb[..., 1] + rgb[..., 2]


def _safe(denominator: np.ndarray) -> np.ndarray:
    """`denominator` with its non-positive entries replaced by 1 (their result is discarded)."""
    return np.where(denominator > 0, denominator, 1.0)


_HIGH_PASS = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)  # Immerkaer 1996: sd 6 sigma


def noise_level(rgb: np.ndarray) -> float:
    """The sd of white sensor noise in an H x W x 3 float image (in its units), robustly: the
    median absolute response of Immerkaer's high-pass, which cancels smooth shading (edges and
    texture are outliers the median mostly ignores), over the three channels, times 1.4826 / 6.
    Zero for an image under 3 x 3 pixels."""
    if min(rgb.shape[:2]) < 3:
        return 0.0
    response = cv2.filter2D(rgb, -1, _HIGH_PASS)[1:-1, 1:-1]
    return float(np.median(np.abs(response))) * 1.4826 / 6.0


def sensor_sd(rgb: np.ndarray, settings: Settings, scale: int = 1) -> float:
    """The sensor noise sd of an image, fraction of full scale: `settings.sensor_noise` if
    given, else `noise_level`; `rgb` is that image shrunk by area averaging over `scale` x
    `scale` pixels and its own sd is returned (the noise the estimate there sees)."""
    if settings.sensor_noise is not None:
        return settings.sensor_noise / scale
    return noise_level(rgb)


def chroma_floor(settings: Settings, sensor: float) -> float:
    """The chroma below which a pixel counts as having no colour: `settings.min_chroma`, or
    `settings.noise_chroma` sensor noise sds if that is more (the chroma noise alone gives a
    grey pixel: the range of three N(0, sd^2) exceeds 5 sd once in about 800)."""
    return max(settings.min_chroma, settings.noise_chroma * sensor)


def readable(rgb: np.ndarray, settings: Settings, sensor: float) -> np.ndarray:
    """bool (...): the pixels of a (..., 3) float image whose colour the dichromatic model can
    read (the no-harm rule; `sensor` is the noise sd): no channel clipped (all below
    `settings.saturated`) and chroma at least `chroma_floor`. The others are kept as they are
    and lend nothing to their neighbours."""
    return (channel_max(rgb) < settings.saturated) & (chroma(rgb) >= max(chroma_floor(settings, sensor), 1e-6))


def _strided(shape: tuple[int, int], stride: int) -> np.ndarray:
    """Flat indices of every stride-th pixel in each direction."""
    rows = np.arange(0, shape[0], stride)[:, None] * shape[1]
    return (rows + np.arange(0, shape[1], stride)[None, :]).ravel()


def estimate_lambda(
    pixels: np.ndarray,
    shape: tuple[int, int],
    receivers: np.ndarray,
    settings: Settings,
    sensor: float = 0.0,
    usable: np.ndarray | None = None,
) -> np.ndarray:
    """The maximum diffuse chromaticity Lambda at `receivers` (flat indices into the H x W
    image `shape` whose (H*W, 3) float `pixels` are given), by Yang's iterative joint
    bilateral scheme with our guide, noise margin (`settings.noise` or `settings.noise_sds`
    sensor noise sds `sensor`, the larger) and achromatic guard (module docstring). Pixels that
    are not `usable` (flat bool; default `readable`) keep their own max chromaticity and lend
    nothing, nor do pixels at full scale; with `settings.stride` > 1 only every stride-th pixel
    lends."""
    if usable is None:
        usable = readable(pixels, settings, sensor)
    current = max_chromaticity(pixels)
    candidates = _strided(shape, settings.stride) if settings.stride > 1 else np.arange(len(pixels))
    sources = candidates[usable[candidates] & (channel_max(pixels[candidates]) < 1.0)]
    targets = receivers[usable[receivers]]
    if len(targets) == 0 or len(sources) == 0:
        return current[receivers]
    free = pixels
    if settings.guide_blur > 1:  # the specular-free image, averaged: a less noisy guide
        free = pixels - channel_min(pixels)[..., None]
        free = cv2.blur(free.reshape(*shape, 3), (settings.guide_blur,) * 2).reshape(-1, 3)
    guide = (specular_free_hue if settings.guide == "hue" else lambda_max)(free)
    grid = BilateralGrid(
        shape,
        None if settings.sigma_space is None else settings.sigma_space * min(shape),
        settings.sigma_range,
        (sources, guide[sources]),
        (targets, guide[targets]),
        period=3.0 if settings.guide == "hue" else None,
    )
    margin = max(settings.noise, settings.noise_sds * sensor) / np.maximum(channel_sum(pixels[targets]), 1e-6)
    weight = np.ones(len(sources), np.float32)
    for _ in range(settings.max_iterations):
        before = current[targets]
        after = np.maximum(before, grid.filter(current[sources], weight, before) - margin)
        current[targets] = after
        if not np.any(after - before > settings.tolerance):
            break
    return current[receivers]


def specular_part(rgb: np.ndarray, estimate: np.ndarray, ratio: float = np.inf) -> np.ndarray:
    """Eq. 4's specular term s = (max_c I_c - Lambda sum_c I_c) / (1 - 3 Lambda), so that
    I_D = I - s; clipped to [0, min_c I_c] and zero where Lambda is within 1e-4 of 1/3
    (achromatic). `rgb` is (..., 3), `estimate` the matching (...)."""
    denominator = 1.0 - 3.0 * estimate
    chromatic = denominator < -3e-4
    specular = (channel_max(rgb) - estimate * channel_sum(rgb)) / np.where(chromatic, denominator, -1.0)
    return np.clip(np.where(chromatic, specular, 0.0), 0.0, ceiling(rgb, ratio)).astype(np.float32)


def borrowed(rgb: np.ndarray, estimate: np.ndarray, doubt: float) -> np.ndarray:
    """bool (...): pixels whose Lambda `estimate` would leave less of their light diffuse,
    sum(I_D) / sum(I), than `doubt` / chroma: those whose colour is too faint for the
    chromaticity their neighbours lent them (a near-grey surface of a coloured one's hue). The
    share left is (3 sigma_max - 1) / (3 Lambda - 1), sigma_max the pixel's own max
    chromaticity; `doubt` is a multiple of the noise sd, in the units of `rgb`."""
    if doubt <= 0:
        return np.zeros(rgb.shape[:-1], bool)
    left = (3.0 * max_chromaticity(rgb) - 1.0) / np.maximum(3.0 * estimate - 1.0, 1e-6)
    return left * chroma(rgb) < doubt


def lift_window(settings: Settings, scale: int = 1) -> int:
    """The side (px, odd) of `settings.lift_patch` on an image shrunk by `scale`."""
    return max(settings.lift_patch // scale, 1) | 1


def lift(rgb: np.ndarray, settings: Settings, sensor: float, scale: int = 1) -> np.ndarray:
    """H x W: how far light may have lifted each pixel, from the weakest channel min_c I_c and
    its surroundings in the `settings.lift_patch` patch (divided by `scale` on a shrunk image):
    light lifts the weakest channel above that of its unlit surroundings (eq. 1's dark
    channel), so a removal beyond it is not light but a chromaticity borrowed from another
    surface. Infinite (no bound) for a patch of 1.

    Two bounds, chosen per pixel by its chroma (`sensor` is the noise sd): where the chroma is
    at least `settings.opening_chroma` sds, min_c I_c less its minimum over the patch plus
    `settings.noise_chroma` sds; below, min_c I_c less its opening by the patch (the white
    top-hat: what stands above its surroundings on a spot narrower than the patch, as a
    highlight does) less `settings.opening_margin` sds, and never below 0. The minimum bounds a
    pale surface beside a darker one only a patch away from their edge, where it takes the
    darker one's Lambda; the opening bounds it up to the edge (the top-hat of a noisy flat
    surface is a few sds, hence its margin), but is tighter on texture too (part of a highlight
    over a dark pattern stays), which a well-measured colour does not need: measured in
    `bench.experiments.light_filter`; `remove_light` uses the opening everywhere."""
    patch = lift_window(settings, scale)
    if patch == 1:
        return np.full(rgb.shape[:2], np.inf, np.float32)
    low = channel_min(rgb)
    square = np.ones((patch, patch), np.uint8)
    floor = cv2.erode(low, square, borderType=cv2.BORDER_REPLICATE)
    minimum = low - floor + np.float32(settings.noise_chroma * sensor)
    if settings.opening_chroma <= 0:
        return minimum
    opened = cv2.dilate(floor, square, borderType=cv2.BORDER_REPLICATE)
    opening = np.maximum(low - opened - np.float32(settings.opening_margin * sensor), np.float32(0.0))
    if settings.opening_chroma == np.inf:
        return opening
    return np.where(chroma(rgb) < np.float32(settings.opening_chroma * sensor), opening, minimum)


def nearby_chromaticity(rgb: np.ndarray, usable: np.ndarray, patch: int) -> np.ndarray:
    """H x W: the largest max chromaticity among the `usable` (flat bool) pixels of an H x W x 3
    float image in the `patch` x `patch` window around each pixel (0 where there is none;
    infinite, no bound, for a patch of 1). A highlight lies on a surface whose unlit part shows
    its diffuse chromaticity beside it, so a pixel's Lambda need not exceed this; a pale or
    near-grey object with no more saturated surface of its hue within the patch keeps its own."""
    if patch == 1:
        return np.full(rgb.shape[:2], np.inf, np.float32)
    lenders = np.where(usable.reshape(rgb.shape[:2]), max_chromaticity(rgb), np.float32(0.0))
    square = np.ones((patch, patch), np.uint8)
    return cv2.dilate(lenders.astype(np.float32), square, borderType=cv2.BORDER_REPLICATE)


def snr_cap(rgb: np.ndarray, snr: float, sensor: float) -> np.ndarray:
    """(...): the most specular light a pixel of a (..., 3) image may be read to hold from its
    colour, chroma^2 / (`snr` `sensor`): s / chroma, eq. 4's amplification of the colour, at most
    the colour's signal-to-noise ratio chroma / sensor over `snr`. A faint colour (a near-grey
    or pale surface, a white disc's edge) cannot carry a large s; a strong one is not bounded.
    Infinite when `snr` or `sensor` is 0."""
    if snr <= 0 or sensor <= 0:
        return np.full(rgb.shape[:-1], np.inf, np.float32)
    spread = chroma(rgb)
    return spread * spread / np.float32(snr * sensor)


def ceiling(
    rgb: np.ndarray, ratio: float = np.inf, min_chroma: float = 0.0, saturated: float = np.inf
) -> np.ndarray:
    """The most specular light a pixel can hold: min_c I_c (no diffuse channel is negative),
    at most `ratio` times its chroma max_c I_c - min_c I_c (which a white highlight leaves
    unchanged: the less colour a pixel has, the less its chromaticity can tell), and none
    when the chroma is below `min_chroma` (achromatic) or a channel reaches `saturated`
    (clipped). In the units of `rgb`."""
    top = channel_min(rgb)
    spread = chroma(rgb)
    if np.isfinite(ratio):
        top = np.minimum(top, np.float32(ratio) * spread)
    return np.where((spread < min_chroma) | (channel_max(rgb) >= saturated), 0, top)


def suppress_spikes(specular: np.ndarray, sigma: float) -> np.ndarray:
    """min(s, G_sigma * s) on an H x W specular image: a highlight is smooth across a surface,
    so a removal far above its neighbours' (a mixed edge pixel, a noisy desaturated one) is
    cut back to their level, while a highlight's interior keeps its own."""
    if sigma <= 0:
        return specular
    return np.minimum(specular, cv2.GaussianBlur(specular, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE))


def specular_image(
    rgb: np.ndarray, receivers: np.ndarray, settings: Settings, sensor: float, scale: int = 1
) -> np.ndarray:
    """The specular part (H x W float32) of an H x W x 3 float image at the `receivers` (flat
    indices; zero elsewhere), spikes suppressed, under the no-harm rule (`sensor` is the
    image's noise sd; `scale` how far it was shrunk, for `settings.lift_patch`): Lambda at most
    the `nearby_chromaticity` (with `settings.nearby`; never below the pixel's own), zero where
    the pixel is not `readable` or `borrowed`, and at most its `lift` and `snr_cap`."""
    shape = rgb.shape[:2]
    pixels = rgb.reshape(-1, 3)
    specular = np.zeros(len(pixels), np.float32)
    usable = readable(pixels, settings, sensor)
    estimate = estimate_lambda(pixels, shape, receivers, settings, sensor, usable)
    own = pixels[receivers]
    if settings.nearby:
        nearby = nearby_chromaticity(rgb, usable, lift_window(settings, scale)).ravel()[receivers]
        estimate = np.minimum(estimate, np.maximum(max_chromaticity(own), nearby))
    part = specular_part(own, estimate, settings.ratio)
    part = np.minimum(part, snr_cap(own, settings.snr, sensor))
    part = np.minimum(part, lift(rgb, settings, sensor, scale).ravel()[receivers])
    kept = ~usable[receivers] | borrowed(own, estimate, settings.share * sensor)
    specular[receivers] = np.where(kept, np.float32(0.0), part)
    return suppress_spikes(specular.reshape(shape), settings.smooth)


def specular_to_diffuse(
    image: np.ndarray, mask: np.ndarray | None = None, settings: Settings = Settings()
) -> np.ndarray:
    """The diffuse part of `image` (uint8 or float RGB, H x W x 3; same dtype out). With a
    bool H x W `mask` only masked pixels change; a float mask in [0, 1] weighs the specular
    part removed from each pixel (a soft mask, see `filters.light.light_weight`). With
    `settings.scale` > 1 the specular part is estimated on the image shrunk by that factor and
    interpolated back (a highlight is smooth), the fast path. Pixels where the separation is
    ill-posed are kept as they are (the no-harm rule, module docstring). All-black or
    all-saturated images, and any malformed input, raise ValueError."""
    image = check_signal(check_rgb(image))
    weight = None if mask is None else check_mask(mask, image.shape)
    if settings.scale > 1:
        return _fast(image, weight, settings)
    receivers = np.arange(image.shape[0] * image.shape[1]) if weight is None else np.flatnonzero(weight)
    result = image.copy()
    if len(receivers) == 0:
        return result
    flat = image.reshape(-1, 3)
    rgb = to_float(image)
    specular = specular_image(rgb, receivers, settings, sensor_sd(rgb, settings)).ravel()[receivers]
    if weight is not None and weight.dtype != np.bool_:
        specular = specular * weight.ravel()[receivers]
    base = to_float(flat[receivers]) if image.dtype == np.uint8 else flat[receivers]
    result.reshape(-1, 3)[receivers] = like(base - specular[:, None], image)
    return result


def _zero_where(values: np.ndarray, levels: np.ndarray, threshold: float, below: bool) -> np.ndarray:
    """uint8 `values` set to 0 where the uint8 `levels` are below `threshold` (`below`) or at
    or above it (not `below`), with OpenCV (a numpy boolean mask costs a frame 0.1 ms)."""
    if threshold == np.inf:
        return np.zeros_like(values) if below else values
    kind = cv2.THRESH_BINARY if below else cv2.THRESH_BINARY_INV
    return cv2.min(values, cv2.threshold(levels, float(np.ceil(threshold)) - 1.0, 255, kind)[1])


def _fast(image: np.ndarray, weight: np.ndarray | None, settings: Settings) -> np.ndarray:
    """The fast path of `specular_to_diffuse`: the specular part estimated on the image
    shrunk by `settings.scale` and interpolated back (a highlight is smooth); at full
    resolution only whole-frame operations run: the pixels the no-harm rule keeps are found
    there with the sensor noise of the full image (the shrunk one's times the scale)."""
    height, width = image.shape[:2]
    size = (max(width // settings.scale, 1), max(height // settings.scale, 1))
    small = to_float(cv2.resize(image, size, interpolation=cv2.INTER_AREA))
    sensor = sensor_sd(small, settings, settings.scale)
    specular = specular_image(small, np.arange(size[0] * size[1]), settings, sensor, settings.scale)
    floor = chroma_floor(settings, sensor * settings.scale)
    specular = cv2.resize(specular, (width, height), interpolation=cv2.INTER_LINEAR)
    if image.dtype == np.uint8:  # in 8-bit levels with OpenCV: a frame's budget is 2 ms
        red, green, blue = cv2.split(image)
        top = cv2.min(cv2.min(red, green), blue)
        brightest = cv2.max(cv2.max(red, green), blue)
        spread = cv2.subtract(brightest, top)
        if np.isfinite(settings.ratio):
            top = cv2.min(top, cv2.convertScaleAbs(spread, alpha=settings.ratio))
        top = _zero_where(top, spread, floor * 255.0, below=True)  # no colour
        top = _zero_where(top, brightest, settings.saturated * 255.0, below=False)  # clipped
        if weight is not None and weight.dtype != np.bool_:
            specular *= weight
        step = cv2.min(cv2.convertScaleAbs(specular, alpha=255.0), top)
        if weight is not None and weight.dtype == np.bool_:
            step *= weight
        return cv2.subtract(image, cv2.merge([step, step, step]))
    specular = np.minimum(specular, ceiling(image, settings.ratio, floor, settings.saturated))
    if weight is not None:
        specular *= weight
    return np.clip(image - specular[..., None], 0.0, 1.0).astype(image.dtype)
