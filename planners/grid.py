"""The occupancy grid every planner searches: rasterised from a floor plan's wall segments,
inflated by the robot radius so that the robot can be planned as a point, and queried for free
points and free straight segments (collision checks, smoothing)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planners.checks import positive
from planners.errors import PlanningError

# How far (in cells) a point on a cell border is nudged to each side: a segment that touches a
# cell, even at a corner, counts as crossing it.
_NUDGE = 1e-9 * np.array([[-1.0, -1.0], [-1.0, 1.0], [1.0, -1.0], [1.0, 1.0]])


def _touched_cells(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Every cell (row, col) the closed segment p-q touches; p, q in continuous cell units
    (row coordinate, column coordinate), so cell (r, c) is the square [r, r+1) x [c, c+1).

    The segment enters a new cell only where it crosses a grid line, so its end points and
    those crossings, each nudged to the four cells around it, give the exact supercover."""
    d = q - p
    points = [p[None], q[None]]
    for axis in (0, 1):
        if d[axis] == 0.0:
            continue
        lo, hi = sorted((p[axis], q[axis]))
        lines = np.arange(np.ceil(lo), np.floor(hi) + 1.0)
        crossings = p + ((lines - p[axis]) / d[axis])[:, None] * d
        crossings[:, axis] = lines
        points.append(crossings)
    nudged = np.concatenate(points)[:, None, :] + _NUDGE
    return np.floor(nudged.reshape(-1, 2)).astype(np.intp)


