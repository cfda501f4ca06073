"""The robot's route through the simulated building and the odometry it reports.

The route is planned by A* through the building's corridor corners on the occupancy grid
inflated by the robot's radius, then driven by a pure-pursuit follower at the paper's 0.93 m/s
with a camera frame every ~0.15 m (like the DLR set's ~3300 steps over ~505 m). Odometry is the
true step between consecutive poses plus noise drawn from the covariance it declares, so a
consistent estimator's NEES is chi-square.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bench.sim.building import Building, route_waypoints
from estimators.models import between
from planners import OccupancyGrid, follow, path_length, plan_through

SPEED = 0.93  # m/s, the paper's Table 1
STEP = 0.15  # m between camera frames
ROBOT_RADIUS = 0.3  # m, for the inflated occupancy grid
LOOKAHEAD = 0.8  # m, pure pursuit
# standard deviations of one odometry step (dx, dy, dtheta), close to the DLR set's
ODOMETRY_SIGMA = (0.004, 0.004, 0.005)


@dataclass(frozen=True, eq=False)
class Route:
    """truth: (T + 1, 3) poses; plan: (K, 2) the A* path; grid: the inflated occupancy grid."""

    truth: np.ndarray
    plan: np.ndarray
    grid: OccupancyGrid
    expansions: int

    @property
    def length(self) -> float:
        return path_length(self.truth[:, :2])


def occupancy(building: Building, robot_radius: float = ROBOT_RADIUS) -> OccupancyGrid:
    """The building's occupancy grid, inflated by the robot's radius."""
    return building.grid.inflate(robot_radius)


def plan_and_drive(building: Building, speed: float = SPEED, step: float = STEP) -> Route:
    """A* through the route's waypoints, followed by pure pursuit, one pose per frame."""
    grid = occupancy(building)
    waypoints = route_waypoints()
    plan = plan_through(grid, waypoints)
    start = np.array([*waypoints[0], np.arctan2(*(waypoints[1] - waypoints[0])[::-1])])
    run = follow(plan.points, start, dt=step / speed, lookahead=LOOKAHEAD, speed=speed)
    if not run.reached:
        raise RuntimeError(f"the follower did not reach the route's end (goal error {run.goal_error:.2f} m)")
    return Route(truth=run.poses, plan=plan.points, grid=grid, expansions=plan.expansions)


def noisy_deltas(truth: np.ndarray, rng: np.random.Generator, sigma=ODOMETRY_SIGMA) -> tuple[np.ndarray, np.ndarray]:
    """Each true step between consecutive poses plus a draw from its declared covariance: the
    (T, 3) deltas and that (3, 3) covariance (numbers, not messages: a data set of the building
    takes 0.1 s to make as 3,355 checked messages)."""
    cov = np.diag(np.square(sigma))
    noise = rng.multivariate_normal(np.zeros(3), cov, size=len(truth) - 1)
    deltas = np.array([between(a, b) + e for a, b, e in zip(truth[:-1], truth[1:], noise)]).reshape(-1, 3)
    return deltas, cov

