"""Shortest paths on an occupancy grid: A*, Dijkstra, breadth-first and depth-first search.

All four search the same graph, so that their node expansions and path costs compare: the free
cells, each joined to its 8 neighbours; a straight step costs one cell, a diagonal step sqrt(2)
cells. No corner cutting: a diagonal step is allowed only when both cells beside it (the two
that share the corner it passes through) are free, so a step never touches an obstacle.
Every search tests for the goal when it takes a cell off its frontier; an *expansion* is a cell
taken off and closed (the goal included). Breadth- and depth-first search ignore the step costs;
their path cost is still reported in metres.
"""

from __future__ import annotations

import heapq
import math
import weakref
from array import array
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from planners.errors import PlanningError
from planners.grid import OccupancyGrid

# (row step, column step): straight moves first, then diagonals.
_STEPS = ((0, 1), (1, 0), (0, -1), (-1, 0), (1, 1), (1, -1), (-1, -1), (-1, 1))
HEURISTICS = ("octile", "euclidean", "zero")


@dataclass(frozen=True, eq=False)
class SearchResult:
    """A path found by `name`: cells (K, 2) as (row, col), points (K, 2) their world centres,
    cost its length in metres, expansions the number of cells the search closed."""

    name: str
    cells: np.ndarray
    points: np.ndarray
    cost: float
    expansions: int

    @property
    def steps(self) -> int:
        return len(self.cells) - 1


@dataclass(frozen=True)
class _Graph:
    """The grid's search graph, built once per grid: the grid padded by an occupied border
    and flattened, so that every neighbour of a free cell exists; moves[i] is the bit mask of
    the steps allowed out of padded cell i, and table[mask] those steps as (offset, cost)."""

    width: int
    moves: bytes
    table: tuple[tuple[tuple[int, float], ...], ...]


_GRAPHS: weakref.WeakKeyDictionary[OccupancyGrid, _Graph] = weakref.WeakKeyDictionary()


def _graph(grid: OccupancyGrid) -> _Graph:
    if grid not in _GRAPHS:
        free = np.pad(~grid.occupied, 1, constant_values=False)
        rows, cols = free.shape

        def shifted(dr: int, dc: int) -> np.ndarray:
            out = np.zeros_like(free)
            out[1:-1, 1:-1] = free[1 + dr : rows - 1 + dr, 1 + dc : cols - 1 + dc]
            return out

        mask = np.zeros(free.shape, dtype=np.uint8)
        for bit, (dr, dc) in enumerate(_STEPS):
            allowed = free & shifted(dr, dc) & shifted(dr, 0) & shifted(0, dc)
            mask |= allowed.astype(np.uint8) << bit
        steps = [(dr * cols + dc, math.hypot(dr, dc)) for dr, dc in _STEPS]
        table = tuple(tuple(st for bit, st in enumerate(steps) if m >> bit & 1) for m in range(256))
        _GRAPHS[grid] = _Graph(cols, mask.tobytes(), table)
    return _GRAPHS[grid]


@dataclass(frozen=True)
class _Problem:
    """One query: the graph, the start and goal as world points and flat padded indices."""

    grid: OccupancyGrid
    graph: _Graph
    start_xy: tuple[float, float]
    goal_xy: tuple[float, float]
    start: int
    goal: int

    def cell(self, index: int) -> tuple[int, int]:
        r, c = divmod(index, self.graph.width)
        return r - 1, c - 1

    def where(self, what: str, xy: tuple[float, float], index: int) -> str:
        return f"{what} ({xy[0]:.3f}, {xy[1]:.3f}) (cell {', '.join(map(str, self.cell(index)))})"


def _problem(grid: OccupancyGrid, start, goal) -> _Problem:
    (sr, sc), (gr, gc) = grid.require_free(start, "start"), grid.require_free(goal, "goal")
    graph = _graph(grid)
    w = graph.width
    xy = [tuple(float(v) for v in point) for point in (start, goal)]
    return _Problem(grid, graph, xy[0], xy[1], (sr + 1) * w + sc + 1, (gr + 1) * w + gc + 1)


def _heuristic(p: _Problem, kind: str) -> array:
    """The heuristic of every padded cell, in cells: octile (the exact cost on an empty grid)
    and euclidean are consistent, so A* closes each cell once, at its optimal cost."""
    if kind not in HEURISTICS:
        raise PlanningError(f"unknown heuristic {kind!r}: choose one of {', '.join(HEURISTICS)}")
    cols = p.graph.width
    rows = len(p.graph.moves) // cols
    gr, gc = divmod(p.goal, cols)
    dr = np.abs(np.arange(rows) - gr)[:, None].astype(float)
    dc = np.abs(np.arange(cols) - gc)[None, :].astype(float)
    if kind == "octile":
        h = np.maximum(dr, dc) + (math.sqrt(2.0) - 1.0) * np.minimum(dr, dc)
    elif kind == "euclidean":
        h = np.hypot(dr, dc)
    else:
        h = np.zeros((rows, cols))
    out = array("d")
    out.frombytes(h.tobytes())
    return out


