"""A simulated office building like the DLR Institute's, where the paper's experiment runs.

60 m x 45 m: a corridor ring along the outer walls, a central corridor that splits it into two
halves (so three large loops exist: the ring, the west half, the east half), rooms with doors
onto the corridors, and two doors to a short path outside along the south facade. Some 500 or
more black and white floor circles (radius 0.10 m) lie irregularly along the corridors and the
outside path; ceiling lamps hang over the corridor centre lines; the sun falls through the
outside doors.

Everything is built from axis-aligned free rectangles on a 0.1 m lattice, so the floor plan,
its walls and its occupancy grid agree exactly. Seeds only move the circles; the plan is fixed.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from planners import OccupancyGrid

RESOLUTION = 0.1  # m per cell of the floor-plan lattice
BOUNDS = (-2.0, -9.0, 62.0, 47.0)  # xmin, ymin, xmax, ymax of the simulated world (m)
CORRIDOR = 2.4  # corridor width (m)
CIRCLE_RADIUS = 0.10  # m, like the DLR building's circles
DATASET_NAME = "dlr-sim"  # the name of its data sets (bench.frontend.scenario), like the DLR building's
DEFAULT_LIGHT = 1.0  # its lamps' default: "strong office lighting", the renderer's documented level 1
LAMP_SPACING = 4.0  # m between ceiling lamps along a corridor
CEILING = 3.0  # m


@dataclass(frozen=True)
class Rect:
    """An axis-aligned free region [x0, x1] x [y0, y1] (m)."""

    x0: float
    y0: float
    x1: float
    y1: float
    kind: str  # "corridor", "room", "door", "outside"

    def contains(self, xy: np.ndarray, margin: float = 0.0) -> np.ndarray:
        xy = np.atleast_2d(xy)
        return (
            (xy[:, 0] >= self.x0 + margin)
            & (xy[:, 0] <= self.x1 - margin)
            & (xy[:, 1] >= self.y0 + margin)
            & (xy[:, 1] <= self.y1 - margin)
        )

    @property
    def area(self) -> float:
        return (self.x1 - self.x0) * (self.y1 - self.y0)


def _corridor_x(x0: float, x1: float, yc: float) -> Rect:
    h = CORRIDOR / 2
    return Rect(x0 - h, yc - h, x1 + h, yc + h, "corridor")


def _corridor_y(xc: float, y0: float, y1: float) -> Rect:
    h = CORRIDOR / 2
    return Rect(xc - h, y0 - h, xc + h, y1 + h, "corridor")


# Corridor centre lines: the ring, the central north-south corridor and a west cross corridor.
RING = (1.6, 1.6, 58.4, 43.4)  # x0, y0, x1, y1 of the ring's centre line
CENTRE_X = 30.0
WEST_CROSS_Y = 22.5
OUTSIDE_Y = -4.0  # centre line of the path outside along the south facade
DOORS_OUT = (36.0, 46.0)  # x of the two doors to the outside


def _plan() -> tuple[Rect, ...]:
    x0, y0, x1, y1 = RING
    rects = [
        _corridor_x(x0, x1, y0),
        _corridor_x(x0, x1, y1),
        _corridor_y(x0, y0, y1),
        _corridor_y(x1, y0, y1),
        _corridor_y(CENTRE_X, y0, y1),
        _corridor_x(x0, CENTRE_X, WEST_CROSS_Y),
    ]
    # the path outside and the two doors through the south wall
    rects.append(Rect(DOORS_OUT[0] - 2.0, OUTSIDE_Y - 1.5, DOORS_OUT[1] + 2.0, OUTSIDE_Y + 1.5, "outside"))
    for xd in DOORS_OUT:
        rects.append(Rect(xd - 0.8, OUTSIDE_Y, xd + 0.8, y0, "door"))
    # rooms between the ring and the inner corridors, each with a door onto a corridor
    h = CORRIDOR / 2
    inner_south, inner_north = y0 + h + 0.2, y1 - h - 0.2
    for xa in np.arange(x0 + h + 0.2, x1 - h - 6.0, 6.6):
        xa = float(xa)
        xb = xa + 6.2
        if xa < CENTRE_X + h + 0.2 and xb > CENTRE_X - h - 0.2:
            continue  # the central corridor runs here
        for ya, yb, door_y in (
            (inner_south, inner_south + 6.0, (y0 + h, inner_south)),
            (inner_north - 6.0, inner_north, (inner_north, y1 - h)),
        ):
            rects.append(Rect(xa, ya, xb, yb, "room"))
            xm = (xa + xb) / 2
            rects.append(Rect(xm - 0.5, door_y[0], xm + 0.5, door_y[1], "door"))
    return tuple(rects)


@dataclass(frozen=True)
class Building:
    """The floor plan, its walls, the circles on the floor, the lamps and the sunlit patches.

    free: boolean lattice (rows = y, cols = x) of free floor at RESOLUTION, origin BOUNDS[:2];
    walls: (M, 2, 2) segments between free and solid cells; landmarks: (N, 2) circle centres
    with polarity (N,) (True = white) and ids (N,); lamps: (K, 2); sun: (S, 3) discs (x, y, r).
    """

    rects: tuple[Rect, ...]
    free: np.ndarray
    walls: np.ndarray
    landmarks: np.ndarray
    polarity: np.ndarray
    ids: np.ndarray
    lamps: np.ndarray
    sun: np.ndarray
    resolution: float = RESOLUTION
    origin: tuple[float, float] = (BOUNDS[0], BOUNDS[1])

    @property
    def landmark_map(self) -> dict[int, np.ndarray]:
        return {int(i): p for i, p in zip(self.ids, self.landmarks)}

    @cached_property
    def grid(self) -> OccupancyGrid:
        """The floor plan as an (un-inflated) occupancy grid: walls and everything off the floor."""
        return OccupancyGrid(~self.free, self.resolution, self.origin)


def _rasterise(rects: tuple[Rect, ...]) -> np.ndarray:
    xmin, ymin, xmax, ymax = BOUNDS
    cols = int(round((xmax - xmin) / RESOLUTION))
    rows = int(round((ymax - ymin) / RESOLUTION))
    free = np.zeros((rows, cols), bool)
    for r in rects:
        c0 = int(round((r.x0 - xmin) / RESOLUTION))
        c1 = int(round((r.x1 - xmin) / RESOLUTION))
        r0 = int(round((r.y0 - ymin) / RESOLUTION))
        r1 = int(round((r.y1 - ymin) / RESOLUTION))
        free[r0:r1, c0:c1] = True
    return free


def _runs(mask: np.ndarray) -> list[tuple[int, int, int]]:
    """(line, start, stop) of every run of True along the rows of mask."""
    out = []
    padded = np.pad(mask, ((0, 0), (1, 1)))
    d = np.diff(padded.astype(np.int8), axis=1)
    for line in range(mask.shape[0]):
        starts = np.flatnonzero(d[line] == 1)
        stops = np.flatnonzero(d[line] == -1)
        out.extend((line, int(a), int(b)) for a, b in zip(starts, stops))
    return out


def wall_segments(free: np.ndarray, origin=(BOUNDS[0], BOUNDS[1]), res: float = RESOLUTION) -> np.ndarray:
    """The boundary between free and solid cells as merged straight segments (M, 2, 2)."""
    ox, oy = origin
    segs = []
    # horizontal edges: between row r-1 and row r
    padded = np.pad(free, ((1, 1), (0, 0)))
    hedge = padded[1:] != padded[:-1]  # (rows + 1, cols)
    for r, a, b in _runs(hedge):
        y = oy + r * res
        segs.append(((ox + a * res, y), (ox + b * res, y)))
    padded = np.pad(free, ((0, 0), (1, 1)))
    vedge = (padded[:, 1:] != padded[:, :-1]).T  # (cols + 1, rows)
    for c, a, b in _runs(vedge):
        x = ox + c * res
        segs.append(((x, oy + a * res), (x, oy + b * res)))
    return np.array(segs, dtype=float).reshape(-1, 2, 2)


def _scatter_circles(rects, rng: np.random.Generator, count: int, spacing: float) -> np.ndarray:
    """`count` circle centres spread irregularly over corridors and the outside path, no two
    closer than `spacing`, none within 0.35 m of a wall (dart throwing, area-weighted)."""
    pool = [r for r in rects if r.kind in ("corridor", "outside")]
    areas = np.array([r.area for r in pool])
    points: list[np.ndarray] = []
    cell = spacing
    grid: dict[tuple[int, int], list[int]] = {}
    tries = 0
    margin = 0.35
    while len(points) < count and tries < 200 * count:
        tries += 1
        r = pool[rng.choice(len(pool), p=areas / areas.sum())]
        p = np.array([rng.uniform(r.x0 + margin, r.x1 - margin), rng.uniform(r.y0 + margin, r.y1 - margin)])
        key = (int(p[0] // cell), int(p[1] // cell))
        near = [
            points[j]
            for dx in (-1, 0, 1)
            for dy in (-1, 0, 1)
            for j in grid.get((key[0] + dx, key[1] + dy), ())
        ]
        if near and np.min(np.linalg.norm(np.array(near) - p, axis=1)) < spacing:
            continue
        grid.setdefault(key, []).append(len(points))
        points.append(p)
    return np.array(points)


def _lamps(rects) -> np.ndarray:
    lamps = []
    for r in rects:
        if r.kind != "corridor":
            continue
        w, h = r.x1 - r.x0, r.y1 - r.y0
        if w >= h:
            xs = np.arange(r.x0 + 2.0, r.x1 - 1.0, LAMP_SPACING)
            lamps += [(x, (r.y0 + r.y1) / 2) for x in xs]
        else:
            ys = np.arange(r.y0 + 2.0, r.y1 - 1.0, LAMP_SPACING)
            lamps += [((r.x0 + r.x1) / 2, y) for y in ys]
    return np.array(lamps, dtype=float)


def build(seed: int = 0, circles: int = 520, spacing: float = 0.7) -> Building:
    """The building, with its circles placed by a seeded generator."""
    rects = _plan()
    free = _rasterise(rects)
    walls = wall_segments(free)
    rng = np.random.default_rng(seed)
    pts = _scatter_circles(rects, rng, circles, spacing)
    if len(pts) < circles:
        raise ValueError(f"only {len(pts)} of {circles} circles fit at spacing {spacing} m")
    polarity = rng.random(len(pts)) < 0.5
    # sunlit patches: the floor just inside each outside door, and the outside path itself
    sun = np.array([(xd, RING[1] - 0.4, 1.6) for xd in DOORS_OUT] + [(xd, OUTSIDE_Y, 2.5) for xd in DOORS_OUT])
    return Building(
        rects=rects,
        free=free,
        walls=walls,
        landmarks=pts,
        polarity=polarity,
        ids=np.arange(1, len(pts) + 1),
        lamps=_lamps(rects),
        sun=sun,
    )


def route_waypoints() -> np.ndarray:
    """Corridor corners visited in order, from the foot of the central corridor: the ring, the
    west half, the east half, then out of one door, along the facade and back in through the
    other (about 505 m, like the DLR route)."""
    x0, y0, x1, y1 = RING
    xc = CENTRE_X
    da, db = DOORS_OUT
    ring = [(xc, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0), (xc, y0)]
    west = [(xc, y1), (x0, y1), (x0, y0), (xc, y0)]
    east = [(x1, y0), (x1, y1), (xc, y1), (xc, y0)]
    outside = [(da, y0), (da, OUTSIDE_Y), (db, OUTSIDE_Y), (db, y0)]
    return np.array(ring + west + east + outside, dtype=float)
