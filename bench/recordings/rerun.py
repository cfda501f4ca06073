"""Rerun recordings of a benchmark run: one .rrd per run, with its viewer layout built in code.

A pure presentation layer over plain arrays, so it neither knows nor cares how the data was
made (simulated building, DLR file, Victoria Park). The entity tree follows the data flow:

    world/walls, world/landmarks, world/truth (+ /path)         the ground truth (static walls
    world/<estimator>/{pose, pose/ellipse, path, landmarks, ellipses}      and landmarks)
    world/<estimator>/associations      each frame's pairs, detection to landmark (through a stage)
    camera/{raw, mask, filtered, detections}                     the image pipeline
    plan/{grid, path}                                            the A* plan (static)
    errors/<estimator>                                           position error against truth

all on the sequence timeline "step" (step k is the pose after k odometry steps). Per-step
series are sent in one `send_columns` call per entity; images are JPEG (the mask PNG) and
taken every `frame_every` steps, which keeps a 3300-step run with five estimators far below
100 MB. Colours are the shared ones of bench.core.style (the figures use the same).

The map (world/ and plan/) is logged as 3-D entities on the floor plane z = 0 (the occupied
plan cells as flat boxes just below it) in a right-handed, z-up frame (ViewCoordinates at the
root) and shown in a 3-D view whose eye looks straight down with +y up the screen, so the map
reads as a plan with x to the right and y up, not mirrored (Rerun's 2-D views draw y downwards,
rerun-io/rerun#1387). The logged coordinates are the framework's own (x forward, y left, SI
units); the camera images stay in 2-D image views.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from bench.core.arrays import checked_array
from bench.core.runner import Benchmark
from bench.core.style import LANDMARKS, WALLS, colour_for
from bench.frontend.frames import CameraFrame

APPLICATION_ID = "vslam-bench"
TIMELINE = "step"
SIGMA = 2.0  # covariance ellipses are drawn at this many standard deviations
ELLIPSE_VERTICES = 24
ELLIPSE_BUDGET = 150_000  # landmark ellipses per recording by default: ~30 MB
PATH_BUDGET = 2_000_000  # points of one track's growing path per recording: ~24 MB
PATH_POINTS = 5_000  # points of one logged path at most (a longer one is thinned evenly)
COLUMN_ROWS = 10_000  # rows of one per-step column sent at once (Rerun converts a call whole)
PART_POINTS = 100_000  # path points sent at once (each call is a chunk of its own in the file)
POSE_ELLIPSES = 20_000  # pose ellipses of one track at most (a longer run's at every s-th step): ~12 MB

EYE_DISTANCE = 1.1  # the top-down eye's height above the map, in map extents (fits a 55 degree view)
_RESERVED = frozenset({"truth", "landmarks", "walls"})
_GRID_COLOUR = (200, 200, 200)
_PLAN_COLOUR = (0, 170, 170)
_POLARITY_COLOURS = np.array([(0, 255, 255), (255, 0, 255)], dtype=np.uint8)  # dark, bright
RIGHT_PAIR = (40, 180, 60)  # an association stage's pair whose detection is of the landmark's true identity
WRONG_PAIR = (230, 30, 30)  # one whose detection is of another landmark, or clutter
_GRID_DEPTH = 0.02  # the occupied plan cells lie this far (m) below the floor, under the paths
_POINT = rr.Radius.ui_points(4.0)
_LINE = rr.Radius.ui_points(1.5)

Snapshot = Mapping[int, tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True, eq=False)
class EstimatorTrack:
    """What one estimator produced: poses (N, 3) for steps 0..N-1 (N < T+1 when it stopped
    early), pose_covs (N, 3, 3) or None, landmark_snapshots {step: {id: (mean(2,), cov(2,2))}}
    at a few steps (e.g. every 25 and the last), failed: why it failed, or None; associations
    (K, 6) the pairs of an association stage, or None: step, detection x, y, landmark x, y, and 1
    where the pair is right, 0 where it is wrong (`bench.core.association.Scoring.links`)."""

    name: str
    poses: np.ndarray
    pose_covs: np.ndarray | None = None
    landmark_snapshots: Mapping[int, Snapshot] | None = None
    failed: str | None = None
    associations: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not self.name or self.name in _RESERVED:
            raise ValueError(f"estimator name {self.name!r} is empty or reserved ({sorted(_RESERVED)})")
        poses = checked_array(self.poses, (None, 3), f"{self.name}: poses")
        object.__setattr__(self, "poses", poses)
        if self.pose_covs is not None:
            covs = checked_array(self.pose_covs, (len(poses), 3, 3), f"{self.name}: pose_covs")
            object.__setattr__(self, "pose_covs", covs)
        if self.associations is not None:
            links = checked_array(self.associations, (None, 6), f"{self.name}: associations")
            steps = links[:, 0]
            if len(links) and not (np.all(np.diff(steps) >= 0) and 0 <= steps[0] and steps[-1] < max(len(poses), 1)):
                raise ValueError(f"{self.name}: associations must come in step order, within 0..{len(poses) - 1}")
            object.__setattr__(self, "associations", links)
        for step in self.landmark_snapshots or {}:
            if not 0 <= step < max(len(poses), 1):
                raise ValueError(f"{self.name}: landmark snapshot at step {step} is outside 0..{len(poses) - 1}")


@dataclass(frozen=True, eq=False)
class PlanLayer:
    """An A* plan on an occupancy grid: occupied[row, col] with rows along y and columns along
    x, cell (0, 0) having its lower-left corner at origin, cells resolution metres square (the
    convention of planners.OccupancyGrid); path (K, 2) the planned way points in metres."""

    occupied: np.ndarray
    resolution: float
    origin: tuple[float, float]
    path: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "occupied", checked_array(self.occupied, (None, None), "plan: occupied", bool))
        object.__setattr__(self, "path", checked_array(self.path, (None, 2), "plan: path"))
        checked_array(self.origin, (2,), "plan: origin")
        if not (np.isfinite(self.resolution) and self.resolution > 0):
            raise ValueError(f"plan: resolution must be a positive number of metres, got {self.resolution!r}")


def ellipse_polygons(means: np.ndarray, covs: np.ndarray, sigma: float = SIGMA,
                     vertices: int = ELLIPSE_VERTICES) -> np.ndarray:
    """(N, vertices + 1, 2) closed polygons of the sigma-contours of N 2-D Gaussians."""
    values, vectors = np.linalg.eigh(covs)
    radii = sigma * np.sqrt(np.clip(values, 0.0, None))
    angle = np.linspace(0.0, 2.0 * np.pi, vertices + 1)
    circle = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    return means[:, None, :] + np.einsum("nvk,njk->nvj", circle[None] * radii[:, None, :], vectors)


def cell_centres(occupied: np.ndarray, resolution: float, origin: tuple[float, float]) -> np.ndarray:
    """(M, 2) world centres of the occupied cells of a grid (rows along y, columns along x)."""
    rows, cols = np.nonzero(occupied)
    return np.asarray(origin) + resolution * (np.stack([cols, rows], axis=1) + 0.5)


def path_steps(n: int, every: int, budget: int = PATH_BUDGET, points: int = PATH_POINTS) -> np.ndarray:
    """The steps at which a growing path of n poses is re-logged: every `every`, or every s-th for
    the smallest s above it that keeps the points logged (each path thinned to `points`, see
    `path_so_far`) within `budget`, and the last. Without the budget the points grow with the
    square of the steps (a 20,000-step path re-logged every 10 steps is 20 million points)."""
    if n == 0:
        return np.zeros(0, dtype=int)
    stride = max(every, -(-n * min((n + 1) // 2, points) // budget))
    return np.unique(np.append(np.arange(0, n, stride), n - 1))


def path_so_far(xyz: np.ndarray, k: int, points: int = PATH_POINTS) -> np.ndarray:
    """The path up to step k, thinned evenly to at most `points` points (every one while it is
    shorter), its first and last kept."""
    stride = -(-(k + 1) // points)
    return xyz[np.unique(np.append(np.arange(0, k + 1, stride), k))]


def on_floor(xy: np.ndarray, z: float = 0.0) -> np.ndarray:
    """(..., 3) points of the map's 3-D frame from (..., 2) plan points: x, y kept, z = z."""
    return np.concatenate([xy, np.full((*xy.shape[:-1], 1), z, dtype=xy.dtype)], axis=-1)


