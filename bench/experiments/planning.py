"""Measure the paper's planning claim: A* expands fewer nodes than breadth- and depth-first
search. Every search runs on the same start/goal pairs of the simulated building, of an
office-like floor plan and of random grids, and A* plans the building's route.

`run_planning` returns a `PlanningResult` (`Expansions` per kind of grid, `Route`);
`bench.reports.planning` writes it as results/planning.md (`vslam-bench planning`).
`measure_expansions` accepts any grid. The office is synthetic (rooms along corridors, doors in
the corridor walls, a corridor ring for loops), seeded, 60 m x 45 m.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from bench.sim.building import build, route_waypoints
from bench.sim.route import occupancy
from planners import SEARCHES, OccupancyGrid, PlanningError, astar, follow, path_length, plan_through, smooth

DOOR = 1.2  # m
ROBOT_RADIUS = 0.3  # m


def _room_row(lo: float, hi: float, back: float, front: float, rng: np.random.Generator, width) -> list:
    """Rooms side by side along [lo, hi], between a back wall and a front (corridor) wall, each
    with one door in the front wall: segments in (along, across) coordinates."""
    edges = [lo]
    while hi - edges[-1] > width[1]:
        edges.append(edges[-1] + rng.uniform(*width))
    if hi - edges[-1] < width[0] and len(edges) > 1:
        edges.pop()
    edges.append(hi)
    segs = [((lo, back), (hi, back))] + [((e, back), (e, front)) for e in edges]
    for e0, e1 in zip(edges[:-1], edges[1:]):
        margin = min(0.5, (e1 - e0 - DOOR) / 2.0)
        door = rng.uniform(e0 + margin + DOOR / 2.0, e1 - margin - DOOR / 2.0)
        segs += [((e0, front), (door - DOOR / 2.0, front)), ((door + DOOR / 2.0, front), (e1, front))]
    return segs


def office_walls(seed: int, size: tuple[float, float] = (60.0, 45.0)) -> np.ndarray:
    """The wall segments (M, 2, 2) of an office: two long corridors joined by two short ones
    (a ring to drive loops on), rooms on every side of them, 1.2 m doors; the layout scales
    with size, the room widths (4 m to 8 m at full size) come from the seed."""
    rng = np.random.default_rng(seed)
    w, h = size
    fx, fy = w / 60.0, h / 45.0
    width = (4.0 * fx, 8.0 * fx)
    rows = [  # (along from, along to, back, front, vertical)
        (0.0, w, 0.0, 12.0 * fy, False),
        (0.0, w, h, 33.0 * fy, False),
        (12.5 * fx, 47.5 * fx, 22.5 * fy, 14.5 * fy, False),
        (12.5 * fx, 47.5 * fx, 22.5 * fy, 30.5 * fy, False),
        (14.5 * fy, 30.5 * fy, 0.0, 10.0 * fx, True),
        (14.5 * fy, 30.5 * fy, w, 50.0 * fx, True),
    ]
    segs = [((0.0, 0.0), (w, 0.0)), ((w, 0.0), (w, h)), ((w, h), (0.0, h)), ((0.0, h), (0.0, 0.0))]
    for lo, hi, back, front, vertical in rows:
        row = np.array(_room_row(lo, hi, back, front, rng, width))
        segs += (row if not vertical else row[..., ::-1]).tolist()
    return np.array(segs)


def office_grid(
    seed: int = 0, resolution: float = 0.1, size: tuple[float, float] = (60.0, 45.0), radius: float = ROBOT_RADIUS
) -> OccupancyGrid:
    """The office's occupancy grid, inflated by the robot radius."""
    walls = office_walls(seed, size)
    return OccupancyGrid.from_segments(walls, (0.0, 0.0, *size), resolution).inflate(radius)


def random_grid(rng: np.random.Generator, shape: tuple[int, int], density: float, resolution: float) -> OccupancyGrid:
    """Cells occupied independently with probability density."""
    return OccupancyGrid(rng.random(shape) < density, resolution)


@dataclass(frozen=True)
class SearchRow:
    """One search over the pairs: medians, and the per-pair ratios' medians."""

    name: str
    expansions: float  # median
    expansions_vs_astar: float  # median of expansions / A*'s, per pair
    astar_fewer: int | None  # pairs where A* expands fewer (None for A* itself)
    pairs: int
    cost: float  # median, m
    cost_vs_optimum: float  # median of cost / Dijkstra's, per pair
    cpu_seconds: float  # median


@dataclass(frozen=True)
class Expansions:
    """Every search on the same start/goal pairs of one or more grids."""

    shapes: tuple[tuple[int, int], ...]  # one per grid
    resolutions: tuple[float, ...]  # one per grid, m
    occupied: float  # mean occupied share of the grids
    pairs: int  # measured, over all grids
    seed: int
    redrawn: int  # unreachable draws redrawn
    rows: tuple[SearchRow, ...]  # in the order of planners.SEARCHES


@dataclass(frozen=True)
class Timing:
    """Median CPU and wall-clock seconds of `repeats` calls."""

    cpu: float
    wall: float
    repeats: int


@dataclass(frozen=True)
class Route:
    """A* corner to corner, the A* route through the waypoints, smoothed and driven by pure pursuit."""

    far_start: tuple[float, float]
    far_goal: tuple[float, float]
    far_cost: float
    far_expansions: int
    far_time: Timing
    waypoints: int
    route_cost: float
    route_expansions: int
    route_time: Timing
    smoothed_length: float
    smooth_time: Timing
    reached: bool
    goal_error: float
    driven: float
    cross_track_max: float
    cross_track_median: float
    collisions: int  # driven poses in inflated cells


