"""results/planning.md: node expansions and path cost of A*, Dijkstra, BFS and DFS, and the
building's route. Presentation only: the numbers come from `bench.experiments.planning`."""

from __future__ import annotations

from bench.core.machine import machine_line
from bench.experiments.planning import ROBOT_RADIUS, Expansions, PlanningResult, Route, Timing


def _describe(result: Expansions) -> str:
    shapes = sorted({f"{rows} x {cols}" for rows, cols in result.shapes})
    res = sorted({f"{r:g}" for r in result.resolutions})
    count = f"{len(result.shapes)} grids of " if len(result.shapes) > 1 else ""
    return f"{count}{', '.join(shapes)} cells at {', '.join(res)} m ({100 * result.occupied:.1f} % occupied)"


def expansion_section(title: str, result: Expansions) -> str:
    """A markdown section: the grids, the pairs, and a row per search."""
    lines = [
        f"## {title}",
        "",
        f"{_describe(result)}; {result.pairs} start/goal pairs drawn from the free cells (seed {result.seed}), "
        f"{result.redrawn} unreachable draws redrawn. Medians over the pairs; ratios are per pair, then the median.",
        "",
        "| search | expansions | expansions / A* | pairs where A* expands fewer | cost (m) | cost / optimum "
        "| CPU time (ms) |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for row in result.rows:
        fewer = "-" if row.astar_fewer is None else f"{row.astar_fewer} / {row.pairs}"
        lines.append(
            f"| {row.name} | {row.expansions:.0f} | {row.expansions_vs_astar:.2f} | {fewer} "
            f"| {row.cost:.2f} | {row.cost_vs_optimum:.3f} | {1e3 * row.cpu_seconds:.1f} |"
        )
    return "\n".join(lines) + "\n"


def _timing(t: Timing) -> str:
    return f"median {1e3 * t.cpu:.0f} ms CPU / {1e3 * t.wall:.0f} ms wall over {t.repeats} runs"


def route_section(route: Route) -> str:
    """The route's lengths, the pure-pursuit drive and the planning times."""
    return "\n".join(
        [
            "## Route and timing (the simulated building)",
            "",
            f"- A* corner to corner ({route.far_start[0]:.2f}, {route.far_start[1]:.2f}) -> "
            f"({route.far_goal[0]:.2f}, {route.far_goal[1]:.2f}): {route.far_cost:.2f} m, "
            f"{route.far_expansions} expansions, {_timing(route.far_time)}.",
            f"- The building's route through {route.waypoints} waypoints (three loops and the outside path): "
            f"A* {route.route_cost:.1f} m ({route.route_expansions} expansions, {_timing(route.route_time)}); "
            f"shortcut smoothing and resampling to 0.25 m: {route.smoothed_length:.1f} m "
            f"({_timing(route.smooth_time)}).",
            f"- Pure pursuit (lookahead 0.6 m, 0.93 m/s, dt 0.1 s) on the smoothed route: reached {route.reached}, "
            f"goal error {route.goal_error:.3f} m, driven {route.driven:.1f} m, cross-track max "
            f"{route.cross_track_max:.3f} m / median {route.cross_track_median:.3f} m, "
            f"{route.collisions} poses in inflated cells (the inflation margin is {ROBOT_RADIUS} m).",
            "",
        ]
    )


def markdown(result: PlanningResult, command: str) -> str:
    return "\n".join(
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
                "by the robot radius)", result.building,
            ),
            expansion_section(
                f"Random office floor plans (seed {result.seed}, 60 m x 45 m, inflated by {ROBOT_RADIUS} m)",
                result.office,
            ),
            expansion_section(f"Random grids (30 % of cells occupied, seed {result.seed})", result.random),
            route_section(result.route),
        ]
    )

