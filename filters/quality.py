"""Image quality against a reference: PSNR and SSIM (Wang, Bovik, Sheikh and Simoncelli 2004).

Both take two images of the same shape and dtype family (uint8: peak 255; float in [0, 1]:
peak 1), H x W x 3 RGB. SSIM is computed on each channel with the standard 11 x 11 Gaussian
window (sigma 1.5), K1 = 0.01, K2 = 0.03, population (not sample) statistics and mirrored
borders, then averaged over the three channels and over the pixels at least 5 from the border:
the same convention as `skimage.metrics.structural_similarity(..., gaussian_weights=True,
sigma=1.5, use_sample_covariance=False, channel_axis=-1)`.
"""

from __future__ import annotations

import cv2
import numpy as np

from filters.validation import check_rgb

_SIGMA = 1.5
_RADIUS = 5  # int(3.5 * sigma + 0.5): the window is 11 x 11
_K1, _K2 = 0.01, 0.03


def _pair(image: np.ndarray, reference: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Both images as float64, and their peak value; ValueError unless they match."""
    image, reference = check_rgb(image, "image"), check_rgb(reference, "reference")
    if image.shape != reference.shape:
        raise ValueError(f"image and reference differ in shape: {image.shape} vs {reference.shape}")
    if (image.dtype == np.uint8) != (reference.dtype == np.uint8):
        raise ValueError(f"image and reference differ in dtype family: {image.dtype} vs {reference.dtype}")
    peak = 255.0 if image.dtype == np.uint8 else 1.0
    return image.astype(np.float64), reference.astype(np.float64), peak


def psnr(image: np.ndarray, reference: np.ndarray) -> float:
    """Peak signal-to-noise ratio in dB, 10 log10(peak^2 / MSE) over all pixels and channels;
    infinite for identical images."""
    image, reference, peak = _pair(image, reference)
    mse = float(np.mean((image - reference) ** 2))
    return float("inf") if mse == 0.0 else 10.0 * np.log10(peak**2 / mse)


def _window_mean(values: np.ndarray) -> np.ndarray:
    size = 2 * _RADIUS + 1
    return cv2.GaussianBlur(values, (size, size), _SIGMA, borderType=cv2.BORDER_REFLECT)


def ssim(image: np.ndarray, reference: np.ndarray) -> float:
    """Mean structural similarity over the RGB channels (see the module docstring)."""
    x, y, peak = _pair(image, reference)
    c1, c2 = (_K1 * peak) ** 2, (_K2 * peak) ** 2
    mx, my = _window_mean(x), _window_mean(y)
    vx = _window_mean(x * x) - mx * mx
    vy = _window_mean(y * y) - my * my
    cxy = _window_mean(x * y) - mx * my
    index = ((2 * mx * my + c1) * (2 * cxy + c2)) / ((mx * mx + my * my + c1) * (vx + vy + c2))
    inner = index[_RADIUS:-_RADIUS, _RADIUS:-_RADIUS] if min(x.shape[:2]) > 2 * _RADIUS else index
    return float(inner.mean())
