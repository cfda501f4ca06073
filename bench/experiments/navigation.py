"""Closed-loop navigation, the paper's fifth phase: the robot drives A* plans between goals
steering on its estimator's pose, with the camera and the front-end in the loop.

Unlike `vslam-bench table2`, where every estimator sees one precomputed stream, here the
estimate steers the robot, so each estimator drives its own path and sees its own frames: what
is compared is where each one's robot ends up. Per step: pure pursuit on the ESTIMATED pose
gives (v, omega); the TRUE pose moves by the unicycle model under actuation noise; odometry is
the true step plus a draw from the covariance it declares; the camera renders the true pose
and the front-end turns the frame into observations; the estimator predicts and updates. A
goal counts as reached when the estimated position is within GOAL_TOLERANCE of it; its reach
error is the TRUE distance to the goal then. Plans are A* on the occupancy grid inflated by the
robot's radius, from the estimated position, made when a goal starts, every REPLAN_EVERY
steps and whenever the estimate strays REPLAN_OFFSET from the plan (a loop closure moves it).
A collision is a step whose true centre lies inside a wall (the un-inflated building grid).

The noise draws are seeded per purpose (actuation, odometry, images) so that, step for step,
every estimator meets the same noise.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace

import numpy as np

import estimators
from bench.core.errors import ConfigError
from bench.frontend.frames import CameraFrame, frame_record
from bench.frontend.pipeline import process_frame
from bench.frontend.stream import exposures
from bench.core import engine
from bench.core.runner import Factory, named_spec
from bench.sim.building import CENTRE_X, RING, Building
from bench.sim.render import render
from bench.sim.route import LOOKAHEAD, ODOMETRY_SIGMA, ROBOT_RADIUS, SPEED, STEP, occupancy
from bench.frontend.scenario import Scenario
from estimators import Odometry
from estimators.messages import PRIOR_COV
from estimators.models import between
from estimators.robust import DEFAULT, Robust
from planners import OccupancyGrid, PlanningError, PurePursuit, astar, path_length, smooth, unicycle_step

GOAL_TOLERANCE = 0.1  # m: the estimated position this close to a goal has reached it
REPLAN_EVERY = 25  # steps (about 3.7 m at full speed)
RECORDED_FRAME_EVERY = 5  # steps between the camera frames a drive's recording keeps
REPLAN_OFFSET = 0.4  # m of cross-track error of the estimate that triggers a new plan
SNAP_REACH = 1.5  # m: how far from free space an estimated start may be snapped onto it
# actuation noise per step: relative speed error and turn-rate error (rad/s), 1-sigma
ACTUATION_SIGMA = (0.03, 0.03)
EXCLUDED_BY_DEFAULT = ("batch",)  # re-optimise the whole problem at every pose() call


def default_goals() -> np.ndarray:
    """The east half's loop from the foot of the central corridor: three ring corners, then
    back to the start (about 140 m; the last leg closes the loop)."""
    x0, y0, x1, y1 = RING
    return np.array([(x1, y0), (x1, y1), (CENTRE_X, y1), (CENTRE_X, y0)], dtype=float)


def default_start(goals: np.ndarray) -> np.ndarray:
    """The route's start, the foot of the central corridor, facing the first goal."""
    xy = np.array([CENTRE_X, RING[1]])
    dx, dy = goals[0] - xy
    return np.array([*xy, math.atan2(dy, dx) if dx or dy else 0.0])


@dataclass(frozen=True, eq=False)
class Tour:
    """Where to drive: start pose (3,), goals (G, 2), the inflated planning grid, the raw wall
    grid (collisions) and the optimal length (A* from the true start through every goal)."""

    start: np.ndarray
    goals: np.ndarray
    grid: OccupancyGrid
    walls: OccupancyGrid
    optimal: float


