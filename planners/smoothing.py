"""Path smoothing: grid paths zig-zag along cell centres; shortcutting by line of sight keeps
only the corners a robot must turn at, and resampling gives a follower evenly spaced points.
Both keep a collision-free path collision-free."""

from __future__ import annotations

import numpy as np

from planners.checks import polyline, positive
from planners.errors import PlanningError
from planners.grid import OccupancyGrid


def path_length(points) -> float:
    """The length of a polyline (K, 2) in metres."""
    return float(np.sum(np.hypot(*np.diff(polyline(points), axis=0).T)))


def shortcut(grid: OccupancyGrid, points) -> np.ndarray:
    """The path with runs of points replaced by straight segments that stay free
    (`grid.segment_free`). From each kept point the next one is found by galloping along the
    path (1, 2, 4, ... points ahead) to the first blocked view, then bisecting back to a point
    in view whose successor is not: O(log K) checks per kept point, every accepted segment
    checked. Ends are kept; the segment leaving each kept point must be free (an A* path's all
    are)."""
    pts = polyline(points)
    last = len(pts) - 1
    kept = [0]
    while kept[-1] < last:
        a = kept[-1]
        if not grid.segment_free(pts[a], pts[a + 1]):
            raise PlanningError(
                f"path segment {a} -> {a + 1} ({pts[a][0]:.3f}, {pts[a][1]:.3f}) -> "
                f"({pts[a + 1][0]:.3f}, {pts[a + 1][1]:.3f}) crosses an occupied cell"
            )
        seen, probe = a + 1, min(a + 2, last)
        while seen < last and grid.segment_free(pts[a], pts[probe]):
            seen, probe = probe, min(2 * probe - a, last)
        blocked = probe if seen < last else last + 1
        while blocked - seen > 1:
            mid = (seen + blocked) // 2
            if grid.segment_free(pts[a], pts[mid]):
                seen = mid
            else:
                blocked = mid
        kept.append(seen)
    return pts[kept]


def resample(points, spacing: float) -> np.ndarray:
    """The same polyline with each segment cut into equal pieces no longer than `spacing`
    metres; every vertex is kept, so the shape (hence freedom from collision) is unchanged."""
    pts = polyline(points)
    spacing = positive(spacing, "spacing", "metres")
    seg = np.diff(pts, axis=0)
    pieces = np.maximum(1, np.ceil(np.hypot(*seg.T) / spacing - 1e-9)).astype(int)
    start = np.repeat(np.arange(len(seg)), pieces)
    frac = np.concatenate([np.arange(k) / k for k in pieces]) if len(seg) else np.zeros(0)
    inner = pts[start] + frac[:, None] * seg[start]
    return np.concatenate([inner, pts[-1:]])


def smooth(grid: OccupancyGrid, points, spacing: float | None = None) -> np.ndarray:
    """`shortcut`, then `resample` to `spacing` when one is given."""
    short = shortcut(grid, points)
    return short if spacing is None else resample(short, spacing)
