"""The light filter's no-harm rule: where the dichromatic separation is ill-posed (grey, white and
near-grey colours, clipped channels) both entry points, `specular_to_diffuse` and `remove_light`,
leave the pixel as it is. Checked on the seeded synthetic scenes of
`bench.experiments.light_filter.achromatic_scene` (held-out seeds: every entry point on grey
ones, `remove_light` on coloured ones too), on the tuning scenes and the rendered frame the
first rule alone lost most on, on grey and clipped pixels by hand, on a pale surface beside a
saturated one of its hue (the opening's lift bound), on each bound by hand, on a coloured scene
(the highlight still goes) and on the four standard images (still above Yang 2010)."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from bench.experiments.light_filter import (
    BASIC, FRAME_POSES, NO_HARM_DB, OURS, SIHR_YANG, TEST_SEEDS, UNRULED, achromatic_scene, without_rule,
)
from bench.sim.render import demo_world, render
from filters.light import REMOVE_LIGHT, light_weight, remove_light
from filters.quality import psnr
from filters.specular import (
    SATURATED, Settings, lift, nearby_chromaticity, noise_level, readable, snr_cap, specular_to_diffuse,
)
from filters.validation import to_float

ENTRY_POINTS = {
    "specular_to_diffuse(image)": lambda image: specular_to_diffuse(image),
    "specular_to_diffuse(image, light_weight(image))": lambda image: specular_to_diffuse(image, light_weight(image)),
    "remove_light(image)": lambda image: remove_light(image),
}
HELD_OUT = TEST_SEEDS[:12]  # a fifth of the held-out set: the evaluation scores all of it


def _change(run, image: np.ndarray, truth: np.ndarray) -> float:
    return psnr(run(image), truth) - psnr(image, truth)


# -- the failure, and the rule on held-out scenes --------------------------------------------
def test_the_scenes_are_seeded_and_mostly_achromatic():
    a, b = achromatic_scene(3), achromatic_scene(3)
    np.testing.assert_array_equal(a.image, b.image)
    np.testing.assert_array_equal(a.diffuse, b.diffuse)
    assert a.image.shape == (240, 320, 3) and a.image.dtype == np.uint8
    assert np.all(a.image >= a.diffuse)  # light is only ever added
    grey = (a.diffuse.max(axis=2).astype(int) - a.diffuse.min(axis=2)) < 15
    assert grey.mean() > 0.5
    assert not np.array_equal(achromatic_scene(4).image, a.image)


def test_without_the_rule_the_filter_loses_many_db_on_grey_objects():
    """The failure of the issue, reproduced: a tuning scene of white, grey and near-grey spheres
    (seed 9), on which the filter as designed on the four standard images loses over 10 dB."""
    scene = achromatic_scene(9)
    assert _change(lambda im: specular_to_diffuse(im, settings=UNRULED), scene.image, scene.diffuse) < -10
    assert _change(lambda im: specular_to_diffuse(im, light_weight(im), UNRULED), scene.image, scene.diffuse) < -10
    assert _change(ENTRY_POINTS["specular_to_diffuse(image)"], scene.image, scene.diffuse) > -NO_HARM_DB


@pytest.mark.parametrize("seed", HELD_OUT)
@pytest.mark.parametrize("entry", list(ENTRY_POINTS))
def test_no_entry_point_harms_a_held_out_grey_scene(seed, entry):
    scene = achromatic_scene(seed)
    assert _change(ENTRY_POINTS[entry], scene.image, scene.diffuse) >= -NO_HARM_DB


@pytest.mark.parametrize("seed", HELD_OUT)
def test_remove_light_harms_no_held_out_coloured_scene(seed):
    """The front-end's filter; the whole-image scheme misses the target on some held-out
    coloured scenes (a pale sphere on a plane of its hue: results/filters.md says which)."""
    scene = achromatic_scene(seed, coloured=True)
    assert _change(ENTRY_POINTS["remove_light(image)"], scene.image, scene.diffuse) >= -NO_HARM_DB


@pytest.mark.parametrize("seed", [202, 337])
def test_the_rest_of_the_rule_keeps_a_near_grey_sphere_beside_one_of_its_hue(seed):
    """The tuning scenes the first rule alone (`BASIC`) lost most on: a near-grey sphere that
    takes a more saturated one's Lambda (202: one smaller than the lift patch, which the opening
    cannot bound; 337: one touching a saturated sphere of its hue)."""
    scene = achromatic_scene(seed)
    assert _change(lambda im: specular_to_diffuse(im, settings=BASIC), scene.image, scene.diffuse) < -1.0
    assert _change(ENTRY_POINTS["specular_to_diffuse(image)"], scene.image, scene.diffuse) >= -NO_HARM_DB


def test_the_whole_image_scheme_keeps_a_rendered_frames_pale_walls():
    """The rendered frame the whole-image scheme lost most on (demo_world(0), light 0.5, x 3.5 m:
    pale walls of the floor's hue, white discs, the floor's pale blotches): the first rule alone
    loses over 10 dB; the full rule is at the target on the report's frames but within 0.1 dB of
    it across noise draws (-0.37 to -0.56 dB over rng seeds 0-5), so this holds it to 1 dB."""
    frame = render(demo_world(seed=0), FRAME_POSES[1], 0.5, np.random.default_rng(0))
    assert _change(lambda im: specular_to_diffuse(im, settings=BASIC), frame.image, frame.diffuse) < -10.0
    assert _change(ENTRY_POINTS["specular_to_diffuse(image)"], frame.image, frame.diffuse) > -1.0


@pytest.mark.parametrize("seed", [416, 530])
def test_remove_light_keeps_a_pale_surface_beside_a_saturated_one_of_its_hue(seed):
    """Coloured scenes where a pale sphere touches a saturated one of its hue: with the
    minimum's lift bound `remove_light` took the saturated one's Lambda and lost over 1 dB;
    the opening's bound keeps the pale one and the rest of the highlights still go."""
    scene = achromatic_scene(seed, coloured=True)
    minimum = dataclasses.replace(REMOVE_LIGHT, opening_chroma=0.0)
    assert _change(lambda im: remove_light(im, settings=minimum), scene.image, scene.diffuse) < -1.0
    assert _change(remove_light, scene.image, scene.diffuse) > 0.0