def plan_tour(building: Building, goals=None, start=None) -> Tour:
    """Check the goals (ConfigError naming the goal if one is off the map, in a wall or out of
    reach) and measure the optimal tour."""
    goals = default_goals() if goals is None else np.asarray(goals, float)
    if goals.ndim != 2 or goals.shape[1] != 2 or len(goals) == 0 or not np.all(np.isfinite(goals)):
        raise ConfigError(f"goals: expected finite (x, y) points, got shape {goals.shape}")
    start = default_start(goals) if start is None else np.asarray(start, float)
    grid = occupancy(building)
    points = np.vstack([start[:2], goals])
    cost = 0.0
    for i in range(len(goals)):
        try:
            cost += astar(grid, points[i], points[i + 1]).cost
        except PlanningError as err:
            where = "the start" if i == 0 else f"goal {i}"
            raise ConfigError(f"goal {i + 1} ({goals[i][0]:g}, {goals[i][1]:g}) cannot be reached "
                              f"from {where} on the grid inflated by {ROBOT_RADIUS} m: {err}") from None
    return Tour(start, goals, grid, building.grid, cost)


def collision_counts(walls: OccupancyGrid, poses: np.ndarray) -> tuple[int, int]:
    """(steps whose centre lies in a wall, distinct episodes of consecutive such steps)."""
    hit = ~np.asarray(walls.is_free(poses[:, :2]), bool).reshape(-1)
    starts = hit & ~np.concatenate([[False], hit[:-1]])
    return int(hit.sum()), int(starts.sum())


@dataclass(frozen=True, eq=False)
class NavigationResult:
    """One estimator's drive. reach_errors (reached,): the true distance to each goal reached;
    collisions: steps with the true centre in a wall, in `collision_episodes` runs; driven and
    optimal lengths (m); seconds: the whole loop, estimator_seconds: inside the estimator;
    error None or 'step k: reason'; true_path and estimated_path (steps + 1, 3); plans: every
    A* plan it made (K, 2), in order; frames: the camera frames kept for a recording;
    recorded: what the `on_drive` of `navigate_all` made of the drive where it was driven (a
    recording's bytes), brought back to this process: a worker of a cluster elsewhere shares no
    disk with it."""

    name: str
    goals: int
    reached: int
    reach_errors: np.ndarray
    collisions: int
    collision_episodes: int
    driven: float
    optimal: float
    steps: int
    seconds: float
    estimator_seconds: float
    error: str | None
    true_path: np.ndarray
    estimated_path: np.ndarray
    plans: tuple[np.ndarray, ...] = ()
    frames: tuple[CameraFrame, ...] = ()
    robust: str = "as built"  # the outlier policy it drove under (`bench.core.runner.policy_of`)
    recorded: object = None

    @property
    def ok(self) -> bool:
        return self.error is None

    @property
    def ratio(self) -> float:
        return self.driven / self.optimal if self.optimal > 0 else math.nan


def _free_point(grid: OccupancyGrid, xy: np.ndarray) -> np.ndarray:
    """xy if it is free, else the centre of the nearest free cell within SNAP_REACH."""
    if grid.is_free(xy):
        return xy
    reach = int(math.ceil(SNAP_REACH / grid.resolution))
    r, c = grid.to_cell(xy)
    rr, cc = np.mgrid[r - reach : r + reach + 1, c - reach : c + reach + 1]
    cells = np.stack([rr.ravel(), cc.ravel()], axis=1)
    cells = cells[grid.cells_free(cells)]
    if len(cells) == 0:
        raise PlanningError(f"the estimated position ({xy[0]:.2f}, {xy[1]:.2f}) is more than "
                            f"{SNAP_REACH} m from free space")
    centres = grid.to_world(cells)
    return centres[int(np.argmin(np.hypot(*(centres - xy).T)))]


def _pursuit(grid: OccupancyGrid, xy: np.ndarray, goal: np.ndarray) -> PurePursuit:
    """A smoothed A* plan from the estimated position to the goal, to be followed (the
    position already tracked on it)."""
    path = smooth(grid, astar(grid, _free_point(grid, xy), goal).points)
    path[-1] = goal
    pursuit = PurePursuit(path, LOOKAHEAD, SPEED)
    pursuit.track(xy)
    return pursuit


