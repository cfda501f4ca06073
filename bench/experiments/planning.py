"""Measure the paper's planning claim: A* expands fewer nodes than breadth- and depth-first
search. Every search runs on the same start/goal pairs of an office-like floor plan and of
random grids; `python -m bench.experiments.planning` writes results/planning.md.

The office is synthetic (rooms along corridors, doors in the corridor walls, a corridor ring
for loops), seeded, 60 m x 45 m, until the simulated building of bench/sim/ exists;
`expansion_section` accepts any grid.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from bench.core.machine import machine_line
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


def _describe(grids: Sequence[OccupancyGrid]) -> str:
    shapes = sorted({f"{g.shape[0]} x {g.shape[1]}" for g in grids})
    res = sorted({f"{g.resolution:g}" for g in grids})
    occupied = np.mean([g.occupied.mean() for g in grids])
    count = f"{len(grids)} grids of " if len(grids) > 1 else ""
    return f"{count}{', '.join(shapes)} cells at {', '.join(res)} m ({100 * occupied:.1f} % occupied)"


def _measure(search, grid: OccupancyGrid, start, goal) -> tuple[int, float, float]:
    """(expansions, cost, CPU seconds) of one search."""
    t0 = time.process_time()
    result = search(grid, start, goal)
    return result.expansions, result.cost, time.process_time() - t0


def expansion_section(
    title: str, grids: OccupancyGrid | Sequence[OccupancyGrid], pairs: int = 20, seed: int = 0
) -> str:
    """A markdown section: every search on `pairs` start/goal pairs per grid, drawn uniformly
    from the free cells (seeded; unreachable draws are redrawn and counted), with the median
    expansions, cost and CPU time of each search and its ratios to A* and to the optimum."""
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
    lines = [
        f"## {title}",
        "",
        f"{_describe(grids)}; {len(best)} start/goal pairs drawn from the free cells (seed {seed}), "
        f"{redrawn} unreachable draws redrawn. Medians over the pairs; ratios are per pair, then the median.",
        "",
        "| search | expansions | expansions / A* | pairs where A* expands fewer | cost (m) | cost / optimum "
        "| CPU time (ms) |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for name, d in data.items():
        fewer = "-" if name == "astar" else f"{int(np.sum(astar_exp < d[:, 0]))} / {len(d)}"
        lines.append(
            f"| {name} | {np.median(d[:, 0]):.0f} | {np.median(d[:, 0] / astar_exp):.2f} | {fewer} "
            f"| {np.median(d[:, 1]):.2f} | {np.median(d[:, 1] / best):.3f} | {1e3 * np.median(d[:, 2]):.1f} |"
        )
    return "\n".join(lines) + "\n"


def _timed(run, repeats: int) -> str:
    """Median CPU and wall-clock milliseconds of `repeats` calls, as text."""
    times = []
    for _ in range(repeats):
        cpu, wall = time.process_time(), time.perf_counter()
        run()
        times.append((time.process_time() - cpu, time.perf_counter() - wall))
    cpu, wall = 1e3 * np.median(times, axis=0)
    return f"median {cpu:.0f} ms CPU / {wall:.0f} ms wall over {repeats} runs"


def route_section(grid: OccupancyGrid, waypoints: np.ndarray, repeats: int = 5) -> str:
    """The A* route through waypoints, smoothed and driven by pure pursuit: lengths and the
    median planning times."""
    route = plan_through(grid, waypoints)
    smoothed = smooth(grid, route.points, spacing=0.25)
    run = follow(smoothed, (*smoothed[0], 0.0), dt=0.1, lookahead=0.6, speed=0.93)
    collisions = int(np.sum(~grid.is_free(run.poses[:, :2])))
    free = np.argwhere(~grid.occupied)
    corners = free[[np.argmin(free.sum(axis=1)), np.argmax(free.sum(axis=1))]]
    far = astar(grid, *grid.to_world(corners))
    t_far = _timed(lambda: astar(grid, far.points[0], far.points[-1]), repeats)
    t_route = _timed(lambda: plan_through(grid, waypoints), repeats)
    t_smooth = _timed(lambda: smooth(grid, route.points, spacing=0.25), repeats)
    return "\n".join(
        [
            "## Route and timing (the simulated building)",
            "",
            f"- A* corner to corner ({far.points[0][0]:.2f}, {far.points[0][1]:.2f}) -> "
            f"({far.points[-1][0]:.2f}, {far.points[-1][1]:.2f}): {far.cost:.2f} m, {far.expansions} expansions, "
            f"{t_far}.",
            f"- The building's route through {len(waypoints)} waypoints (three loops and the outside path): "
            f"A* {route.cost:.1f} m ({route.expansions} expansions, {t_route}); "
            f"shortcut smoothing and resampling to 0.25 m: {path_length(smoothed):.1f} m ({t_smooth}).",
            f"- Pure pursuit (lookahead 0.6 m, 0.93 m/s, dt 0.1 s) on the smoothed route: reached {run.reached}, "
            f"goal error {run.goal_error:.3f} m, driven {run.length:.1f} m, cross-track max "
            f"{run.cross_track.max():.3f} m / median {np.median(run.cross_track):.3f} m, "
            f"{collisions} poses in inflated cells (the inflation margin is {ROBOT_RADIUS} m).",
            "",
        ]
    )


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.experiments.planning", description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=int, default=20, help="start/goal pairs per grid")
    parser.add_argument("--random-grids", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("results/planning.md"))
    args = parser.parse_args(argv)
    from bench.sim.building import build, route_waypoints
    from bench.sim.route import occupancy

    building = occupancy(build())
    office = office_grid(args.seed)
    rng = np.random.default_rng(args.seed)
    randoms = [random_grid(rng, (100, 100), 0.3, 0.1) for _ in range(args.random_grids)]
    command = "python -m bench.experiments.planning" + "".join(f" {a}" for a in (argv if argv is not None else sys.argv[1:]))
    text = "\n".join(
        [
            "# Planning: node expansions and path cost of A*, Dijkstra, BFS and DFS",
            "",
            f"Command: `{command}`  ",
            f"Machine: {machine_line()}. "
            "Single-threaded pure Python; the machine is shared with other jobs, so CPU time (process time) "
            "is the figure to compare and wall-clock time is given beside it.",
            "",
            "The graph: free cells, 8-connected, straight step 1 cell, diagonal sqrt(2) cells, no corner "
            "cutting (a diagonal step needs both cells beside it free). Every search tests for the goal when "
            "it closes a cell; an expansion is a closed cell. A* uses the octile heuristic, ties to the "
            "smaller h. DFS pushes the neighbours E, N, W, S, NE, NW, SW, SE and so tries SE first.",
            "",
            expansion_section(
                "The simulated building (bench.sim.building, 60 m x 45 m plus the outside path, inflated "
                "by the robot radius)", building, args.pairs, args.seed,
            ),
            expansion_section(
                f"Random office floor plans (seed {args.seed}, 60 m x 45 m, inflated by {ROBOT_RADIUS} m)",
                office,
                args.pairs,
                args.seed,
            ),
            expansion_section(
                f"Random grids (30 % of cells occupied, seed {args.seed})", randoms, args.pairs, args.seed
            ),
            route_section(building, route_waypoints()),
        ]
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
