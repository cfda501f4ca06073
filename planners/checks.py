"""The argument checks every planner module shares, each raising a `PlanningError` that names
the argument."""

from __future__ import annotations

import math

import numpy as np

from planners.errors import PlanningError


def positive(value, what: str, unit: str = "") -> float:
    """`value` as a float if it is finite and > 0."""
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise PlanningError(f"{what} must be a positive finite number{' of ' + unit if unit else ''}, got {value!r}")
    return v


def polyline(points) -> np.ndarray:
    """`points` as a finite (K >= 1, 2) float array: a path."""
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) == 0 or not np.all(np.isfinite(pts)):
        raise PlanningError(f"a path must be a finite (K >= 1, 2) array of points, got shape {pts.shape}")
    return pts
