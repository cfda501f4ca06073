"""Sub-pixel centres of ellipses of known shape, fitted to the image with a robust loss.

A moment centroid weighs every pixel of a blob alike, so whatever touches the blob (a wall
cutting it, glare beside it, a fleck of texture in its edge) pulls its centre, by up to a pixel
on the building's far circles. When the ellipse's shape is known (a circle of known size on the
floor images as an ellipse whose axes follow from where it lies), its centre is better found by
fitting that ellipse: per pixel of a window, grey = floor plane + contrast x coverage(centre),
the coverage anti-aliased over the pixel box (and blurred by the lens's point-spread function,
when it has one); Gauss-Newton on the centre, the plane and the
contrast at once, with Tukey weights on the residuals, so pixels the model does not explain (a
wall, glare, a fleck) drop out and the visible part of the edge fixes the centre. Saturated
pixels carry no weight. Pure numpy; the caller supplies the shapes.

Two options serve a camera whose lens blurs (`bench.frontend.pipeline.Optics`): a quadratic
floor instead of the plane (`background=2`: a highlight's curve across a near circle's window,
which a plane leaves in the residuals and the centre absorbs), and a bounded fit (`bounded`:
Gauss-Newton kept within REACH of the start, the bounded optimum, instead of falling back to the
start when the fit leaves it; that fallback is a switch that flips with the image noise, the
source of most of the errors that do not repeat under fresh noise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

HALF = 13  # px, half-side of the largest window (semi-major axes up to HALF - MARGIN)
MARGIN = 3  # px of floor around the ellipse in the window
ITERATIONS = 8
REACH = 0.3  # of the semi-axes: a fit that moves the centre further from its start is not trusted
TUKEY = 4.685  # in robust standard deviations
SCALE_FLOOR = 0.12  # of the contrast: residuals this size are the model's own (its anti-aliasing), not outliers
SATURATED = (1.0, 254.0)  # grey levels at or beyond which a pixel tells nothing


@dataclass(frozen=True)
class EllipseFit:
    """How one ellipse's fit went: whether its centre was refined (False: the fit failed or
    would move the centre further than REACH of its semi-axes; the start was kept then, but a
    bounded fit that only reached that far keeps its bounded optimum on the edge); the share of
    its window's pixels the robust loss set aside (0 clean .. 1); the residuals' robust scale
    over the fitted contrast; the centre's standard errors (px) along the ellipse's major and
    minor axes, from the fit's normal equations."""

    refined: bool
    outliers: float
    noise: float
    se: tuple[float, float]


@dataclass(frozen=True, eq=False)
class EllipseFits:
    """The fits of N ellipses: centres (N, 2) px (the start where not refined) and, per
    ellipse, the `EllipseFit` fields as arrays."""

    centre: np.ndarray
    refined: np.ndarray
    outliers: np.ndarray
    noise: np.ndarray
    se: np.ndarray

    def __getitem__(self, k: int) -> EllipseFit:
        return EllipseFit(bool(self.refined[k]), float(self.outliers[k]), float(self.noise[k]),
                          (float(self.se[k, 0]), float(self.se[k, 1])))


