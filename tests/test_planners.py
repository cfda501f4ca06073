"""Planners: the grid against brute force and scipy, the searches against an independent
scipy.sparse.csgraph shortest path on the same graph, smoothing and pure pursuit against
collisions, and the planning evaluation's report."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra as csgraph_dijkstra

from bench.experiments.planning import measure_expansions, office_grid, random_grid
from bench.reports.planning import expansion_section
from planners import (
    OccupancyGrid,
    PlanningError,
    PurePursuit,
    astar,
    bfs,
    dfs,
    dijkstra,
    follow,
    path_length,
    plan_through,
    resample,
    shortcut,
    smooth,
)

SEARCHES = (astar, dijkstra, bfs, dfs)
MOVES = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0)]


def csgraph_of(occ: np.ndarray) -> csr_matrix:
    """The 8-connected graph of the free cells, written from the rule alone: a step joins two
    free cells, costs 1 or sqrt(2), and a diagonal step also needs both cells beside it free."""
    rows, cols = occ.shape
    index = np.arange(occ.size).reshape(occ.shape)
    src, dst, cost = [], [], []
    for dr, dc in MOVES:
        r0, r1, c0, c1 = max(0, -dr), rows - max(0, dr), max(0, -dc), cols - max(0, dc)
        ok = ~occ[r0:r1, c0:c1] & ~occ[r0 + dr : r1 + dr, c0 + dc : c1 + dc]
        if dr and dc:
            ok &= ~occ[r0 + dr : r1 + dr, c0:c1] & ~occ[r0:r1, c0 + dc : c1 + dc]
        src.append(index[r0:r1, c0:c1][ok])
        dst.append(index[r0 + dr : r1 + dr, c0 + dc : c1 + dc][ok])
        cost.append(np.full(ok.sum(), math.hypot(dr, dc)))
    return csr_matrix((np.concatenate(cost), (np.concatenate(src), np.concatenate(dst))), shape=(occ.size,) * 2)


def assert_valid_path(grid: OccupancyGrid, result, start_cell, goal_cell) -> None:
    cells = result.cells
    assert tuple(cells[0]) == tuple(start_cell) and tuple(cells[-1]) == tuple(goal_cell)
    occ = grid.occupied
    assert not occ[cells[:, 0], cells[:, 1]].any()
    steps = np.diff(cells, axis=0)
    assert np.all(np.abs(steps) <= 1) and np.all(np.abs(steps).sum(axis=1) >= 1)
    for (r, c), (dr, dc) in zip(cells[:-1], steps):
        if dr and dc:
            assert not occ[r + dr, c] and not occ[r, c + dc], "corner cut"
    assert result.cost == pytest.approx(np.hypot(*steps.T).sum() * grid.resolution)
    np.testing.assert_allclose(result.points, grid.to_world(cells))


def random_problems(n: int, shape=(24, 31), density=0.3):
    """(grid, start, goal, start cell, goal cell) with start and goal free, seeded."""
    rng = np.random.default_rng(7)
    for _ in range(n):
        grid = OccupancyGrid(rng.random(shape) < density, 0.25, (-2.0, 1.5))
        free = np.argwhere(~grid.occupied)
        s, g = free[rng.choice(len(free), 2)]
        yield grid, grid.to_world(s), grid.to_world(g), s, g


# ---------------------------------------------------------------------------------------- grid


def test_world_and_cell_conversions_invert_each_other():
    grid = OccupancyGrid(np.zeros((7, 9), bool), 0.2, (-1.0, 3.0))
    cells = np.argwhere(np.ones(grid.shape))
    np.testing.assert_array_equal(grid.to_cell(grid.to_world(cells)), cells)
    np.testing.assert_allclose(grid.to_world([0, 0]), [-0.9, 3.1])
    assert tuple(grid.to_cell([-1.0 + 0.2 * 4 + 0.01, 3.0 + 0.2 * 6 - 0.01])) == (5, 4)
    assert grid.extent == pytest.approx((-1.0, 0.8, 3.0, 4.4))


def squares_touched(grid: OccupancyGrid, cells: np.ndarray, a, b) -> np.ndarray:
    """Whether the closed segment a-b meets each cell's closed square (Liang-Barsky clipping)."""
    lo = grid.to_world(cells) - grid.resolution / 2.0
    hi = lo + grid.resolution
    a, d = np.asarray(a, float), np.asarray(b, float) - a
    t0, t1 = np.zeros(len(cells)), np.ones(len(cells))
    for axis in (0, 1):
        if d[axis] == 0.0:
            t0 = np.where((lo[:, axis] <= a[axis]) & (a[axis] <= hi[:, axis]), t0, np.inf)
            continue
        ta, tb = (lo[:, axis] - a[axis]) / d[axis], (hi[:, axis] - a[axis]) / d[axis]
        t0, t1 = np.maximum(t0, np.minimum(ta, tb)), np.minimum(t1, np.maximum(ta, tb))
    return t0 <= t1


