"""The renderer: the dichromatic split (image = diffuse + specular, the mask where the specular
term is), circles where the camera model puts them, walls hiding what lies behind them,
exposure, seeded noise, a chromatic floor, and World validation."""

from __future__ import annotations

import numpy as np
import pytest

from bench.sim.camera import DEFAULT_CAMERA as CAM
from bench.sim.render import HIGHLIGHT_LEVEL, World, demo_world, render

WORLD = demo_world(3)
POSE = np.array([5.0, 0.1, 0.05])


def _frame(light=1.0, seed=0, pose=POSE, world=WORLD, exposure=1.0):
    return render(world, pose, light, np.random.default_rng(seed), exposure=exposure)


def test_frame_types_and_shapes():
    f = _frame()
    assert f.image.shape == f.diffuse.shape == (240, 320, 3)
    assert f.image.dtype == f.diffuse.dtype == np.uint8
    assert f.highlight_mask.shape == f.floor.shape == (240, 320)
    assert f.highlight_mask.dtype == f.floor.dtype == bool
    assert not (f.highlight_mask & ~f.floor).any()  # highlights lie on the glossy floor
    assert f.landmark_px.shape == (len(f.landmark_ids), 2)


def test_without_light_the_image_is_its_diffuse_image_and_nothing_is_a_highlight():
    f = _frame(light=0.0)
    assert np.array_equal(f.image, f.diffuse)
    assert not f.highlight_mask.any()


@pytest.mark.parametrize("light", [0.5, 1.0, 2.0])
def test_specular_light_only_adds_and_marks_where_it_adds(light):
    f = _frame(light=light, pose=np.array([3.7, 0.0, 0.0]))
    gain = f.image.astype(int) - f.diffuse.astype(int)
    assert f.highlight_mask.any()
    assert gain.min() >= 0
    assert gain[f.highlight_mask].max() > HIGHLIGHT_LEVEL * 255
    assert gain[~f.highlight_mask].max() <= HIGHLIGHT_LEVEL * 255 + 1


def test_more_light_gives_more_highlight():
    shares = [_frame(light=x, pose=np.array([3.7, 0.0, 0.0])).highlight_mask.mean()
              for x in (0.25, 1.0, 2.0)]
    assert shares[0] < shares[1] < shares[2]


def test_a_lamps_highlight_moves_down_the_image_as_the_robot_drives_towards_it():
    world = World(landmarks=np.zeros((0, 2)), polarity=[], walls=np.zeros((0, 2, 2)),
                  lamps=[[6.0, 0.0]])
    rows = []
    for x in (0.0, 0.5, 1.0):
        mask = _frame(pose=np.array([x, 0.0, 0.0]), world=world).highlight_mask
        assert mask.any()
        rows.append(np.argwhere(mask)[:, 0].mean())
    # the mirror point of the lamp, 6 - x ahead, comes closer: lower in the image
    assert rows[0] < rows[1] < rows[2]


def test_the_same_seed_renders_the_same_frame_and_another_seed_other_noise():
    a, b, c = _frame(seed=4), _frame(seed=4), _frame(seed=5)
    assert np.array_equal(a.image, b.image)
    assert not np.array_equal(a.image, c.image)
    assert np.abs(a.diffuse.astype(int) - c.diffuse.astype(int)).mean() < 6


def test_circles_appear_black_or_white_where_the_camera_projects_them():
    f = _frame(light=0.0)
    assert len(f.landmark_ids) > 5
    grey = f.diffuse.astype(float).mean(axis=2)
    index = {int(i): k for k, i in enumerate(WORLD.ids)}
    near = 0
    for lid, (u, v) in zip(f.landmark_ids, f.landmark_px):
        k = index[int(lid)]
        local = WORLD.landmarks[k] - POSE[:2]
        if np.hypot(*local) > 2.5:
            continue  # far circles are a pixel or two: covered elsewhere
        near += 1
        centre = grey[int(round(v)), int(round(u))]
        ring = np.median(grey[int(round(v)) - 8 : int(round(v)) + 9, int(round(u)) - 8
                              : int(round(u)) + 9])
        if WORLD.polarity[k]:
            assert centre > ring + 40
        else:
            assert centre < ring - 40
    assert near >= 2


