"""The simulated building and its route: size, circles, the route's length and loops, and which
circles the camera can see from it."""

from __future__ import annotations

import numpy as np
import pytest

from bench.sim import building as B
from bench.sim.route import ODOMETRY_SIGMA, STEP, noisy_deltas, plan_and_drive
from estimators.models import between, wrap_angle


@pytest.fixture(scope="module")
def building():
    return B.build()


@pytest.fixture(scope="module")
def route(building):
    return plan_and_drive(building)


def test_the_building_is_60_by_45_m_with_500_or_more_circles(building):
    walls = building.walls.reshape(-1, 2)
    inside = (walls[:, 1] >= 0) & (walls[:, 0] >= 0) & (walls[:, 0] <= 60)  # the outside path lies south
    span = walls[inside].max(axis=0) - walls[inside].min(axis=0)
    assert 59.0 <= span[0] <= 60.0 and 44.0 <= span[1] <= 45.0
    assert len(building.landmarks) >= 500
    assert building.grid.is_free(building.landmarks).all()
    d = np.linalg.norm(building.landmarks[:, None] - building.landmarks[None], axis=2)
    np.fill_diagonal(d, np.inf)
    assert d.min() >= 0.7 - 1e-9  # unambiguous for the 0.3 m association gate
    assert 0.3 < building.polarity.mean() < 0.7  # black and white circles
    assert len(set(building.ids.tolist())) == len(building.ids)


def test_circles_spread_irregularly_along_corridors_and_outside(building):
    kinds = [[r.kind for r in building.rects if r.contains(p)[0]] for p in building.landmarks]
    assert all(k and set(k) <= {"corridor", "outside", "door"} for k in kinds)
    outside = building.landmarks[:, 1] < 0
    assert outside.sum() >= 10  # the short outside path has circles too
    # irregular: the nearest-neighbour spacing varies (not a lattice)
    d = np.linalg.norm(building.landmarks[:, None] - building.landmarks[None], axis=2)
    np.fill_diagonal(d, np.inf)
    assert d.min(axis=1).std() > 0.05


def test_walls_bound_the_free_space(building):
    # every wall segment has free floor on exactly one side
    mid = building.walls.mean(axis=1)
    direction = building.walls[:, 1] - building.walls[:, 0]
    normal = np.stack([-direction[:, 1], direction[:, 0]], axis=1)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    a = building.grid.is_free(mid + 0.05 * normal)
    b = building.grid.is_free(mid - 0.05 * normal)
    assert np.all(a != b)


def test_the_route_is_about_505_m_with_three_loops_and_an_outside_path(building, route):
    assert 495 <= route.length <= 515
    steps = np.hypot(*np.diff(route.truth[:, :2], axis=0).T)
    assert np.allclose(np.median(steps), STEP, rtol=0.02)
    assert 3200 <= len(route.truth) - 1 <= 3500
    assert route.grid.is_free(route.truth[:, :2]).all()  # never closer to a wall than the robot radius
    # three loop closures: the robot comes back within 1 m of the start at least three times
    # after having left it by more than 20 m
    d = np.hypot(*(route.truth[:, :2] - route.truth[0, :2]).T)
    returns, away = 0, False
    for dist in d:
        if dist > 20:
            away = True
        elif dist < 1.0 and away:
            returns, away = returns + 1, False
    assert returns >= 3
    assert (route.truth[:, 1] < 0).sum() > 30  # part of it outside, south of the facade
    total_turn = np.sum(wrap_angle(np.diff(route.truth[:, 2])))
    assert abs(total_turn) > 3 * 2 * np.pi - 1.0  # three full turns' worth of loops


def test_most_circles_come_within_camera_range_of_the_route(building, route):
    d = np.min(np.linalg.norm(building.landmarks[:, None] - route.truth[None, ::3, :2], axis=2), axis=1)
    assert np.mean(d < 6.0) > 0.9  # the measured detection range of the camera


def test_odometry_is_the_true_step_plus_its_declared_noise(route):
    truth = route.truth[:400]
    deltas, cov = noisy_deltas(truth, np.random.default_rng(3))
    true = np.array([between(a, b) for a, b in zip(truth[:-1], truth[1:])])
    err = deltas - true
    assert deltas.shape == (len(truth) - 1, 3)
    assert np.allclose(err.std(axis=0), ODOMETRY_SIGMA, rtol=0.15)
    assert np.allclose(np.sqrt(np.diag(cov)), ODOMETRY_SIGMA)
    again, _ = noisy_deltas(truth, np.random.default_rng(3))
    assert np.array_equal(deltas, again)