def test_the_opening_bounds_a_pale_plateau_up_to_its_edge():
    """`lift` by the opening is zero on a flat pale plateau wider than the patch, right up to
    the darker surface beside it, and the height of a narrow bright spot on it; the minimum's
    bound lets the plateau's edge lose its whole step."""
    rgb = np.full((60, 80, 3), 0.2, np.float32)
    rgb[:, 40:] = 0.6  # a pale plateau beside a darker surface
    rgb[28:33, 58:63] += 0.3  # a 5 px highlight on it
    opening = lift(rgb, Settings(opening_chroma=np.inf, opening_margin=0.0), 0.0)
    minimum = lift(rgb, Settings(opening_chroma=0.0), 0.0)
    np.testing.assert_allclose(opening[:, 40:56], 0.0, atol=1e-6)
    np.testing.assert_allclose(opening[30, 60], 0.3, atol=1e-6)
    assert minimum[30, 41] == pytest.approx(0.4, abs=1e-6)


def test_the_lift_bound_is_the_openings_where_the_colour_is_faint():
    """Per pixel by its chroma in noise sds: at least `opening_chroma`, the minimum's bound
    plus `noise_chroma` sds; below, the opening's less `opening_margin` sds, never below 0."""
    rgb = np.full((60, 80, 3), 0.2, np.float32)
    rgb[:, 40:] = (0.62, 0.6, 0.6)  # a pale plateau of faint colour (0.02: 10 sds of 0.002)
    rgb[:30, 40:] = (0.9, 0.6, 0.6)  # and of strong colour (0.3: 150 sds)
    got = lift(rgb, Settings(opening_chroma=14.0, opening_margin=5.0), 0.002)
    assert got[45, 41] == 0.0  # faint: the opening's 0 less 5 sds, kept at 0
    assert got[10, 41] == pytest.approx(0.4 + 5 * 0.002, abs=1e-6)  # strong: the minimum's step plus 5 sds
    spot = rgb.copy()
    spot[43:48, 58:63] += 0.05  # a 5 px highlight on the faint plateau: its top-hat less 5 sds
    assert lift(spot, Settings(), 0.002)[45, 60] == pytest.approx(0.05 - 5 * 0.002, abs=1e-6)
    assert np.all(lift(rgb, Settings(lift_patch=1), 0.002) == np.inf)


def test_lambda_comes_only_from_a_surface_within_the_patch(shared_data):
    """`nearby_chromaticity` is the largest max chromaticity of a usable pixel in the window:
    a near-grey pixel further than half the patch from a saturated square of its hue keeps its
    own, one next to the square gets the square's; unusable pixels lend nothing. On cups the
    bound gains what keeps the whole-image scheme above Yang 2010 (results/filters.md)."""
    rgb = np.full((40, 100, 3), (0.5, 0.48, 0.48), np.float32)  # near grey, max chromaticity 0.342
    rgb[:, :20] = (0.6, 0.2, 0.2)  # saturated, the same hue: 0.6
    usable = np.ones(40 * 100, bool)
    near = nearby_chromaticity(rgb, usable, 31)
    assert near[20, 30] == pytest.approx(0.6) and near[20, 60] == pytest.approx(0.5 / 1.46)
    usable.reshape(40, 100)[:, :20] = False
    assert nearby_chromaticity(rgb, usable, 31)[20, 30] == pytest.approx(0.5 / 1.46)
    assert nearby_chromaticity(rgb, usable, 31)[20, 2] == 0.0  # no usable pixel in reach
    assert np.all(nearby_chromaticity(rgb, usable, 1) == np.inf)
    image, truth = (_load(shared_data / "highlights", n) for n in ("cups", "cups_gt"))
    far = dataclasses.replace(Settings(), nearby=False)
    assert psnr(specular_to_diffuse(image), truth) > psnr(specular_to_diffuse(image, settings=far), truth) + 0.2


