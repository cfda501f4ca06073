"""Arrays checked at a boundary: the shape and finiteness a message promises, read-only after."""

from __future__ import annotations

import numpy as np


def checked_array(value, shape: tuple[int | None, ...], what: str, dtype=float) -> np.ndarray:
    """value as a read-only array of the given shape (None: any length), or a ValueError
    naming `what`."""
    arr = np.array(value, dtype=dtype)
    if arr.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, arr.shape)):
        want = "x".join("N" if s is None else str(s) for s in shape)
        raise ValueError(f"{what} must have shape ({want}), got {arr.shape}")
    if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be finite")
    arr.flags.writeable = False
    return arr