class _Timed:
    """An estimator whose calls are timed (seconds spent inside it)."""

    def __init__(self, estimator) -> None:
        self.estimator = estimator
        self.seconds = 0.0

    def __call__(self, method: str, *args):
        t0 = time.perf_counter()
        try:
            return getattr(self.estimator, method)(*args)
        finally:
            self.seconds += time.perf_counter() - t0


def _estimate(timed: _Timed) -> np.ndarray:
    mean, _ = timed("pose")
    mean = np.array(mean, float).reshape(3)
    if not np.all(np.isfinite(mean)):
        raise FloatingPointError(f"pose() mean is not finite: {mean.tolist()}")
    return mean


def navigate(estimator_name: str, scenario: Scenario, goals=None, seed: int = 0,
             max_steps: int | None = None, factory: Factory | None = None,
             tour: Tour | None = None, frame_every: int | None = None) -> NavigationResult:
    """Drive the tour (default goals: `default_goals`) with `estimator_name` (or `factory`) in
    the loop, for at most max_steps steps (default: enough for three times the optimal
    length); a failure of the estimator, or of planning from its estimate, ends the run with
    an error naming the step. Bad goals raise ConfigError before anything runs; `tour`, when
    given, is `plan_tour` of the goals already made (`navigate_all` shares one). With
    `frame_every`, every such step's camera frame is kept for a recording (`frames`)."""
    tour = plan_tour(scenario.building, goals) if tour is None else tour
    if max_steps is None:
        max_steps = int(math.ceil(3.0 * tour.optimal / STEP)) + 100 * len(tour.goals)
    make = factory if factory is not None else (lambda: estimators.create(estimator_name))
    config = scenario.stream_config
    world = scenario.world
    actuation_rng, odometry_rng, image_rng = (np.random.default_rng([seed, k]) for k in range(3))
    exposure = exposures(max_steps + 1, config.exposure_sd, image_rng)
    odometry_cov = np.diag(np.square(ODOMETRY_SIGMA))
    dt = STEP / SPEED

    kept: list[CameraFrame] = []
    plans: list[np.ndarray] = []

    def observe(pose: np.ndarray, k: int):
        frame = render(world, pose, config.light, image_rng, exposure=float(exposure[k]),
                       camera=config.camera, psf=config.psf)
        if frame_every is None or k % frame_every:
            return process_frame(frame.image, pose, world, frame.landmark_ids, frame.landmark_px, config).observations
        record, result = frame_record(frame, pose, k, world, config)
        kept.append(record)
        return result.observations

    def plan(xy: np.ndarray) -> PurePursuit:
        pursuit = _pursuit(tour.grid, xy, tour.goals[goal])
        plans.append(pursuit.path)
        return pursuit

    true_path, est_path, errors = [tour.start.copy()], [tour.start.copy()], []
    error, stage, k, timed = None, "create", 0, None
    t_start = time.perf_counter()
    try:
        timed = _Timed(make())
        stage = "step 0"
        timed("reset", tour.start.copy(), PRIOR_COV)
        timed("update", observe(tour.start, 0))
        est_path[0] = _estimate(timed)
        goal = 0
        pursuit = plan(est_path[-1][:2])
        planned = 0
        for k in range(1, max_steps + 1):
            stage = f"step {k}"
            v, omega = pursuit.steer(est_path[-1])  # its position is tracked on the plan
            v *= 1.0 + actuation_rng.normal(0.0, ACTUATION_SIGMA[0])
            omega += actuation_rng.normal(0.0, ACTUATION_SIGMA[1])
            true = unicycle_step(true_path[-1], v, omega, dt)
            delta = between(true_path[-1], true) + odometry_rng.multivariate_normal(np.zeros(3), odometry_cov)
            true_path.append(true)
            timed("predict", Odometry(delta, odometry_cov))
            timed("update", observe(true, k))
            est = _estimate(timed)
            est_path.append(est)
            _, cross = pursuit.track(est[:2])
            planned += 1
            if math.hypot(*(est[:2] - tour.goals[goal])) <= GOAL_TOLERANCE:
                errors.append(math.hypot(*(true[:2] - tour.goals[goal])))
                goal += 1
                if goal == len(tour.goals):
                    break
            elif planned < REPLAN_EVERY and cross <= REPLAN_OFFSET:
                continue
            pursuit, planned = plan(est[:2]), 0
    except Exception as exc:  # one estimator must not take the others down
        error = f"{stage}: {type(exc).__name__}: {exc}"
    seconds = time.perf_counter() - t_start
    est_arr = np.array(est_path)
    true_arr = np.array(true_path[: len(est_arr)])  # a failure mid-step has no estimate of it
    collisions, episodes = collision_counts(tour.walls, true_arr)
    return NavigationResult(
        name=estimator_name,
        goals=len(tour.goals),
        reached=len(errors),
        reach_errors=np.array(errors, float),
        collisions=collisions,
        collision_episodes=episodes,
        driven=path_length(true_arr[:, :2]),
        optimal=tour.optimal,
        steps=len(true_arr) - 1,
        seconds=seconds,
        estimator_seconds=0.0 if timed is None else timed.seconds,
        error=error,
        true_path=true_arr,
        estimated_path=est_arr,
        plans=tuple(plans),
        frames=tuple(kept),
    )


