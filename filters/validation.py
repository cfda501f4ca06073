"""Input checks shared by the image functions of `filters`.

One agreed image type runs through the package: a numpy array H x W x 3 in RGB order, either
uint8 (0..255) or float32/float64 in [0, 1]. Every function returns the dtype family it was
given, so these helpers check an image once, hand the maths a float32 copy in [0, 1] and turn
the result back into the caller's dtype.
"""

from __future__ import annotations

import numpy as np

FLOAT_DTYPES = (np.float32, np.float64)


def check_rgb(image: object, name: str = "image") -> np.ndarray:
    """`image` itself if it is a non-empty H x W x 3 uint8 or float image (floats finite and in
    [0, 1]); a ValueError that names `name` and what is wrong otherwise."""
    if not isinstance(image, np.ndarray):
        raise ValueError(f"{name} must be a numpy array, got {type(image).__name__}")
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"{name} must have shape H x W x 3 (RGB), got shape {image.shape}")
    if image.shape[0] == 0 or image.shape[1] == 0:
        raise ValueError(f"{name} is empty: shape {image.shape}")
    if image.dtype == np.uint8:
        return image
    if image.dtype not in FLOAT_DTYPES:
        raise ValueError(f"{name} must be uint8 or float32/float64 in [0, 1], got dtype {image.dtype}")
    if not np.all(np.isfinite(image)):
        raise ValueError(f"{name} has NaN or infinite values")
    low, high = float(image.min()), float(image.max())
    if low < 0.0 or high > 1.0:
        raise ValueError(f"{name} is float, so its values must lie in [0, 1]; got [{low:g}, {high:g}]")
    return image


def check_signal(image: np.ndarray, name: str = "image") -> np.ndarray:
    """`image` (already `check_rgb`-ed) unless it carries no colour to work on: all black or all
    saturated, where no chromaticity exists and a filter could only guess."""
    top = 255 if image.dtype == np.uint8 else 1.0
    if not image.any():
        raise ValueError(f"{name} is all black: there is no light to filter")
    if np.all(image == top):
        raise ValueError(f"{name} is all saturated ({top}): there is no colour left to filter")
    return image


def _check_plane(plane: object, shape: tuple[int, ...], name: str) -> np.ndarray:
    """`plane` if it is an H x W numpy array matching the image `shape`."""
    if not isinstance(plane, np.ndarray):
        raise ValueError(f"{name} must be a numpy array, got {type(plane).__name__}")
    if plane.shape != tuple(shape[:2]):
        raise ValueError(f"{name} must have shape {tuple(shape[:2])} (the image's H x W), got {plane.shape}")
    return plane


def check_mask(mask: object, shape: tuple[int, ...], name: str = "mask") -> np.ndarray:
    """`mask` if it is an H x W array matching the image `shape`, either bool or float with
    finite values in [0, 1] (a soft mask); a ValueError otherwise."""
    mask = _check_plane(mask, shape, name)
    if mask.dtype == np.bool_:
        return mask
    if mask.dtype not in FLOAT_DTYPES:
        raise ValueError(f"{name} must be bool or float in [0, 1], got dtype {mask.dtype}")
    if not np.all(np.isfinite(mask)) or mask.min() < 0.0 or mask.max() > 1.0:
        raise ValueError(f"{name} is float, so its values must be finite and lie in [0, 1]")
    return mask


def check_roi(roi: object, shape: tuple[int, ...], name: str = "roi") -> np.ndarray:
    """`roi` if it is a bool H x W array matching the image `shape` (a region of interest);
    a ValueError otherwise."""
    roi = _check_plane(roi, shape, name)
    if roi.dtype != np.bool_:
        raise ValueError(f"{name} must be a bool array, got dtype {roi.dtype}")
    return roi


def check_patch(patch: object) -> int:
    """`patch` if it is a positive odd integer (a square window centred on its pixel)."""
    if isinstance(patch, bool) or not isinstance(patch, (int, np.integer)) or patch < 1 or patch % 2 == 0:
        raise ValueError(f"patch must be a positive odd integer, got {patch!r}")
    return int(patch)


def to_float(image: np.ndarray) -> np.ndarray:
    """A float32 copy of a checked image, in [0, 1]."""
    if image.dtype == np.uint8:
        return image.astype(np.float32) * np.float32(1.0 / 255.0)
    return image.astype(np.float32)


def like(result: np.ndarray, original: np.ndarray) -> np.ndarray:
    """`result` (float in [0, 1]) in the dtype family of `original`: rounded uint8 for uint8,
    the same float dtype for floats."""
    if original.dtype == np.uint8:
        return np.rint(np.clip(result, 0.0, 1.0) * 255.0).astype(np.uint8)
    return np.clip(result, 0.0, 1.0).astype(original.dtype)