def test_from_segments_marks_exactly_the_cells_a_wall_touches():
    walls = np.random.default_rng(3).uniform([0, 0], [6, 4], size=(12, 2, 2))
    grid = OccupancyGrid.from_segments(walls, (0.0, 0.0, 6.0, 4.0), 0.1)
    assert grid.shape == (40, 60)
    cells = np.argwhere(np.ones(grid.shape, bool))
    touched = np.any([squares_touched(grid, cells, a, b) for a, b in walls], axis=0)
    np.testing.assert_array_equal(grid.occupied[cells[:, 0], cells[:, 1]], touched)


def test_from_segments_rejects_bad_walls_and_bounds():
    with pytest.raises(PlanningError, match=r"walls must be a finite \(M, 2, 2\)"):
        OccupancyGrid.from_segments(np.zeros((3, 2)), (0, 0, 1, 1), 0.1)
    with pytest.raises(PlanningError, match="bounds"):
        OccupancyGrid.from_segments(np.zeros((0, 2, 2)), (0, 0, -1, 1), 0.1)
    with pytest.raises(PlanningError, match="resolution"):
        OccupancyGrid(np.zeros((2, 2)), 0.0)


@pytest.mark.parametrize("radius", [0.0, 0.1, 0.25, 0.3, 0.37, 0.6])
def test_inflate_equals_the_euclidean_distance_transform(radius):
    occ = np.random.default_rng(11).random((40, 50)) < 0.02
    grid = OccupancyGrid(occ, 0.1)
    expected = ndimage.distance_transform_edt(~occ) * 0.1 <= radius + 1e-9
    np.testing.assert_array_equal(grid.inflate(radius).occupied, expected)


def test_segment_free_is_exact_segment_square_intersection():
    rng = np.random.default_rng(5)
    grid = OccupancyGrid(rng.random((30, 40)) < 0.05, 0.1, (1.0, -1.0))
    x0, x1, y0, y1 = grid.extent
    blocked = np.argwhere(grid.occupied)
    verdicts = []
    for _ in range(400):
        a, b = rng.uniform([x0 - 0.2, y0 - 0.2], [x1 + 0.2, y1 + 0.2], size=(2, 2))
        inside = all(x0 < p[0] < x1 and y0 < p[1] < y1 for p in (a, b))
        expected = inside and not squares_touched(grid, blocked, a, b).any()
        assert grid.segment_free(a, b) == expected
        verdicts.append(expected)
    assert 0 < sum(verdicts) < len(verdicts)


def test_is_free_is_false_outside_and_in_obstacles():
    occ = np.zeros((3, 4), bool)
    occ[1, 2] = True
    grid = OccupancyGrid(occ, 0.5, (1.0, 1.0))
    points = np.array([[1.1, 1.1], [2.2, 1.7], [0.9, 1.1], [3.01, 1.1], [2.9, 2.4]])
    np.testing.assert_array_equal(grid.is_free(points), [True, False, False, False, True])
    assert grid.is_free(points[1]) is False


def test_segment_free_refuses_to_slip_between_diagonal_obstacles():
    occ = np.zeros((4, 4), bool)
    occ[1, 2] = occ[2, 1] = True
    grid = OccupancyGrid(occ, 1.0)
    assert not grid.segment_free([1.5, 1.5], [2.5, 2.5])
    assert grid.segment_free([0.5, 0.5], [3.5, 0.5])


# -------------------------------------------------------------------------------------- search


