"""Pure pursuit: a unicycle follows a path by steering, at each instant, along the circular arc
that reaches the path point one lookahead distance ahead of its own progress. `follow`
simulates it, so that a plan can be driven and scored (goal reached, cross-track error)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planners.checks import polyline, positive
from planners.errors import PlanningError
from planners.smoothing import path_length


def _pose(pose) -> np.ndarray:
    p = np.asarray(pose, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise PlanningError(f"a pose must be a finite (x, y, theta), got {pose!r}")
    return p


def unicycle_step(pose, v: float, omega: float, dt: float) -> np.ndarray:
    """The pose after driving speed v and turn rate omega for dt seconds (exact arc)."""
    x, y, th = _pose(pose)
    if abs(omega) < 1e-12:
        x, y = x + v * dt * math.cos(th), y + v * dt * math.sin(th)
    else:
        r = v / omega
        x, y = x + r * (math.sin(th + omega * dt) - math.sin(th)), y + r * (math.cos(th) - math.cos(th + omega * dt))
    return np.array([x, y, (th + omega * dt + math.pi) % (2.0 * math.pi) - math.pi])


class PurePursuit:
    """The pure-pursuit steering law on a path (K, 2) of world points.

    Progress along the path only moves forward and the robot is projected onto the stretch
    [progress, progress + 2 lookahead] only, so a path that crosses itself (a route of loops)
    is followed in order. The speed drops linearly within one lookahead of the end, so the
    robot stops on the goal; the turn rate is capped at max_omega by lowering the speed (the
    arc stays the same), and a target behind the robot makes it turn on the spot.
    """

    def __init__(self, path, lookahead: float, speed: float, max_omega: float = 2.0):
        pts = polyline(path)
        self.path = pts if len(pts) > 1 else np.repeat(pts, 2, axis=0)
        self.lookahead = positive(lookahead, "lookahead")
        self.speed = positive(speed, "speed")
        self.max_omega = positive(max_omega, "max_omega")
        self.arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(self.path, axis=0).T))])
        self.progress = 0.0
        self.cross_track = 0.0

    @property
    def length(self) -> float:
        return float(self.arc[-1])

    def point_at(self, s: float) -> np.ndarray:
        """The path point at arc length s (clamped to the path)."""
        s = min(max(s, 0.0), self.length)
        i = min(int(np.searchsorted(self.arc, s, side="right")) - 1, len(self.path) - 2)
        seg = self.arc[i + 1] - self.arc[i]
        t = 0.0 if seg == 0.0 else (s - self.arc[i]) / seg
        return self.path[i] + t * (self.path[i + 1] - self.path[i])

    def track(self, xy) -> tuple[float, float]:
        """Project a position onto the path ahead: advances and returns progress (arc length),
        and the cross-track error (distance to the path there)."""
        lo = max(int(np.searchsorted(self.arc, self.progress, side="right")) - 1, 0)
        hi = int(np.searchsorted(self.arc, self.progress + 2.0 * self.lookahead, side="right"))
        a, b = self.path[lo : hi + 1][:-1], self.path[lo : hi + 1][1:]
        if len(a) == 0:
            a, b = self.path[-2:-1], self.path[-1:]
            lo = len(self.path) - 2
        d = b - a
        dd = np.einsum("ij,ij->i", d, d)
        t = np.clip(np.einsum("ij,ij->i", np.asarray(xy) - a, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
        dist = np.hypot(*(a + t[:, None] * d - xy).T)
        k = int(np.argmin(dist))
        s = self.arc[lo + k] + t[k] * math.sqrt(dd[k])
        self.progress = max(self.progress, float(s))
        self.cross_track = float(dist[k])
        return self.progress, self.cross_track

    def command(self, pose) -> tuple[float, float]:
        """(v, omega) for the robot at pose (x, y, theta): `track` its position, then `steer`."""
        self.track(_pose(pose)[:2])
        return self.steer(pose)

    def steer(self, pose) -> tuple[float, float]:
        """(v, omega) for the robot at pose (x, y, theta) whose position was just `track`ed:
        towards the path point one lookahead beyond the progress."""
        x, y, th = _pose(pose)
        s = self.progress
        end = self.path[-1]
        to_go = max(self.length - s, math.hypot(end[0] - x, end[1] - y))
        target = self.point_at(s + self.lookahead)
        dx, dy = target[0] - x, target[1] - y
        ahead = math.cos(th) * dx + math.sin(th) * dy
        left = -math.sin(th) * dx + math.cos(th) * dy
        dist2 = ahead * ahead + left * left
        if dist2 == 0.0:
            return 0.0, 0.0
        if ahead <= 0.0:
            return 0.0, math.copysign(self.max_omega, left)
        v = self.speed * min(1.0, to_go / self.lookahead)
        curvature = 2.0 * left / dist2
        if abs(v * curvature) > self.max_omega:
            v = self.max_omega / abs(curvature)
        return v, v * curvature


@dataclass(frozen=True, eq=False)
class FollowResult:
    """A simulated run: poses (T + 1, 3), commands (T, 2) as (v, omega), cross_track (T + 1,)
    the distance of each pose to the path, goal_error the final distance to the path's end."""

    poses: np.ndarray
    commands: np.ndarray
    cross_track: np.ndarray
    reached: bool
    goal_error: float

    @property
    def length(self) -> float:
        """The distance driven, in metres."""
        return path_length(self.poses[:, :2])


def follow(
    path,
    start_pose,
    dt: float,
    lookahead: float = 0.5,
    speed: float = 0.93,
    max_omega: float = 2.0,
    goal_tolerance: float = 0.1,
    max_steps: int | None = None,
) -> FollowResult:
    """Drive a unicycle from start_pose along path by pure pursuit, every dt seconds, until it
    is within goal_tolerance of the end with its progress within one lookahead of the end
    (reached), or max_steps steps (default: three times the path's length at full speed)."""
    pp = PurePursuit(path, lookahead, speed, max_omega)
    dt = positive(dt, "dt")
    goal_tolerance = positive(goal_tolerance, "goal_tolerance")
    if max_steps is None:
        max_steps = int(math.ceil(3.0 * (pp.length + lookahead) / (speed * dt))) + 100
    end = pp.path[-1]
    poses, commands, cross = [_pose(start_pose)], [], []
    while True:
        cross.append(pp.track(poses[-1][:2])[1])
        goal_error = math.hypot(*(poses[-1][:2] - end))
        reached = goal_error <= goal_tolerance and pp.progress >= pp.length - lookahead
        if reached or len(commands) >= max_steps:
            break
        commands.append(pp.steer(poses[-1]))
        poses.append(unicycle_step(poses[-1], *commands[-1], dt))
    return FollowResult(np.array(poses), np.array(commands).reshape(-1, 2), np.array(cross), reached, goal_error)