def top_down_eye(xy: np.ndarray) -> rrb.EyeControls3D | None:
    """An eye straight above the centre of the (N, 2) points, looking down with +y up the
    screen (so x runs to the right), high enough to see them all; None when there are none."""
    if not len(xy):
        return None
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    cx, cy = (lo + hi) / 2
    height = EYE_DISTANCE * max(float(np.max(hi - lo)), 1.0)
    return rrb.EyeControls3D(position=(cx, cy, height), look_target=(cx, cy, 0.0), eye_up=(0.0, 1.0, 0.0))


def arrow_length(positions: Sequence[np.ndarray]) -> float:
    """A heading-arrow length that reads well at the scale of the map: 2 % of its extent."""
    xy = np.concatenate([p for p in positions if len(p)] or [np.zeros((1, 2))])
    return max(0.02 * float(np.ptp(xy, axis=0).max()), 0.05)


def blueprint(eye: rrb.EyeControls3D | None = None) -> rrb.Blueprint:
    """The default layout: the map (world and plan, a 3-D view seen from eye, e.g.
    top_down_eye) with the error plot below it, and the image pipeline (raw, light mask,
    filtered with detections) beside it, plus the event log."""
    camera = [
        rrb.Spatial2DView(name="raw image", origin="camera", contents="$origin/raw"),
        rrb.Spatial2DView(name="light mask", origin="camera", contents="$origin/mask"),
        rrb.Spatial2DView(name="filtered + detections", origin="camera",
                          contents=["$origin/filtered", "$origin/detections"]),
        rrb.TextLogView(name="events", origin="/"),
    ]
    world = [
        rrb.Spatial3DView(name="map", origin="/", contents=["/world/**", "/plan/**"], eye_controls=eye),
        rrb.TimeSeriesView(name="position error [m]", origin="errors"),
    ]
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Vertical(*world, row_shares=[3, 1]), rrb.Vertical(*camera), column_shares=[2, 1]),
    )