def _median(values: np.ndarray, mask: np.ndarray, empty: float) -> np.ndarray:
    """Per row, the (upper) median of `values` where `mask` (`empty` where none)."""
    count = mask.sum(axis=1)
    ordered = np.sort(np.where(mask, values, np.inf), axis=1)
    out = ordered[np.arange(len(values)), np.minimum(count // 2, values.shape[1] - 1)]
    return np.where(count > 0, out, empty)


def coverage(du: np.ndarray, dv: np.ndarray, axes: np.ndarray, angle: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The share of each pixel (offsets du, dv (N, P) px of its centre from the ellipse's
    centre) covered by the ellipse with semi-axes (N, 2) and angle (N,), and its derivatives
    with respect to the ellipse's centre (u, v). With rho the ellipse's normalised radius
    (1 on its edge), the share is a linear ramp, 0.5 - (rho - 1) / (|d rho/du| + |d rho/dv|):
    the distance to the edge over the edge's span across the pixel box (exact for a straight
    edge; the renderer's anti-aliasing)."""
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    ia, ib = 1.0 / axes[:, :1] ** 2, 1.0 / axes[:, 1:] ** 2
    quu, quv, qvv = c * c * ia + s * s * ib, c * s * (ia - ib), s * s * ia + c * c * ib
    rho = np.maximum(np.sqrt(quu * du * du + 2 * quv * du * dv + qvv * dv * dv), 1e-9)
    ru, rv = (quu * du + quv * dv) / rho, (quv * du + qvv * dv) / rho
    span = np.maximum(np.abs(ru) + np.abs(rv), 1e-9)
    ramp = 0.5 - (rho - 1.0) / span
    inside = (ramp > 0.0) & (ramp < 1.0)
    huu, huv, hvv = (quu - ru * ru) / rho, (quv - ru * rv) / rho, (qvv - rv * rv) / rho
    su, sv = np.sign(ru), np.sign(rv)
    k = (rho - 1.0) / span**2
    ramp_u = -ru / span + k * (su * huu + sv * huv)
    ramp_v = -rv / span + k * (su * huv + sv * hvv)
    # moving the centre by +d moves every pixel's offset by -d
    return np.clip(ramp, 0.0, 1.0), np.where(inside, -ramp_u, 0.0), np.where(inside, -ramp_v, 0.0)


def blur_matrix(offsets: np.ndarray, psf: float) -> np.ndarray:
    """The 1-D Gaussian blur (sd `psf` px, cut and normalised as OpenCV's GaussianBlur cuts
    it for float images: about 4 sd) on a row of pixels at integer `offsets`, as a symmetric
    matrix."""
    gap = offsets[:, None] - offsets[None, :]
    radius = (int(round(8.0 * psf + 1.0)) | 1) // 2
    kernel = np.exp(-0.5 * (np.arange(-radius, radius + 1) / psf) ** 2)
    return np.where(np.abs(gap) <= radius, np.exp(-0.5 * (gap / psf) ** 2), 0.0) / kernel.sum()


def _axes_frame(angle: np.ndarray) -> np.ndarray:
    """(N, 2, 2) rotations whose rows are the unit major and minor axes of ellipses at `angle`."""
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([np.column_stack([c, s]), np.column_stack([-s, c])], axis=1)


def fit_ellipses(grey: np.ndarray, start: np.ndarray, axes: np.ndarray, angle: np.ndarray,
                 contrast: np.ndarray, psf: float = 0.0, background: int = 1, bounded: bool = False
                 ) -> EllipseFits:
    """Fit ellipses of known semi-axes (N, 2) and angles (N,) to `grey` (H, W, grey levels),
    starting at centres `start` (N, 2) px with signed contrasts (N,: positive for bright
    ellipses, grey levels); `psf` the sd (px) of the Gaussian point-spread function the image
    was blurred by (0: none). Blur is linear, so the blurred coverage and its derivatives are
    the blurred ones of the sharp ellipse: the model stays exact. `background` is the degree
    of the floor's polynomial in the window (1 a plane, 2 quadratic); `bounded` keeps each
    centre within REACH of its start (see the module docstring)."""
    if background not in (1, 2):
        raise ValueError(f"fit_ellipses: background must be 1 (a plane) or 2 (quadratic), got {background!r}")
    start = np.asarray(start, float).reshape(-1, 2)
    n = len(start)
    if n == 0:
        return EllipseFits(np.zeros((0, 2)), np.zeros(0, bool), np.zeros(0), np.zeros(0), np.zeros((0, 2)))
    h, w = grey.shape
    axes = np.minimum(np.asarray(axes, float).reshape(-1, 2), HALF - MARGIN)
    angle = np.asarray(angle, float).reshape(-1)
    half = int(min(HALF, np.ceil(np.nanmax(axes[:, 0])) + MARGIN))
    offs = np.arange(-half, half + 1)
    blur = blur_matrix(offs.astype(float), psf) if psf > 0 else None
    ou, ov = np.meshgrid(offs, offs)
    ou, ov = ou.ravel()[None, :], ov.ravel()[None, :]
    base = np.round(start).astype(int)
    pu, pv = base[:, :1] + ou, base[:, 1:] + ov
    inside = (pu >= 0) & (pu < w) & (pv >= 0) & (pv < h)
    g = grey[np.clip(pv, 0, h - 1), np.clip(pu, 0, w - 1)].astype(np.float64)
    du0, dv0 = pu - start[:, :1], pv - start[:, 1:]  # offsets from the start (the plane's origin)
    from_start = np.hypot(du0, dv0)
    window = inside & (from_start <= axes[:, :1] + MARGIN) & (g > SATURATED[0]) & (g < SATURATED[1])
    cu, cv = start[:, 0].copy(), start[:, 1].copy()
    around = window & (from_start > axes[:, :1] + 1)
    around |= window & ~around.any(axis=1, keepdims=True)
    floor = _median(g, around, 0.0)
    terms = [np.ones_like(du0), du0, dv0]  # the floor's polynomial; the curved terms scaled to the window
    if background == 2:
        terms += [du0 * du0 / half, du0 * dv0 / half, dv0 * dv0 / half]
    nb = len(terms)  # params: the floor's coefficients, then the contrast
    params = np.column_stack([floor, np.zeros((n, nb - 1)), np.asarray(contrast, float)])
    frame = _axes_frame(angle)
    reach = REACH * axes
    robust = window.astype(float)
    scale = mad = np.full(n, 1.0)
    for it in range(ITERATIONS):
        du, dv = pu - cu[:, None], pv - cv[:, None]
        cov, d_u, d_v = coverage(du, dv, axes, angle)
        if blur is not None:  # rows are v, columns u: blur both
            cov, d_u, d_v = ((blur @ x.reshape(n, len(offs), len(offs)) @ blur).reshape(n, -1) for x in (cov, d_u, d_v))
        contrast_now = params[:, nb:]
        res = g - (sum(params[:, k:k + 1] * term for k, term in enumerate(terms)) + contrast_now * cov)
        if it > 0:  # robust weights from the residuals of the last fit
            mad = _median(np.abs(res), window, 1.0)
            scale = np.maximum(1.4826 * mad, np.maximum(SCALE_FLOOR * np.abs(contrast_now[:, 0]), 1.0))
            t = res / (TUKEY * scale[:, None])
            robust = np.where(window & (np.abs(t) < 1.0), (1.0 - t * t) ** 2, 0.0)
        jac = np.stack([*terms, cov, contrast_now * d_u, contrast_now * d_v], axis=-1)
        jw = np.swapaxes(jac * robust[..., None], 1, 2)
        normal = jw @ jac + 1e-6 * np.eye(nb + 3)
        rhs = (jw @ res[..., None])[..., 0]
        step = np.linalg.solve(normal, rhs[..., None])[..., 0]
        shift = step[:, nb + 1:]
        big = np.linalg.norm(shift, axis=1)
        shift *= np.minimum(1.0, 0.5 / np.maximum(big, 1e-12))[:, None]
        params = params + step[:, :nb + 1]
        cu, cv = cu + shift[:, 0], cv + shift[:, 1]
        if bounded:  # back onto the box of REACH around the start, along the ellipse's axes
            moved = np.clip(np.einsum("nai,ni->na", frame, np.column_stack([cu, cv]) - start), -reach, reach)
            kept = start + np.einsum("nai,na->ni", frame, moved)
            finite = np.all(np.isfinite(kept), axis=1)
            cu, cv = np.where(finite, kept[:, 0], cu), np.where(finite, kept[:, 1], cv)
    centre = np.column_stack([cu, cv])
    cc = scale[:, None, None] ** 2 * np.linalg.inv(normal)[:, nb + 1:, nb + 1:]
    se = np.sqrt(np.abs(np.einsum("nai,nij,naj->na", frame, cc, frame)))
    moved = np.einsum("nai,ni->na", frame, centre - start)
    sound = np.all(np.isfinite(centre), axis=1) & (np.sign(params[:, nb]) == np.sign(contrast))
    ok = sound & np.all(np.abs(moved) < (1.0 - 1e-6) * reach if bounded else np.abs(moved) <= reach, axis=1)
    keep = sound if bounded else ok  # bounded: a centre on the box's edge is the bounded optimum, kept, not refined
    centre[~keep] = start[~keep]
    used = window.sum(axis=1)
    outliers = 1.0 - robust.sum(axis=1) / np.maximum(used, 1)
    noise = 1.4826 * mad / np.maximum(np.abs(params[:, nb]), 1e-9)
    return EllipseFits(centre, ok, outliers, noise, se)