OnDrive = Callable[[NavigationResult, Scenario, Tour], object]  # called where it was driven; kept as `recorded`


def _drive(spec: str | tuple[str, Factory], scenario: Scenario, goals, seed: int, max_steps: int | None,
           tour: Tour, on_drive: OnDrive | None, robust: Robust) -> NavigationResult:
    """One estimator's drive (a registry name's under the outlier policy `robust`; in a worker,
    or here), handed to `on_drive` with its camera frames and then returned without them, with
    what `on_drive` returned."""
    name, factory, policy = named_spec(spec, robust)
    result = navigate(name, scenario, goals, seed, max_steps, factory, tour,
                      frame_every=None if on_drive is None else RECORDED_FRAME_EVERY)
    result = replace(result, robust=policy)
    recorded = None if on_drive is None else on_drive(result, scenario, tour)
    return replace(result, frames=(), recorded=recorded)


def navigate_all(specs: Iterable[str | tuple[str, Factory]], scenario: Scenario, goals=None,
                 seed: int = 0, max_steps: int | None = None, quiet: bool = True,
                 on_drive: OnDrive | None = None, workers: int = 1, robust: Robust = DEFAULT
                 ) -> tuple[Tour, tuple[NavigationResult, ...]]:
    """`navigate` for each estimator (registry names and/or (name, factory) pairs) on one tour,
    `workers` drives at a time in parallel processes. With `on_drive` (a picklable callable,
    e.g. a recording maker), each drive keeps every RECORDED_FRAME_EVERY-th camera frame and
    is handed to it as soon as it ends, in the process that drove it; the frames are dropped
    after, so a process holds one drive's frames at a time, and what it returned comes back as
    the result's `recorded`."""
    tour = plan_tour(scenario.building, goals)
    specs = list(specs)
    jobs = [(spec, scenario, goals, seed, max_steps, tour, on_drive, robust) for spec in specs]

    def report(r: NavigationResult) -> NavigationResult:
        if not quiet:
            print(f"navigate {r.name}: {r.reached}/{r.goals} goals, {r.steps} steps, {r.seconds:.1f} s"
                  + ("" if r.ok else f", failed: {r.error}"), file=sys.stderr)
        return r

    workers = min(workers, len(jobs))
    if engine.inline(workers):
        return tour, tuple(report(_drive(*job)) for job in jobs)
    with engine.lease(workers) as runner:
        return tour, tuple(report(r) for r in runner.map(_drive, *zip(*jobs)))