def _finite_points(points, what: str) -> np.ndarray:
    pts = np.asarray(points, dtype=float)
    if pts.shape[-1:] != (2,) or not np.all(np.isfinite(pts)):
        raise PlanningError(f"{what} must be finite (x, y) point(s), got {points!r}")
    return pts


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """occupied[row, col] is True where the robot's centre may not be; rows go along y, columns
    along x; cell (0, 0) has its lower-left corner at the world point `origin` and every cell is
    `resolution` metres square. Outside the grid counts as occupied."""

    occupied: np.ndarray
    resolution: float
    origin: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        occ = np.array(self.occupied, dtype=bool)
        if occ.ndim != 2 or occ.size == 0:
            raise PlanningError(f"occupied must be a non-empty 2-D array, got shape {occ.shape}")
        res = positive(self.resolution, "resolution", "metres")
        origin = _finite_points(self.origin, "origin")
        if origin.shape != (2,):
            raise PlanningError(f"origin must be one (x, y) point, got {self.origin!r}")
        occ.flags.writeable = False
        object.__setattr__(self, "occupied", occ)
        object.__setattr__(self, "resolution", res)
        object.__setattr__(self, "origin", (float(origin[0]), float(origin[1])))

    @classmethod
    def from_segments(cls, walls, bounds, resolution: float) -> OccupancyGrid:
        """The grid covering bounds = (x_min, y_min, x_max, y_max) with every cell that a wall
        segment touches occupied; walls is (M, 2, 2): M segments of two (x, y) end points."""
        segs = np.asarray(walls, dtype=float)
        if segs.size == 0:
            segs = segs.reshape(0, 2, 2)
        if segs.ndim != 3 or segs.shape[1:] != (2, 2) or not np.all(np.isfinite(segs)):
            raise PlanningError(f"walls must be a finite (M, 2, 2) array, got shape {segs.shape}")
        x0, y0, x1, y1 = (float(b) for b in bounds)
        if not (x1 > x0 and y1 > y0):
            raise PlanningError(f"bounds must be (x_min, y_min, x_max, y_max) with max > min, got {bounds}")
        resolution = positive(resolution, "resolution", "metres")
        shape = tuple(int(np.ceil(span / resolution - 1e-9)) for span in (y1 - y0, x1 - x0))
        grid = cls(np.zeros(shape, dtype=bool), resolution, (x0, y0))
        occ = np.zeros(shape, dtype=bool)
        for a, b in segs:
            cells = grid.cells_inside(_touched_cells(grid.continuous(a), grid.continuous(b)))
            occ[cells[:, 0], cells[:, 1]] = True
        return cls(occ, resolution, (x0, y0))

    @property
    def shape(self) -> tuple[int, int]:
        return self.occupied.shape

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the area the grid covers, in metres."""
        x0, y0 = self.origin
        rows, cols = self.shape
        return x0, x0 + cols * self.resolution, y0, y0 + rows * self.resolution

    def continuous(self, points) -> np.ndarray:
        """World (x, y) -> continuous cell coordinates (row, col); floor gives the cell."""
        pts = _finite_points(points, "point")
        return np.stack(
            [(pts[..., 1] - self.origin[1]) / self.resolution, (pts[..., 0] - self.origin[0]) / self.resolution],
            axis=-1,
        )

    def to_cell(self, points) -> np.ndarray:
        """World (x, y) point(s) (..., 2) -> the integer (row, col) of the cell holding each."""
        return np.floor(self.continuous(points)).astype(np.intp)

    def to_world(self, cells) -> np.ndarray:
        """Integer (row, col) cell(s) (..., 2) -> the world (x, y) of each cell's centre."""
        rc = np.asarray(cells, dtype=float) + 0.5
        return np.stack(
            [self.origin[0] + rc[..., 1] * self.resolution, self.origin[1] + rc[..., 0] * self.resolution],
            axis=-1,
        )

    def contains(self, cells) -> np.ndarray:
        """Whether each (row, col) lies on the grid."""
        rc = np.asarray(cells)
        return (rc[..., 0] >= 0) & (rc[..., 0] < self.shape[0]) & (rc[..., 1] >= 0) & (rc[..., 1] < self.shape[1])

    def cells_inside(self, cells) -> np.ndarray:
        """The rows of an (N, 2) array of cells that lie on the grid."""
        rc = np.asarray(cells).reshape(-1, 2)
        return rc[self.contains(rc)]

    def cells_free(self, cells) -> np.ndarray:
        """Whether each (row, col) is on the grid and unoccupied."""
        rc = np.asarray(cells)
        inside = self.contains(rc)
        free = np.zeros(rc.shape[:-1], dtype=bool)
        free[inside] = ~self.occupied[rc[inside][:, 0], rc[inside][:, 1]]
        return free

    def is_free(self, points) -> np.ndarray | bool:
        """Whether each world point (..., 2) lies in a free cell of the grid."""
        free = self.cells_free(self.to_cell(points))
        return bool(free) if free.ndim == 0 else free

    def segment_free(self, a, b) -> bool:
        """Whether the straight segment a-b (world points) touches free cells only (a diagonal
        step between two cells that share a corner needs both other cells at that corner free)."""
        cells = _touched_cells(self.continuous(a), self.continuous(b))
        return bool(np.all(self.cells_free(cells)))

    def require_free(self, point, what: str) -> tuple[int, int]:
        """The cell of a world point that must be free, or a PlanningError naming `what`."""
        xy = _finite_points(point, what)
        if xy.shape != (2,):
            raise PlanningError(f"{what} must be one (x, y) point, got shape {xy.shape}")
        r, c = (int(v) for v in self.to_cell(xy))
        where = f"{what} ({xy[0]:.3f}, {xy[1]:.3f})"
        if not self.contains((r, c)):
            x0, x1, y0, y1 = self.extent
            raise PlanningError(
                f"{where} is outside the grid (x in [{x0:g}, {x1:g}), y in [{y0:g}, {y1:g}))"
            )
        if self.occupied[r, c]:
            raise PlanningError(f"{where} is inside an obstacle (cell {r}, {c})")
        return r, c

    def inflate(self, radius: float) -> OccupancyGrid:
        """The grid with every cell whose centre lies within `radius` metres of an occupied
        cell's centre occupied too (a dilation by the exact Euclidean disc)."""
        if not (np.isfinite(radius) and radius >= 0.0):
            raise PlanningError(f"inflation radius must be a non-negative number of metres, got {radius}")
        cells = radius / self.resolution * (1.0 + 1e-12)
        reach = int(np.floor(cells))
        di, dj = np.mgrid[-reach : reach + 1, -reach : reach + 1]
        inside = di**2 + dj**2 <= cells**2
        src = self.occupied
        out = src.copy()
        rows, cols = self.shape
        for i, j in zip(di[inside], dj[inside]):
            out[max(i, 0) : rows + min(i, 0), max(j, 0) : cols + min(j, 0)] |= src[
                max(-i, 0) : rows + min(-i, 0), max(-j, 0) : cols + min(-j, 0)
            ]
        return OccupancyGrid(out, self.resolution, self.origin)
