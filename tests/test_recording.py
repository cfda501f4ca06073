"""Rerun recordings: written with bench.recordings.rerun, read back with Rerun's own chunk reader."""

from __future__ import annotations

import os
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("RERUN_ANALYTICS", "0")

import rerun.chunk as rc  # noqa: E402

from bench.core.style import LANDMARKS, WALLS, colour_for  # noqa: E402
from bench.recordings import rerun as recording  # noqa: E402
from bench.recordings.rerun import (  # noqa: E402
    CameraFrame,
    EstimatorTrack,
    PlanLayer,
    cell_centres,
    ellipse_polygons,
    path_so_far,
    path_steps,
    thinned,
    write_recording,
)

T = 30
FAILED_AT = 10
SNAPSHOT_STEPS = (0, 25, 30)


def _poses(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.cumsum(rng.normal(0.0, 0.2, (n, 3)), axis=0)


def _snapshots(rng: np.random.Generator) -> dict[int, dict[int, tuple[np.ndarray, np.ndarray]]]:
    out = {}
    for k in SNAPSHOT_STEPS:
        ids = range(1, 2 + k // 10)
        out[k] = {i: (rng.normal(size=2), np.diag(rng.uniform(0.01, 0.1, 2))) for i in ids}
    return out


def _frames(rng: np.random.Generator):
    for k in range(T + 1):
        raw = rng.integers(0, 256, (24, 32, 3), dtype=np.uint8)
        yield CameraFrame(k, raw, raw[..., 0] > 200, raw // 2, rng.uniform(0, 24, (2, 2)),
                          np.array([2.0, 3.0]), np.array([True, False]))


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> dict:
    rng = np.random.default_rng(7)
    truth = _poses(rng, T + 1)
    ekf = EstimatorTrack("ekf", truth + rng.normal(0, 0.05, truth.shape),
                         np.tile(np.diag([0.04, 0.02, 0.01]), (T + 1, 1, 1)), _snapshots(rng))
    ckf = EstimatorTrack("ckf", truth[:FAILED_AT], None, None, failed="covariance not positive definite")
    plan = PlanLayer(rng.random((8, 12)) < 0.2, 0.5, (-1.0, -2.0), np.array([[0.0, 0.0], [1.0, 2.0], [3.0, 2.5]]))
    path = write_recording(
        tmp_path_factory.mktemp("rrd") / "run.rrd", name="unit test run", truth=truth,
        landmarks_truth={i: rng.normal(size=2) for i in range(1, 6)},
        walls=np.array([[[0.0, 0.0], [5.0, 0.0]], [[5.0, 0.0], [5.0, 4.0]]]),
        tracks=[ekf, ckf], frames=_frames(rng), plan=plan, frame_every=5)
    return {"path": path, "truth": truth, "ekf": ekf, "ckf": ckf}


def _rows(path: Path) -> tuple[dict[str, int], dict[str, list[dict]], set[str]]:
    """Rows on the step timeline per entity, each entity's chunks as Python dicts, and the
    entities holding static data."""
    rows: dict[str, int] = defaultdict(int)
    chunks: dict[str, list[dict]] = defaultdict(list)
    static: set[str] = set()
    for chunk in rc.RrdReader(path).stream():
        entity = chunk.entity_path.lstrip("/")
        chunks[entity].append(chunk.to_record_batch().to_pydict())
        if chunk.is_static:
            static.add(entity)
        elif "step" in chunk.timeline_names:
            rows[entity] += chunk.num_rows
    return rows, chunks, static


def _floor(xy: np.ndarray) -> np.ndarray:
    """(n, 2) plan points as the recording's 3-D points on the floor (z = 0)."""
    return np.column_stack([xy, np.zeros(len(xy))])


def _rgb(packed: int) -> tuple[int, int, int]:
    """A colour component as Rerun stores it (0xRRGGBBAA) as RGB 0-255."""
    return (packed >> 24) & 255, (packed >> 16) & 255, (packed >> 8) & 255


def _column(chunks: list[dict], name: str) -> list:
    """One component column over an entity's chunks, sorted by step when it has one."""
    pairs = [(s, v) for c in chunks if name in c for s, v in zip(c.get("step", [0] * len(c[name])), c[name])]
    return [v for _, v in sorted(pairs, key=lambda p: p[0])]


def test_every_entity_of_the_layout_is_in_the_file(run):
    paths = {p.lstrip("/") for p in rc.RrdReader(run["path"]).store().schema().entity_paths()}
    expected = {
        "world/walls", "world/truth", "world/truth/path", "world/landmarks",
        "world/ekf/pose", "world/ekf/pose/ellipse", "world/ekf/path", "world/ekf/landmarks", "world/ekf/ellipses",
        "world/ckf", "world/ckf/pose", "world/ckf/path",
        "camera/raw", "camera/mask", "camera/filtered", "camera/detections",
        "plan/grid", "plan/path", "errors/ekf", "errors/ckf",
    }
    assert expected <= paths, f"missing: {sorted(expected - paths)}"
    assert "world/ckf/landmarks" not in paths  # it logged none


def test_per_step_entities_have_one_row_per_step(run):
    rows, chunks, _ = _rows(run["path"])
    assert rows["world/truth"] == T + 1
    assert rows["world/ekf/pose"] == T + 1
    assert rows["world/ekf/pose/ellipse"] == T + 1
    assert rows["world/ckf/pose"] == FAILED_AT
    assert rows["errors/ekf"] == T + 1
    assert _column(chunks["world/ekf/pose"], "step") == list(range(T + 1))
    frames = list(range(0, T + 1, 5))
    for entity in ("camera/raw", "camera/mask", "camera/filtered", "camera/detections"):
        assert rows[entity] == len(frames), entity
    assert _column(chunks["camera/raw"], "step") == frames
    assert _column(chunks["world/ekf/path"], "step") == [0, 10, 20, 30]  # every 10 steps and the last
    assert _column(chunks["world/ckf/path"], "step") == [0, FAILED_AT - 1]
    assert rows["world/ekf/landmarks"] == len(SNAPSHOT_STEPS)


def test_logged_values_are_the_given_ones(run):
    _, chunks, _ = _rows(run["path"])
    ekf = run["ekf"]
    positions = np.array(_column(chunks["world/ekf/pose"], "Points3D:positions"))[:, 0]
    np.testing.assert_allclose(positions, _floor(ekf.poses[:, :2]), atol=1e-5)
    last_path = np.array(_column(chunks["world/ekf/path"], "LineStrips3D:strips")[-1][0])
    np.testing.assert_allclose(last_path, _floor(ekf.poses[:, :2]), atol=1e-5)
    for k, labels, points in zip(SNAPSHOT_STEPS, _column(chunks["world/ekf/landmarks"], "Points3D:labels"),
                                 _column(chunks["world/ekf/landmarks"], "Points3D:positions")):
        snapshot = ekf.landmark_snapshots[k]
        assert labels == [str(i) for i in sorted(snapshot)]
        np.testing.assert_allclose(points, _floor(np.array([snapshot[i][0] for i in sorted(snapshot)])), atol=1e-5)
    errors = np.array(_column(chunks["errors/ekf"], "Scalars:scalars"))[:, 0]
    np.testing.assert_allclose(errors, np.hypot(*(ekf.poses[:, :2] - run["truth"][:, :2]).T), atol=1e-9)
    jpeg = bytes(_column(chunks["camera/raw"], "EncodedImage:blob")[0][0])
    assert jpeg[:2] == b"\xff\xd8"  # JPEG start-of-image marker


def test_failed_estimator_is_logged_as_an_error(run):
    _, chunks, static = _rows(run["path"])
    assert "world/ckf" in static
    (text,) = _column(chunks["world/ckf"], "TextLog:text")
    assert "ckf failed" in text[0] and "positive definite" in text[0]
    assert _column(chunks["world/ckf"], "TextLog:level") == [["ERROR"]]


def test_blueprint_is_stored_with_map_camera_and_plot_views(run):
    reader = rc.RrdReader(run["path"])
    (store,) = reader.blueprints()
    views = defaultdict(list)
    for chunk in reader.stream(store=store):
        data = chunk.to_record_batch().to_pydict()
        for key in ("ViewBlueprint:class_identifier", "ViewBlueprint:space_origin", "ViewContents:query"):
            views[key] += [v for row in data.get(key, []) for v in row]
    assert sorted(views["ViewBlueprint:class_identifier"]) == ["2D", "2D", "2D", "3D", "TextLog", "TimeSeries"]
    assert views["ViewBlueprint:space_origin"].count("camera") == 3  # the images stay 2-D
    assert {"/world/**", "/plan/**", "$origin/detections"} <= set(views["ViewContents:query"])


def _map_view(path: Path) -> tuple[dict, dict]:
    """The blueprint's 3-D view (its ViewBlueprint and ViewContents rows) and its eye."""
    reader = rc.RrdReader(path)
    (store,) = reader.blueprints()
    entities = {c.entity_path: c.to_record_batch().to_pydict() for c in reader.stream(store=store)}
    (view,) = [e for e, d in entities.items() if d.get("ViewBlueprint:class_identifier") == [["3D"]]]
    return entities[view] | entities[f"{view}/ViewContents"], entities[f"{view}/EyeControls3D"]


def test_the_map_is_3d_on_the_floor_in_a_z_up_frame_seen_from_above(run):
    _, chunks, static = _rows(run["path"])
    assert "" in static and _column(chunks[""], "ViewCoordinates:xyz") == [[[3, 5, 1]]]  # x right, y forward, z up
    truth_path = np.array(_column(chunks["world/truth/path"], "LineStrips3D:strips")[-1][0])
    np.testing.assert_allclose(truth_path, _floor(run["truth"][:, :2]), atol=1e-5)  # x, y as logged: not mirrored
    (walls,) = _column(chunks["world/walls"], "LineStrips3D:strips")
    np.testing.assert_allclose(walls, [[[0, 0, 0], [5, 0, 0]], [[5, 0, 0], [5, 4, 0]]])
    (landmarks,) = _column(chunks["world/landmarks"], "Points3D:positions")
    assert np.allclose(np.array(landmarks)[:, 2], 0.0)
    for entity, component in (("world/ekf/pose/ellipse", "LineStrips3D:strips"), ("world/ekf/ellipses",
                              "LineStrips3D:strips"), ("plan/path", "LineStrips3D:strips")):
        strips = [np.array(s) for row in _column(chunks[entity], component) for s in row]
        assert all(s.shape[1] == 3 and np.allclose(s[:, 2], 0.0) for s in strips), entity
    (cells,) = _column(chunks["plan/grid"], "Boxes3D:centers")
    assert np.all(np.array(cells)[:, 2] < 0)  # just under the floor, so paths over them stay visible
    archetypes = {c.split(":")[0] for e, cs in chunks.items() if e.startswith(("world", "plan")) for d in cs
                  for c in d if ":" in c}
    assert archetypes == {"Points3D", "Arrows3D", "LineStrips3D", "Boxes3D", "TextLog"}  # nothing 2-D
    view, eye = _map_view(run["path"])
    assert view["ViewBlueprint:space_origin"] == [["/"]] and view["ViewContents:query"] == [["/world/**", "/plan/**"]]
    ((position,),), ((target,),), ((up,),) = (eye[f"EyeControls3D:{k}"] for k in ("position", "look_target", "eye_up"))
    assert position[:2] == pytest.approx(target[:2]) and target[2] == 0 and position[2] > 0  # straight down
    assert up == [0.0, 1.0, 0.0]  # +y up the screen, so +x to the right: a right-handed plan, not mirrored


def test_recordings_use_the_shared_colours(run):
    _, chunks, _ = _rows(run["path"])
    for name in ("truth", "ekf", "ckf"):
        entity = f"world/{name}/path"
        assert {_rgb(c) for row in _column(chunks[entity], "LineStrips3D:colors") for c in row} == {
            colour_for(name)}, entity
    (series,) = _column(chunks["errors/ekf"], "SeriesLines:colors")
    assert _rgb(series[0]) == colour_for("ekf")
    for entity, archetype, colour in (("world/walls", "LineStrips3D", WALLS), ("world/landmarks", "Points3D", LANDMARKS)):
        assert [[_rgb(c) for c in row] for row in _column(chunks[entity], f"{archetype}:colors")] == [[colour]]


def test_ellipse_budget_thins_snapshot_steps_but_keeps_the_last(tmp_path):
    rng = np.random.default_rng(3)
    snapshots = {k: {i: (rng.normal(size=2), 0.01 * np.eye(2)) for i in range(10)} for k in range(0, 41, 5)}
    track = EstimatorTrack("ekf", _poses(rng, 41), None, snapshots)
    path = write_recording(tmp_path / "thin.rrd", name="thin", truth=None, landmarks_truth=None, walls=None,
                           tracks=[track], ellipse_budget=30)
    rows, chunks, _ = _rows(path)
    assert rows["world/ekf/landmarks"] == 9
    steps = _column(chunks["world/ekf/ellipses"], "step")
    assert steps[-1] == 40 and len(steps) < 9
    assert "world/truth" not in rows


def test_a_long_run_is_sent_in_parts_with_every_pose_and_its_pose_ellipses_thinned(tmp_path, monkeypatch):
    """What bounds a long run's recording: per-step columns sent COLUMN_ROWS at a time (Rerun
    converts each call whole), at most POSE_ELLIPSES pose ellipses; here both made small."""
    monkeypatch.setattr(recording, "COLUMN_ROWS", 7)
    monkeypatch.setattr(recording, "POSE_ELLIPSES", 8)
    rng = np.random.default_rng(5)
    truth = _poses(rng, T + 1)
    ekf = EstimatorTrack("ekf", truth + 0.1, np.tile(np.diag([0.04, 0.02, 0.01]), (T + 1, 1, 1)), None)
    path = write_recording(tmp_path / "parts.rrd", name="parts", truth=truth, landmarks_truth=None, walls=None,
                           tracks=[ekf])
    rows, chunks, _ = _rows(path)
    assert rows["world/ekf/pose"] == rows["errors/ekf"] == T + 1 and len(chunks["world/ekf/pose"]) >= 5
    assert _column(chunks["world/ekf/pose"], "step") == list(range(T + 1))
    positions = np.array(_column(chunks["world/ekf/pose"], "Points3D:positions"))[:, 0]
    np.testing.assert_allclose(positions, _floor(ekf.poses[:, :2]), atol=1e-5)
    assert _column(chunks["world/ekf/pose/ellipse"], "step") == [*range(0, T + 1, 4), T]  # every 4th and the last
    assert _column(chunks["world/ekf/path"], "step") == [0, 10, 20, 30]
    np.testing.assert_allclose(np.array(_column(chunks["world/ekf/path"], "LineStrips3D:strips")[-1][0]),
                               _floor(ekf.poses[:, :2]), atol=1e-5)


def test_a_long_paths_points_stay_within_the_budget_and_a_short_one_is_every_10th_step():
    np.testing.assert_array_equal(path_steps(2001, 10), [*range(0, 2001, 10)])  # the building: as it was
    for n in (20_000, 200_000, 2_000_000):
        at = path_steps(n, 10, budget=100_000, points=500)
        assert at[0] == 0 and at[-1] == n - 1
        assert sum(min(k + 1, 500) for k in at) <= 100_000 + 500  # the last path may pass it by one
    xyz = np.arange(30.0)[:, None] * np.ones(3)
    thin = path_so_far(xyz, 20, points=6)
    assert len(thin) <= 7 and thin[0, 0] == 0 and thin[-1, 0] == 20 and np.all(np.diff(thin[:, 0]) > 0)
    np.testing.assert_array_equal(path_so_far(xyz, 4, points=6), xyz[:5])


def test_ellipse_polygons_lie_on_the_sigma_contour():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(5, 2, 2))
    covs = a @ a.transpose(0, 2, 1) + 0.1 * np.eye(2)
    means = rng.normal(size=(5, 2))
    poly = ellipse_polygons(means, covs, sigma=2.0, vertices=24)
    assert poly.shape == (5, 25, 2)
    np.testing.assert_allclose(poly[:, 0], poly[:, -1])
    d = poly - means[:, None]
    mahalanobis = np.einsum("nvi,nij,nvj->nv", d, np.linalg.inv(covs), d)
    np.testing.assert_allclose(mahalanobis, 4.0, rtol=1e-9)


def test_thinned_keeps_within_budget_plus_the_last():
    steps, counts = list(range(0, 100, 10)), [5] * 10
    assert thinned(steps, counts, 1000) == steps
    kept = thinned(steps, counts, 20)
    assert kept[-1] == 90 and 5 * len(kept) <= 20 + 5
    assert thinned([], [], 10) == []


def test_cell_centres_follow_the_occupancy_grid_convention():
    occupied = np.zeros((3, 4), bool)
    occupied[1, 2] = True  # row 1 is along y, column 2 along x
    np.testing.assert_allclose(cell_centres(occupied, 0.5, (10.0, 20.0)), [[11.25, 20.75]])


def test_bad_inputs_name_what_is_wrong(tmp_path):
    raw = np.zeros((4, 6, 3), np.uint8)
    with pytest.raises(ValueError, match=r"step 3: mask must have shape \(4x6\)"):
        CameraFrame(3, raw, np.zeros((4, 5), bool), raw, np.zeros((0, 2)), np.zeros(0), np.zeros(0, bool))
    with pytest.raises(ValueError, match="ekf: pose_covs"):
        EstimatorTrack("ekf", np.zeros((3, 3)), np.zeros((2, 3, 3)))
    with pytest.raises(ValueError, match="reserved"):
        EstimatorTrack("truth", np.zeros((3, 3)))
    track = EstimatorTrack("ekf", np.zeros((3, 3)), None, {2: {7: (np.array([np.nan, 0.0]), np.eye(2))}})
    with pytest.raises(ValueError, match="ekf: landmark snapshot at step 2: landmark 7 is not finite"):
        write_recording(tmp_path / "bad.rrd", name="bad", truth=None, landmarks_truth=None, walls=None,
                        tracks=[track])
    assert not (tmp_path / "bad.rrd").exists()
    with pytest.raises(ValueError, match="unique"):
        write_recording(tmp_path / "dup.rrd", name="dup", truth=None, landmarks_truth=None, walls=None,
                        tracks=[EstimatorTrack("ekf", np.zeros((1, 3)))] * 2)


def test_an_association_stages_pairs_are_lines_per_step_the_wrong_ones_in_their_own_colour(tmp_path):
    rng = np.random.default_rng(3)
    poses = _poses(rng, 6)
    links = np.array([[1, 0.0, 0.0, 0.1, 0.0, 1], [1, 1.0, 1.0, 1.0, 1.2, 0], [4, 2.0, 0.0, 2.0, 0.1, 1]])
    path = write_recording(tmp_path / "pairs.rrd", name="pairs", truth=None, landmarks_truth=None, walls=None,
                           tracks=[EstimatorTrack("ekf+jcbb", poses, associations=links)])
    rows, chunks, _ = _rows(path)
    entity = "world/ekf\\+jcbb/associations"  # the row's name, escaped as an entity path part
    assert rows[entity] == 2  # the steps with pairs
    assert _column(chunks[entity], "step") == [1, 4]
    strips = _column(chunks[entity], "LineStrips3D:strips")
    np.testing.assert_allclose(np.array(strips[0][1]), [[1.0, 1.0, 0.0], [1.0, 1.2, 0.0]], atol=1e-6)
    colours = [_rgb(c) for c in _column(chunks[entity], "LineStrips3D:colors")[0]]
    assert colours == [recording.RIGHT_PAIR, recording.WRONG_PAIR]
    with pytest.raises(ValueError, match="ekf: associations must come in step order, within 0..5"):
        EstimatorTrack("ekf", poses, associations=links[::-1])