@dataclass(frozen=True)
class PlanningResult:
    pairs: int  # per grid
    random_grids: int
    seed: int
    building: Expansions
    office: Expansions
    random: Expansions
    route: Route


def _measure(search, grid: OccupancyGrid, start, goal) -> tuple[int, float, float]:
    """(expansions, cost, CPU seconds) of one search."""
    t0 = time.process_time()
    result = search(grid, start, goal)
    return result.expansions, result.cost, time.process_time() - t0


def measure_expansions(grids: OccupancyGrid | Sequence[OccupancyGrid], pairs: int = 20, seed: int = 0) -> Expansions:
    """Every search on `pairs` start/goal pairs per grid, drawn uniformly from the free cells
    (seeded; unreachable draws are redrawn and counted): the median expansions, cost and CPU time
    of each search and its ratios to A* and to the optimum."""
    grids = [grids] if isinstance(grids, OccupancyGrid) else list(grids)
    rng = np.random.default_rng(seed)
    runs: dict[str, list[tuple[int, float, float]]] = {name: [] for name in SEARCHES}
    redrawn = 0
    for grid in grids:
        free = grid.to_world(np.argwhere(~grid.occupied))
        done = 0
        while done < pairs and redrawn < 50 * pairs * len(grids):
            start, goal = free[rng.choice(len(free), 2)]
            try:  # A* comes first and finds out cheaply whether the goal is reachable
                measured = {name: _measure(search, grid, start, goal) for name, search in SEARCHES.items()}
            except PlanningError:
                redrawn += 1
                continue
            for name, row in measured.items():
                runs[name].append(row)
            done += 1
    data = {name: np.array(rows).reshape(-1, 3) for name, rows in runs.items()}
    astar_exp, best = data["astar"][:, 0], data["dijkstra"][:, 1]
    rows = tuple(
        SearchRow(
            name=name,
            expansions=float(np.median(d[:, 0])),
            expansions_vs_astar=float(np.median(d[:, 0] / astar_exp)),
            astar_fewer=None if name == "astar" else int(np.sum(astar_exp < d[:, 0])),
            pairs=len(d),
            cost=float(np.median(d[:, 1])),
            cost_vs_optimum=float(np.median(d[:, 1] / best)),
            cpu_seconds=float(np.median(d[:, 2])),
        )
        for name, d in data.items()
    )
    return Expansions(
        shapes=tuple((int(g.shape[0]), int(g.shape[1])) for g in grids),
        resolutions=tuple(float(g.resolution) for g in grids),
        occupied=float(np.mean([g.occupied.mean() for g in grids])),
        pairs=len(best), seed=seed, redrawn=redrawn, rows=rows,
    )


def _timed(run, repeats: int) -> Timing:
    """Median CPU and wall-clock seconds of `repeats` calls."""
    times = []
    for _ in range(repeats):
        cpu, wall = time.process_time(), time.perf_counter()
        run()
        times.append((time.process_time() - cpu, time.perf_counter() - wall))
    cpu, wall = np.median(times, axis=0)
    return Timing(float(cpu), float(wall), repeats)


def measure_route(grid: OccupancyGrid, waypoints: np.ndarray, repeats: int = 5) -> Route:
    """The A* route through waypoints, smoothed and driven by pure pursuit: lengths and the
    median planning times; and A* from one corner of the free cells to the other."""
    route = plan_through(grid, waypoints)
    smoothed = smooth(grid, route.points, spacing=0.25)
    run = follow(smoothed, (*smoothed[0], 0.0), dt=0.1, lookahead=0.6, speed=0.93)
    free = np.argwhere(~grid.occupied)
    corners = free[[np.argmin(free.sum(axis=1)), np.argmax(free.sum(axis=1))]]
    far = astar(grid, *grid.to_world(corners))
    return Route(
        far_start=(float(far.points[0][0]), float(far.points[0][1])),
        far_goal=(float(far.points[-1][0]), float(far.points[-1][1])),
        far_cost=float(far.cost),
        far_expansions=int(far.expansions),
        far_time=_timed(lambda: astar(grid, far.points[0], far.points[-1]), repeats),
        waypoints=len(waypoints),
        route_cost=float(route.cost),
        route_expansions=int(route.expansions),
        route_time=_timed(lambda: plan_through(grid, waypoints), repeats),
        smoothed_length=float(path_length(smoothed)),
        smooth_time=_timed(lambda: smooth(grid, route.points, spacing=0.25), repeats),
        reached=bool(run.reached),
        goal_error=float(run.goal_error),
        driven=float(run.length),
        cross_track_max=float(run.cross_track.max()),
        cross_track_median=float(np.median(run.cross_track)),
        collisions=int(np.sum(~grid.is_free(run.poses[:, :2]))),
    )


def run_planning(pairs: int = 20, random_grids: int = 10, seed: int = 0) -> PlanningResult:
    """Every search on the simulated building, the seeded office and `random_grids` random
    100 x 100 grids (30 % occupied), `pairs` pairs per grid; then the building's route."""
    building = occupancy(build())
    rng = np.random.default_rng(seed)
    randoms = [random_grid(rng, (100, 100), 0.3, 0.1) for _ in range(random_grids)]
    return PlanningResult(
        pairs=pairs, random_grids=random_grids, seed=seed,
        building=measure_expansions(building, pairs, seed),
        office=measure_expansions(office_grid(seed), pairs, seed),
        random=measure_expansions(randoms, pairs, seed),
        route=measure_route(building, route_waypoints()),
    )