def test_astar_and_dijkstra_cost_the_csgraph_optimum_and_bfs_the_fewest_steps():
    reachable = 0
    for grid, start, goal, s, g in random_problems(40):
        graph = csgraph_of(grid.occupied)
        flat_s, flat_g = np.ravel_multi_index(s, grid.shape), np.ravel_multi_index(g, grid.shape)
        best = csgraph_dijkstra(graph, indices=flat_s)[flat_g] * grid.resolution
        fewest = csgraph_dijkstra(graph, indices=flat_s, unweighted=True)[flat_g]
        if not np.isfinite(best):
            for search in SEARCHES:
                with pytest.raises(PlanningError, match="unreachable"):
                    search(grid, start, goal)
            continue
        reachable += 1
        results = {search.__name__: search(grid, start, goal) for search in SEARCHES}
        results["euclidean"] = astar(grid, start, goal, heuristic="euclidean")
        for result in results.values():
            assert_valid_path(grid, result, s, g)
        for name in ("astar", "dijkstra", "euclidean"):
            assert results[name].cost == pytest.approx(best, rel=1e-12)
        assert results["bfs"].steps == fewest
        assert results["dfs"].cost >= best - 1e-9
    assert 10 <= reachable < 40


def test_astar_never_expands_more_cells_than_dijkstra():
    """A theorem for this search: octile is consistent and positive off the goal (>= 1 cell),
    so a cell A* closes before the goal has g* + h <= C*, hence g* <= C* - 1 < C*; Dijkstra
    closes every cell with g* < C* before the goal, whatever the tie-breaking."""
    compared = 0
    for grid, start, goal, _, _ in random_problems(40, density=0.2):
        try:
            a = astar(grid, start, goal)
        except PlanningError:
            continue
        d = dijkstra(grid, start, goal)
        assert a.expansions <= d.expansions
        compared += 1
    assert compared > 20


def test_start_equal_to_goal_is_a_one_cell_path():
    grid = OccupancyGrid(np.zeros((3, 3), bool), 0.5)
    for search in SEARCHES:
        result = search(grid, (0.7, 0.7), (0.6, 0.9))
        assert result.steps == 0 and result.cost == 0.0 and result.expansions == 1


def test_search_errors_name_the_point_and_the_cell():
    occ = np.zeros((10, 10), bool)
    occ[:, 5] = True
    occ[2, 2] = True
    grid = OccupancyGrid(occ, 1.0)
    with pytest.raises(PlanningError, match=r"start \(2\.500, 2\.500\) is inside an obstacle \(cell 2, 2\)"):
        astar(grid, (2.5, 2.5), (0.5, 0.5))
    with pytest.raises(PlanningError, match=r"goal \(12\.000, 0\.500\) is outside the grid \(x in \[0, 10\)"):
        bfs(grid, (0.5, 0.5), (12.0, 0.5))
    with pytest.raises(
        PlanningError,
        match=r"goal \(8\.500, 0\.500\) \(cell 0, 8\) is unreachable from start \(0\.500, 0\.500\) \(cell 0, 0\)",
    ):
        dijkstra(grid, (0.5, 0.5), (8.5, 0.5))
    with pytest.raises(PlanningError, match="unknown heuristic 'manhattan'"):
        astar(grid, (0.5, 0.5), (1.5, 0.5), heuristic="manhattan")
    with pytest.raises(PlanningError, match="start must be finite"):
        dfs(grid, (np.nan, 0.5), (1.5, 0.5))


def test_plan_through_visits_the_waypoints_in_order_and_names_a_failing_leg():
    grid = office_grid(seed=1, resolution=0.25, size=(30.0, 22.5))
    free = grid.to_world(np.argwhere(~grid.occupied))
    waypoints = free[np.random.default_rng(2).choice(len(free), 4)]
    route = plan_through(grid, waypoints)
    assert_valid_path(grid, route, grid.to_cell(waypoints[0]), grid.to_cell(waypoints[-1]))
    hits = [int(np.flatnonzero((route.cells == grid.to_cell(w)).all(axis=1))[0]) for w in waypoints]
    assert hits == sorted(hits)
    assert route.cost == pytest.approx(sum(astar(grid, a, b).cost for a, b in zip(waypoints[:-1], waypoints[1:])))
    with pytest.raises(PlanningError, match=r"leg 1 \(waypoint 1 -> 2\): goal .* is outside the grid"):
        plan_through(grid, [waypoints[0], waypoints[1], (-50.0, 0.0)])


# ----------------------------------------------------------------------------------- smoothing