def test_the_snr_cap_by_hand():
    """s <= chroma^2 / (snr sd): a faint colour carries little light, a strong one much; off
    when snr or the sd is 0."""
    rgb = np.array([[0.5, 0.48, 0.48], [0.8, 0.2, 0.2]], np.float32)
    np.testing.assert_allclose(snr_cap(rgb, 2.0, 0.01), [0.02**2 / 0.02, 0.6**2 / 0.02], rtol=1e-5)
    assert np.all(snr_cap(rgb, 0.0, 0.01) == np.inf) and np.all(snr_cap(rgb, 2.0, 0.0) == np.inf)
    for name in ("noise_sds", "opening_chroma", "opening_margin", "snr"):
        with pytest.raises(ValueError, match=name):
            Settings(**{name: -1.0})


# -- by hand: grey under a white highlight, clipped pixels -------------------------------------
def _grey_under_a_highlight(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A grey plane and a white disc with sensor noise (sd 0.01) under a white Gaussian
    highlight that clips at its centre, beside a coloured square; uint8 image and its truth."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:120, 0:160].astype(float)
    diffuse = np.full((120, 160, 3), 0.45)
    diffuse[(yy - 60) ** 2 + (xx - 60) ** 2 < 25**2] = 0.85
    diffuse[10:40, 110:150] = (0.7, 0.3, 0.1)
    diffuse += rng.normal(0, 0.01, diffuse.shape)
    light = 0.6 * np.exp(-((yy - 60) ** 2 + (xx - 70) ** 2) / (2 * 18.0**2))
    eight_bit = lambda x: np.rint(np.clip(x, 0, 1) * 255).astype(np.uint8)  # noqa: E731
    return eight_bit(diffuse + light[..., None]), eight_bit(diffuse)


@pytest.mark.parametrize("entry", list(ENTRY_POINTS))
def test_a_grey_surface_under_a_white_highlight_is_kept(entry):
    image, truth = _grey_under_a_highlight()
    out = ENTRY_POINTS[entry](image)
    grey = np.zeros(image.shape[:2], bool)
    grey[50:110, 0:100] = True  # the grey plane and the white disc, highlight included
    moved = np.abs(out[grey].astype(int) - image[grey]).max(axis=-1)
    # kept, but where the noise gave a grey pixel 5 sds of chroma (1 in 800: readable), and
    # there by less than one noise sd (0.01)
    assert np.count_nonzero(moved) <= grey.sum() / 800
    assert moved.max() < 0.01 * 255
    assert psnr(out, truth) >= psnr(image, truth) - NO_HARM_DB


@pytest.mark.parametrize("as_float", [False, True])
@pytest.mark.parametrize(
    "run",
    [
        lambda im: specular_to_diffuse(im),
        lambda im: specular_to_diffuse(im, light_weight(im)),
        lambda im: specular_to_diffuse(im, settings=Settings(scale=2, max_iterations=3)),
        lambda im: remove_light(im),
    ],
)
def test_saturated_pixels_are_untouched(run, as_float):
    scene = achromatic_scene(4, coloured=True)  # coloured spheres, strong lobes clipping at 255
    image = scene.image.astype(np.float32) / 255 if as_float else scene.image
    clipped = scene.image.max(axis=2) >= round(SATURATED * 255)
    assert clipped.sum() > 50
    out = run(image)
    np.testing.assert_array_equal(out[clipped], image[clipped])
    assert np.any(out[~clipped] != image[~clipped])  # the rest is still filtered


def test_the_rule_can_be_turned_off_and_measures_the_noise():
    image, _ = _grey_under_a_highlight()
    assert noise_level(to_float(image)) == pytest.approx(0.01, rel=0.15)
    assert noise_level(np.zeros((2, 8, 3), np.float32)) == 0.0
    usable = readable(to_float(image).reshape(-1, 3), Settings(), 0.01).reshape(image.shape[:2])
    assert usable[50:110, 0:100].mean() < 0.01  # noise gives a grey pixel 5 sds of chroma 1 in 800
    assert usable[12:38, 112:148].all()
    clipped = image.max(axis=2) >= 250
    assert np.any(specular_to_diffuse(image, settings=UNRULED)[clipped] != image[clipped])
    assert without_rule(REMOVE_LIGHT).sensor_noise == 0.0 and REMOVE_LIGHT.sensor_noise == 0.01
    with pytest.raises(ValueError, match="saturated"):
        Settings(saturated=0.0)
    with pytest.raises(ValueError, match="sensor_noise"):
        Settings(sensor_noise=-0.1)
    with pytest.raises(ValueError, match="share"):
        Settings(share=-1.0)
    with pytest.raises(ValueError, match="lift_patch"):
        Settings(lift_patch=0)


# -- what the filter is for still works ----------------------------------------------------------
@pytest.mark.parametrize("seed", [1, 4, 7])
@pytest.mark.parametrize("entry", list(ENTRY_POINTS))
def test_a_coloured_highlight_is_still_removed(seed, entry):
    """More than 2 dB gained on coloured scenes; `remove_light` more than 0.5 dB, the price of
    its opening's lift bound (part of a highlight over a darker pattern stays)."""
    scene = achromatic_scene(seed, coloured=True)
    least = 0.5 if entry == "remove_light(image)" else 2.0
    assert _change(ENTRY_POINTS[entry], scene.image, scene.diffuse) > least


def _load(folder, name: str) -> np.ndarray:
    return cv2.cvtColor(cv2.imread(str(folder / f"{name}.png")), cv2.COLOR_BGR2RGB)


@pytest.mark.parametrize("name", list(SIHR_YANG))
def test_the_standard_images_stay_above_yang_2010(shared_data, name):
    image, truth = (_load(shared_data / "highlights", n) for n in (name, f"{name}_gt"))
    ours = psnr(OURS.run(image), truth)
    assert ours > SIHR_YANG[name]
    for run in ENTRY_POINTS.values():
        assert psnr(run(image), truth) > psnr(image, truth)


# -- the report ------------------------------------------------------------------------------------
def test_the_report_states_each_target():
    from bench.experiments.light_filter import HarmRow, NoHarmResult
    from bench.reports.filters import no_harm_section

    rows = (
        HarmRow("tune", "seed 0", 30.0, (30.2, 30.1, 30.0, 30.0), (20.0, 21.0, 30.0, 20.0)),
        HarmRow("tune", "seed 100", 30.0, (29.0, 30.1, 30.0, 30.0), (20.0, 21.0, 30.0, 20.0)),
        HarmRow("test", "seed 400", 25.0, (25.5, 24.0, 25.0, 25.0), (15.0, 16.0, 25.1, 15.0)),
        HarmRow("test", "seed 401", 25.0, (25.1, 25.2, 24.8, 25.1), (24.0, 24.0, 25.0, 24.0)),
        HarmRow("coloured", "seed 400", 20.0, (24.0, 23.0, 22.0, 23.0), (25.0, 24.0, 23.0, 25.0)),
        HarmRow("standard", "cups", 32.26, (37.0, 37.5, 33.5, 36.26), (37.9, 37.7, 33.5, 37.9)),
        HarmRow("rendered", "light 1, x 3.5 m", 36.0, (20.0, 20.0, 36.2, 35.0), (10.0, 10.0, 36.2, 10.0)),
    )
    text = "\n".join(no_harm_section(NoHarmResult(rows)))
    assert "### Does the filter ever harm?" in text
    assert ("- On the held-out scenes: `specular_to_diffuse(image)` met (worst +0.10 dB, seed 401); "
            "`specular_to_diffuse(image, light_weight(image))` missed by 0.50 dB (1 of 2 below; worst -1.00 dB, "
            "seed 400); `remove_light(image, roi)` met (worst -0.20 dB, seed 401); "
            "`specular_to_diffuse(image), the first rule alone` met (worst +0.00 dB, seed 400).") in text
    assert "without the rule" in text.lower() and "-10.00, -9.00, +0.00, -10.00 dB (2 of 2, 2 of 2, 0 of 2, 2 of 2" in text
    assert "| 0 | 1 | +0.20, 0 below |" in text and "| 100 | 1 | -1.00, 1 below |" in text
    assert ("| test | seed 400 | 25.00 | 25.50 (+0.50) | 24.00 (-1.00) | 25.00 (+0.00) | 25.00 (+0.00) "
            "| -10.00 / -9.00 / +0.10 / -10.00 |") in text
    assert "| rendered | light 1, x 3.5 m |" in text and "| tune | seed 0 |" not in text
    assert "the margin over Yang 2010 that the whole-image scheme keeps (cups -0.50 dB (at or below it))." in text
    assert "chroma is at least 14 sds" in text and "chroma^2 / (2 sd)" in text  # the rule, from Settings()
    assert "What remains (test seed 400, tune seed 100):" in text