def test_a_wall_hides_the_circles_behind_it():
    world = World(
        landmarks=[[2.0, 0.0], [4.0, 0.0]], polarity=[False, True],
        walls=[[[3.0, -5.0], [3.0, 5.0]]], lamps=np.zeros((0, 2)), ids=[10, 11],
    )
    f = _frame(light=0.0, pose=np.zeros(3), world=world)
    assert f.landmark_ids.tolist() == [10]
    behind, _ = CAM.project(np.array([[4.0, 0.0]]))
    u, v = np.round(behind[0]).astype(int)
    assert not f.floor[v, u] and not f.floor[-1].any()  # a wall there; the robot's body below
    front, _ = CAM.project(np.array([[2.0, 0.0]]))
    assert f.floor[int(round(front[0, 1])), int(round(front[0, 0]))]
    wall_grey = f.diffuse[v, u].astype(float)
    assert np.ptp(wall_grey) < 0.15 * wall_grey.mean()  # the wall is off-white, not the floor


def test_the_floor_is_coloured_not_grey():
    f = _frame(light=0.0)
    floor = f.diffuse[80:120, 150:170].reshape(-1, 3).astype(float)
    chroma = floor / floor.sum(axis=1, keepdims=True)
    assert np.median(chroma.max(axis=1)) > 0.38  # grey would be 1/3


def test_exposure_scales_the_image():
    full, half = _frame(light=0.0, exposure=1.0), _frame(light=0.0, exposure=0.5)
    ratio = half.diffuse[60:130].astype(float).mean() / full.diffuse[60:130].astype(float).mean()
    assert ratio == pytest.approx(0.5, abs=0.03)


def test_the_sun_brightens_the_floor_by_the_door():
    world = World(landmarks=np.zeros((0, 2)), polarity=[], walls=np.zeros((0, 2, 2)),
                  lamps=np.zeros((0, 2)), sun=[[2.0, 0.0, 0.5]])
    dark = World(landmarks=np.zeros((0, 2)), polarity=[], walls=np.zeros((0, 2, 2)),
                 lamps=np.zeros((0, 2)))
    uv, _ = CAM.project(np.array([[2.0, 0.0]]))
    u, v = np.round(uv[0]).astype(int)
    lit = _frame(light=0.0, world=world, pose=np.zeros(3)).diffuse[v, u].astype(float).sum()
    unlit = _frame(light=0.0, world=dark, pose=np.zeros(3)).diffuse[v, u].astype(float).sum()
    assert lit > 1.5 * unlit


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"landmarks": [[0.0, 0.0, 0.0]]}, "landmarks"),
        ({"polarity": [True]}, "polarity"),
        ({"ids": [1, 1]}, "ids"),
        ({"walls": [[0.0, 1.0]]}, "walls"),
        ({"lamps": [[np.nan, 0.0]]}, "lamps"),
    ],
)
def test_bad_worlds_are_refused_naming_the_field(kwargs, field):
    args = {"landmarks": [[1.0, 0.0], [2.0, 0.0]], "polarity": [True, False],
            "walls": np.zeros((0, 2, 2)), "lamps": np.zeros((0, 2))}
    args.update(kwargs)
    with pytest.raises(ValueError, match=f"World.{field}"):
        World(**args)


def test_bad_pose_or_light_is_refused():
    with pytest.raises(ValueError, match="pose"):
        _frame(pose=np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match="light"):
        _frame(light=-1.0)


def test_in_the_open_the_rows_above_the_horizon_are_not_floor():
    world = World(landmarks=np.zeros((0, 2)), polarity=[], walls=np.zeros((0, 2, 2)),
                  lamps=np.zeros((0, 2)))
    f = _frame(light=0.0, world=world, pose=np.zeros(3))
    horizon = CAM.centre[1] - CAM.focal * np.tan(np.radians(CAM.tilt_deg))
    assert not f.floor[: int(horizon) - 1].any()
    assert f.floor[int(horizon) + 5 : 100].all()