def test_smoothed_paths_stay_free_keep_their_ends_and_get_no_longer():
    t = np.linspace(0.0, 1.0, 801)[:, None]
    checked = 0
    for grid, start, goal, _, _ in random_problems(25, shape=(40, 40), density=0.15):
        try:
            raw = astar(grid, start, goal).points
        except PlanningError:
            continue
        for path in (shortcut(grid, raw), smooth(grid, raw, spacing=0.3)):
            np.testing.assert_allclose(path[[0, -1]], raw[[0, -1]])
            for a, b in zip(path[:-1], path[1:]):
                assert grid.segment_free(a, b)
                assert grid.is_free(a + t * (b - a)).all()
            assert path_length(path) <= path_length(raw) + 1e-9
        checked += 1
    assert checked > 10


def test_resample_keeps_vertices_and_length_with_short_pieces():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.5], [1.0, 2.5], [0.0, 3.0]])
    dense = resample(path, 0.3)
    assert np.hypot(*np.diff(dense, axis=0).T).max() <= 0.3 + 1e-12
    assert path_length(dense) == pytest.approx(path_length(path))
    for vertex in path:
        assert np.isclose(dense, vertex).all(axis=1).any()


def test_shortcut_rejects_a_path_through_an_obstacle():
    occ = np.zeros((5, 5), bool)
    occ[2, 2] = True
    grid = OccupancyGrid(occ, 1.0)
    with pytest.raises(PlanningError, match=r"path segment 0 -> 1 .* crosses an occupied cell"):
        shortcut(grid, [[0.5, 2.5], [4.5, 2.5]])


# ------------------------------------------------------------------------------------- pursuit


def test_pure_pursuit_steers_along_the_arc_through_the_target():
    path = np.array([[0.0, 0.0], [20.0, 0.0]])
    pp = PurePursuit(path, lookahead=2.0, speed=1.0, max_omega=10.0)
    pose = np.array([3.0, 1.0, 0.3])
    v, omega = pp.command(pose)
    assert v == pytest.approx(1.0)
    target = pp.point_at(pp.progress + 2.0)
    np.testing.assert_allclose(target, [5.0, 0.0])
    # the circle of radius v / omega tangent to the heading passes through the target
    radius = v / omega
    centre = pose[:2] + radius * np.array([-math.sin(pose[2]), math.cos(pose[2])])
    assert np.hypot(*(target - centre)) == pytest.approx(abs(radius))
    assert pp.cross_track == pytest.approx(1.0)
    assert PurePursuit(path, 2.0, 1.0).command([3.0, 0.0, 0.0]) == pytest.approx((1.0, 0.0))


def test_follow_drives_a_smoothed_astar_path_to_the_goal_without_touching_an_obstacle():
    occ = np.zeros((60, 80), bool)
    occ[10:50, 25:28] = True
    occ[0:40, 50:53] = True
    occ[45:60, 60:63] = True
    walls = OccupancyGrid(occ, 0.1)
    plan = smooth(walls.inflate(0.3), astar(walls.inflate(0.3), (0.5, 0.5), (7.5, 5.5)).points, spacing=0.2)
    run = follow(plan, (0.5, 0.5, math.pi / 2), dt=0.05, lookahead=0.4, speed=0.93)
    assert run.reached and run.goal_error <= 0.1
    assert all(walls.segment_free(a, b) for a, b in zip(run.poses[:-1, :2], run.poses[1:, :2]))
    assert run.cross_track.max() < 0.3
    assert path_length(plan) * 0.9 < run.length < path_length(plan) * 1.1
    assert np.all(run.commands[:, 0] <= 0.93 + 1e-12)


def test_follow_keeps_to_the_order_of_a_path_that_returns_to_its_start():
    square = np.array([[0.0, 0.0], [5.0, 0.0], [5.0, 5.0], [0.0, 5.0], [0.0, -0.5]])
    run = follow(resample(square, 0.5), (0.0, 0.0, 0.0), dt=0.05, lookahead=0.5, speed=1.0)
    assert run.reached
    assert run.length > 0.9 * path_length(square)
    far = follow(square, (0.0, 0.0, 0.0), dt=0.05, max_steps=20)
    assert not far.reached and len(far.poses) == 21


# ----------------------------------------------------------------------------------- evaluation


def test_expansion_section_reports_every_search_on_any_grid():
    grid = random_grid(np.random.default_rng(0), (30, 30), 0.2, 0.1)
    text = expansion_section("tiny", measure_expansions(grid, pairs=6, seed=0))
    for name in ("astar", "dijkstra", "bfs", "dfs"):
        assert f"| {name} |" in text
    assert "tiny" in text and "30 x 30" in text