def _steps(values: Iterable[int]) -> list[rr.TimeColumn]:
    return [rr.TimeColumn(TIMELINE, sequence=np.asarray(list(values), dtype=np.int64))]


def _colours(colour: tuple[int, int, int], n: int) -> np.ndarray:
    return np.tile(np.array(colour, dtype=np.uint8), (n, 1))


@dataclass(frozen=True)
class _Density:
    """How much of the run goes into the file: heading-arrow length (m), the path re-logging
    stride (steps) and the number of landmark ellipses each estimator may log."""

    arrow: float
    path_every: int
    ellipses_per_track: int


def _send_track(rec: rr.RecordingStream, pose_entity: str, path_entity: str, poses: np.ndarray,
                colour: tuple[int, int, int], density: _Density) -> None:
    """Per-step pose (dot + heading arrow) and the path so far, re-logged every path_every steps
    (less often on a long run: `path_steps`)."""
    n = len(poses)
    if n == 0:
        return
    xyz = on_floor(poses[:, :2])
    heading = on_floor(density.arrow * np.stack([np.cos(poses[:, 2]), np.sin(poses[:, 2])], axis=1))
    _send_in_parts(rec, pose_entity, np.arange(n), COLUMN_ROWS, lambda at: [
        *rr.Points3D.columns(positions=xyz[at], colors=_colours(colour, len(at)), radii=np.full(len(at), _POINT)),
        *rr.Arrows3D.columns(origins=xyz[at], vectors=heading[at], colors=_colours(colour, len(at)),
                             radii=np.full(len(at), _LINE)),
    ])
    at = path_steps(n, density.path_every)
    per_call = max(1, PART_POINTS // min(n, PATH_POINTS))  # paths of about PART_POINTS points per call
    _send_in_parts(rec, path_entity, at, per_call, lambda part: rr.LineStrips3D.columns(
        strips=[path_so_far(xyz, k) for k in part], colors=_colours(colour, len(part)), radii=np.full(len(part), _LINE)))


def _send_in_parts(rec: rr.RecordingStream, entity: str, steps: np.ndarray, rows: int,
                   columns: Callable[[np.ndarray], Any]) -> None:
    """send_columns of `columns(part)` for the steps in parts of `rows`: Rerun converts each call
    whole, so one call for a long run would hold all of it twice."""
    for start in range(0, len(steps), rows):
        part = steps[start:start + rows]
        rec.send_columns(entity, _steps(part), columns(part))


def _snapshot_arrays(name: str, step: int, snapshot: Snapshot) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(n, 2) means, (n, 2, 2) covariances and labels of one snapshot, in id order."""
    ids = sorted(snapshot)
    where = f"{name}: landmark snapshot at step {step}"
    try:
        means = np.array([snapshot[i][0] for i in ids], dtype=float).reshape(len(ids), 2)
        covs = np.array([snapshot[i][1] for i in ids], dtype=float).reshape(len(ids), 2, 2)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{where}: every landmark needs a (2,) mean and a (2, 2) cov ({err})") from None
    bad = ~(np.isfinite(means).all(axis=1) & np.isfinite(covs).all(axis=(1, 2)))
    if bad.any():
        raise ValueError(f"{where}: landmark {ids[int(np.argmax(bad))]} is not finite")
    return means, covs, [str(i) for i in ids]


def thinned(steps: Sequence[int], counts: Sequence[int], budget: int) -> list[int]:
    """Every s-th of the (sorted) steps plus the last, s the smallest stride that keeps the sum
    of their counts within budget (give or take the last step's count)."""
    stride = max(1, -(-int(sum(counts)) // max(budget, 1)))
    return sorted({*steps[::stride], steps[-1]}) if steps else []


def _send_landmarks(rec: rr.RecordingStream, base: str, track: EstimatorTrack, colour: tuple[int, int, int],
                    ellipse_budget: int) -> None:
    """Landmark estimates at every snapshot step and their covariance ellipses at as many of
    them as ellipse_budget allows (ellipses are ~200 bytes each); one call per entity."""
    snapshots = track.landmark_snapshots or {}
    if not snapshots:
        return
    steps = sorted(snapshots)
    means, covs, labels = zip(*(_snapshot_arrays(track.name, k, snapshots[k]) for k in steps))
    counts = [len(m) for m in means]
    n = sum(counts)
    rec.send_columns(f"{base}/landmarks", _steps(steps), rr.Points3D.columns(
        positions=on_floor(np.concatenate(means)), colors=_colours(colour, n), labels=[x for ls in labels for x in ls],
        radii=np.full(n, _POINT)).partition(counts))
    keep = set(thinned(steps, counts, ellipse_budget))
    kept = [i for i, k in enumerate(steps) if k in keep]
    polygons = on_floor(ellipse_polygons(np.concatenate([means[i] for i in kept]),
                                         np.concatenate([covs[i] for i in kept])))
    rec.send_columns(f"{base}/ellipses", _steps(steps[i] for i in kept), rr.LineStrips3D.columns(
        strips=polygons, colors=_colours(colour, len(polygons)), radii=np.full(len(polygons), _LINE),
    ).partition([counts[i] for i in kept]))


def _send_estimator(rec: rr.RecordingStream, track: EstimatorTrack, truth: np.ndarray | None,
                    density: _Density) -> None:
    """Everything one estimator produced, under world/<name>, and its error under errors/<name>."""
    part = rr.escape_entity_path_part(track.name)
    base = f"world/{part}"
    colour = colour_for(track.name)
    if track.failed is not None:
        rec.log(base, rr.TextLog(f"{track.name} failed: {track.failed}", level=rr.TextLogLevel.ERROR), static=True)
    _send_track(rec, f"{base}/pose", f"{base}/path", track.poses, colour, density)
    n = len(track.poses)
    if track.pose_covs is not None and n:
        at = np.asarray(thinned(range(n), [1] * n, POSE_ELLIPSES))
        _send_in_parts(rec, f"{base}/pose/ellipse", at, COLUMN_ROWS, lambda part: rr.LineStrips3D.columns(
            strips=on_floor(ellipse_polygons(track.poses[part, :2], track.pose_covs[part, :2, :2])),
            colors=_colours(colour, len(part)), radii=np.full(len(part), _LINE)))
    _send_landmarks(rec, base, track, colour, density.ellipses_per_track)
    if track.associations is not None and len(track.associations):
        _send_associations(rec, f"{base}/associations", track.associations)
    m = 0 if truth is None else min(n, len(truth))
    if m:
        error = np.hypot(*(track.poses[:m, :2] - truth[:m, :2]).T)
        _send_in_parts(rec, f"errors/{part}", np.arange(m), COLUMN_ROWS, lambda at: rr.Scalars.columns(scalars=error[at]))
        rec.log(f"errors/{part}", rr.SeriesLines(colors=colour, names=track.name), static=True)


def _send_associations(rec: rr.RecordingStream, entity: str, links: np.ndarray) -> None:
    """Each step's pairs as lines from the detection to its landmark, the right ones in
    RIGHT_PAIR's colour, the wrong ones in WRONG_PAIR's; one call per COLUMN_ROWS steps."""
    steps, starts, counts = np.unique(links[:, 0].astype(np.int64), return_index=True, return_counts=True)
    strips = on_floor(links[:, 1:5].reshape(-1, 2)).reshape(-1, 2, 3)
    colours = np.where(links[:, 5:6] > 0, np.array(RIGHT_PAIR), np.array(WRONG_PAIR)).astype(np.uint8)
    for a in range(0, len(steps), COLUMN_ROWS):
        part = slice(a, a + COLUMN_ROWS)
        rows = slice(starts[a], starts[a] + counts[part].sum())
        lines = rr.LineStrips3D.columns(strips=strips[rows], colors=colours[rows], radii=np.full(rows.stop - rows.start, _LINE))
        rec.send_columns(entity, _steps(steps[part]), lines.partition(counts[part]))


def _encoded(image: np.ndarray, ext: str, params: list[int]) -> rr.EncodedImage:
    bgr = cv2.cvtColor(image, cv2.COLOR_RGB2BGR) if image.ndim == 3 else image
    ok, data = cv2.imencode(ext, bgr, params)
    if not ok:
        raise ValueError(f"could not encode an image of shape {image.shape} as {ext}")
    return rr.EncodedImage(contents=data.tobytes(), media_type="image/jpeg" if ext == ".jpg" else "image/png")


def _log_frame(rec: rr.RecordingStream, frame: CameraFrame, jpeg_quality: int) -> None:
    jpeg = [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality]
    rec.set_time(TIMELINE, sequence=frame.step)
    rec.log("camera/raw", _encoded(frame.raw, ".jpg", jpeg))
    rec.log("camera/mask", _encoded(frame.mask.astype(np.uint8) * 255, ".png", [cv2.IMWRITE_PNG_COMPRESSION, 3]))
    rec.log("camera/filtered", _encoded(frame.filtered, ".jpg", jpeg))
    r = frame.detection_radii
    rec.log("camera/detections", rr.Ellipses2D(
        centers=frame.detections_px, half_sizes=np.stack([r, r], axis=1),
        colors=_POLARITY_COLOURS[frame.polarity.astype(int)], line_radii=_LINE))


@dataclass(frozen=True)
class _Static:
    """The checked static layers: wall segments (M, 2, 2), truth landmark ids and (K, 2)
    positions, the plan's occupied cell centres (C, 2) and the plan itself."""

    walls: np.ndarray | None
    landmark_ids: list[int]
    landmarks: np.ndarray
    plan: PlanLayer | None
    cells: np.ndarray

    @classmethod
    def checked(cls, landmarks_truth: Mapping[int, np.ndarray] | None, walls: np.ndarray | None,
                plan: PlanLayer | None) -> _Static:
        segs = None if walls is None else checked_array(walls, (None, 2, 2), "walls")
        ids = sorted(landmarks_truth or {})
        xy = np.array([checked_array(landmarks_truth[i], (2,), f"landmarks_truth[{i}]") for i in ids]).reshape(-1, 2)
        cells = np.zeros((0, 2)) if plan is None else cell_centres(plan.occupied, plan.resolution, plan.origin)
        return cls(segs, ids, xy, plan, cells)

    def xy(self) -> list[np.ndarray]:
        """Every point of the static layers, as (n, 2) arrays."""
        return [np.zeros((0, 2)) if self.walls is None else self.walls.reshape(-1, 2), self.landmarks, self.cells,
                np.zeros((0, 2)) if self.plan is None else self.plan.path]


def _log_static(rec: rr.RecordingStream, layers: _Static) -> None:
    rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    if layers.walls is not None:
        rec.log("world/walls", rr.LineStrips3D(on_floor(layers.walls), colors=WALLS, radii=_LINE),
                static=True)
    if layers.landmark_ids:
        rec.log("world/landmarks", rr.Points3D(on_floor(layers.landmarks), labels=[str(i) for i in layers.landmark_ids],
                                               colors=LANDMARKS, radii=_POINT), static=True)
    plan = layers.plan
    if plan is not None:
        half = np.tile([plan.resolution / 2, plan.resolution / 2, 0.0], (len(layers.cells), 1))
        rec.log("plan/grid", rr.Boxes3D(centers=on_floor(layers.cells, -_GRID_DEPTH), half_sizes=half,
                                        colors=_GRID_COLOUR, fill_mode="solid"), static=True)
        rec.log("plan/path", rr.LineStrips3D([on_floor(plan.path)], colors=_PLAN_COLOUR,
                                             radii=rr.Radius.ui_points(2.5)), static=True)


def write_recording(
    path: str | Path,
    *,
    name: str,
    truth: np.ndarray | None,
    landmarks_truth: Mapping[int, np.ndarray] | None,
    walls: np.ndarray | None,
    tracks: Sequence[EstimatorTrack],
    frames: Iterable[CameraFrame] = (),
    plan: PlanLayer | None = None,
    frame_every: int = 5,
    jpeg_quality: int = 75,
    path_every: int = 10,
    ellipse_budget: int = ELLIPSE_BUDGET,
) -> Path:
    """Write one run as a Rerun recording at path (an .rrd: the data, then the default blueprint).

    truth (T+1, 3) or None; landmarks_truth {id: (2,)} or None; walls (M, 2, 2) segments or
    None; frames is consumed lazily and only frames whose step is a multiple of frame_every are
    kept; paths are re-logged every path_every steps (less often where their points would pass
    PATH_BUDGET); landmark ellipses are logged at as many
    snapshot steps as keep their total within ellipse_budget (~200 bytes each; the default
    bounds them to ~30 MB), landmark points at all of them. Returns the path written."""
    if frame_every < 1 or path_every < 1 or not 1 <= jpeg_quality <= 100:
        raise ValueError(f"need frame_every >= 1, path_every >= 1 and jpeg_quality in 1..100, got "
                         f"{frame_every}, {path_every}, {jpeg_quality}")
    names = [t.name for t in tracks]
    if len(set(names)) != len(names):
        raise ValueError(f"estimator names must be unique, got {names}")
    truth_arr = None if truth is None else checked_array(truth, (None, 3), "truth")
    layers = _Static.checked(landmarks_truth, walls, plan)
    tracks_xy = [t.poses[:, :2] for t in tracks] + ([] if truth_arr is None else [truth_arr[:, :2]])
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(APPLICATION_ID)
    rec.save(out)
    try:
        rec.send_recording_name(name)
        _log_static(rec, layers)
        density = _Density(arrow_length(tracks_xy), path_every, ellipse_budget // max(len(tracks), 1))
        if truth_arr is not None:
            _send_track(rec, "world/truth", "world/truth/path", truth_arr, colour_for("truth"), density)
        for track in tracks:
            _send_estimator(rec, track, truth_arr, density)
        for frame in frames:
            if frame.step % frame_every == 0:
                _log_frame(rec, frame, jpeg_quality)
        # The layout goes last, so that the head of the file (`rerun rrd print ... | head`) is
        # data; flushed first, since the logged data waits in Rerun's batcher while the
        # blueprint goes straight to the file. As save(default_blueprint=...) would: the
        # default layout, active until the user edits it.
        rec.flush()
        rec.send_blueprint(blueprint(top_down_eye(np.concatenate([*tracks_xy, *layers.xy()]))),
                           make_active=False, make_default=True)
    except BaseException:
        rec.disconnect()
        out.unlink(missing_ok=True)  # no half-written recording is left behind
        raise
    rec.disconnect()  # flushes and closes the file
    return out


def tracks_of(benchmark: Benchmark) -> list[EstimatorTrack]:
    """Every run of a benchmark as a track (the covariance of each pose of its trajectory where
    there is one: a smoother's final marginals, a filter's poses as recorded at every step; its
    final landmarks; an association stage's pairs; a failed run as an empty track saying why)."""
    out = []
    for r in benchmark.results:
        if r.ok:
            every_step = r.pose_covariances if r.pose_steps is None else None
            covariances = r.final_covariances if r.final_covariances is not None else every_step
            out.append(EstimatorTrack(r.name, r.trajectory, covariances, {r.n_steps: r.landmarks}, None,
                                      r.association_links))
        else:
            out.append(EstimatorTrack(r.name, np.zeros((0, 3)), None, None, r.error))
    return out