def _best_first(p: _Problem, h: array) -> tuple[array | None, int]:
    """A* with heuristic h (Dijkstra when h is zero): parents and expansions. Ties in f go to
    the cell nearer the goal by h, then to the lower index."""
    n = len(p.graph.moves)
    g = array("d", [math.inf]) * n
    parent = array("q", [-1]) * n
    closed = bytearray(n)
    moves, table, goal = p.graph.moves, p.graph.table, p.goal
    push, pop = heapq.heappush, heapq.heappop
    g[p.start] = 0.0
    heap = [(h[p.start], h[p.start], p.start)]
    expansions = 0
    while heap:
        node = pop(heap)[2]
        if closed[node]:
            continue
        closed[node] = 1
        expansions += 1
        if node == goal:
            break
        base = g[node]
        for off, step in table[moves[node]]:
            m = node + off
            if closed[m]:
                continue
            cost = base + step
            if cost < g[m]:
                g[m] = cost
                parent[m] = node
                hm = h[m]
                push(heap, (cost + hm, hm, m))
    return (parent if closed[goal] else None), expansions


def _blind(p: _Problem, depth_first: bool) -> tuple[array | None, int]:
    """Breadth-first (FIFO) or depth-first (LIFO) graph search: parents and expansions. A cell
    is closed when taken off the frontier, with the cell that put it there as its parent;
    neighbours go on in the order of `_STEPS` (so depth-first tries the last one first)."""
    n = len(p.graph.moves)
    parent = array("q", [-1]) * n
    closed = bytearray(n)
    moves, table, goal = p.graph.moves, p.graph.table, p.goal
    frontier = deque([(p.start, -1)])
    take = frontier.pop if depth_first else frontier.popleft
    expansions = 0
    while frontier:
        node, via = take()
        if closed[node]:
            continue
        closed[node] = 1
        parent[node] = via
        expansions += 1
        if node == goal:
            break
        for off, _ in table[moves[node]]:
            if not closed[node + off]:
                frontier.append((node + off, node))
    return (parent if closed[goal] else None), expansions


def _result(p: _Problem, name: str, parent: array | None, expansions: int) -> SearchResult:
    if parent is None:
        raise PlanningError(
            f"{p.where('goal', p.goal_xy, p.goal)} is unreachable from "
            f"{p.where('start', p.start_xy, p.start)}: {name} closed {expansions} cells"
        )
    chain = [p.goal]
    while chain[-1] != p.start:
        chain.append(parent[chain[-1]])
    flat = np.array(chain[::-1])
    cells = np.stack([flat // p.graph.width - 1, flat % p.graph.width - 1], axis=1)
    cost = float(np.sum(np.hypot(*np.diff(cells, axis=0).T))) * p.grid.resolution
    return SearchResult(name, cells, p.grid.to_world(cells), cost, expansions)


def astar(grid: OccupancyGrid, start, goal, heuristic: str = "octile") -> SearchResult:
    """The shortest path from world point start to goal by A* (`heuristic` in HEURISTICS)."""
    p = _problem(grid, start, goal)
    return _result(p, "astar", *_best_first(p, _heuristic(p, heuristic)))


def dijkstra(grid: OccupancyGrid, start, goal) -> SearchResult:
    """The shortest path by Dijkstra's algorithm (A* with a zero heuristic)."""
    p = _problem(grid, start, goal)
    return _result(p, "dijkstra", *_best_first(p, _heuristic(p, "zero")))


def bfs(grid: OccupancyGrid, start, goal) -> SearchResult:
    """A path with the fewest steps, by breadth-first search."""
    p = _problem(grid, start, goal)
    return _result(p, "bfs", *_blind(p, depth_first=False))


def dfs(grid: OccupancyGrid, start, goal) -> SearchResult:
    """Some path, by depth-first search (neither shortest nor fewest steps)."""
    p = _problem(grid, start, goal)
    return _result(p, "dfs", *_blind(p, depth_first=True))


SEARCHES: dict[str, Callable[[OccupancyGrid, object, object], SearchResult]] = {
    "astar": astar,
    "dijkstra": dijkstra,
    "bfs": bfs,
    "dfs": dfs,
}


def plan_through(grid: OccupancyGrid, waypoints, heuristic: str = "octile") -> SearchResult:
    """The A* path visiting world waypoints (N >= 2, (N, 2)) in order, leg by leg: cells and
    points concatenated (each junction once), costs and expansions summed."""
    wps = np.asarray(waypoints, dtype=float)
    if wps.ndim != 2 or wps.shape[1] != 2 or len(wps) < 2:
        raise PlanningError(f"waypoints must be an (N >= 2, 2) array, got shape {wps.shape}")
    legs = []
    for i in range(len(wps) - 1):
        try:
            legs.append(astar(grid, wps[i], wps[i + 1], heuristic))
        except PlanningError as err:
            raise PlanningError(f"leg {i} (waypoint {i} -> {i + 1}): {err}") from err
    cells = np.concatenate([legs[0].cells] + [leg.cells[1:] for leg in legs[1:]])
    return SearchResult(
        "astar",
        cells,
        grid.to_world(cells),
        sum(leg.cost for leg in legs),
        sum(leg.expansions for leg in legs),
    )
