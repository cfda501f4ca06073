"""The noise model's fit and the calibration it gives: maximum likelihood recovers known
weights, and a model fitted on some of the building's frames covers the errors on held-out
frames (a reduced-size version of results/calibration.md's targets)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from bench.core.errors import ConfigError
from bench.experiments.calibration import (CHI2_999, FRONTEND_8_PIXELS, Calibration, PixelErrors, associations,
                                           bins, calibrate, doubt, fit_logistic, fit_noise, gate_ids, rates,
                                           repeatability, richer_noise, sample, sorting, split, tail_anatomy,
                                           tail_groups, track_correlation, view_of)
from bench.frontend.pipeline import FEATURES, MIN_CIRCLE_SCORE, CircleScore, NoiseModel, Optics
from bench.frontend.scenario import Scenario
from bench.reports.calibration import markdown, write_calibration


def test_the_fit_recovers_the_weights_of_a_known_model():
    rng = np.random.default_rng(3)
    n = 20000
    features = np.column_stack([np.ones(n), rng.normal(1.0, 0.5, n), rng.normal(0, 0.3, (n, len(FEATURES) - 2))])
    slopes = np.round(rng.uniform(-0.8, 0.8, (2, len(FEATURES) - 2)), 1)
    truth = NoiseModel(major=(-1.0, 0.4, *slopes[0]), minor=(-1.6, 0.2, *slopes[1]))
    angle = rng.uniform(-np.pi, np.pi, n)
    sig = truth.sigmas(features)
    along = rng.normal(0, 1, (n, 2)) * sig
    c, s = np.cos(angle), np.sin(angle)
    error = np.column_stack([along[:, 0] * c - along[:, 1] * s, along[:, 0] * s + along[:, 1] * c])

    class Fake:
        pass

    fake = Fake()
    fake.features, fake.angle, fake.pixel_error = features, angle, error
    fitted = fit_noise([fake])
    np.testing.assert_allclose(fitted.major, truth.major, atol=0.05)
    np.testing.assert_allclose(fitted.minor, truth.minor, atol=0.05)


@pytest.fixture(scope="module")
def samples():
    return sample(Scenario(cache_dir=None), lights=(1.0,), seeds=(0, 1), every=8, workers=2)


def test_a_model_fitted_on_some_frames_covers_the_errors_on_held_out_frames(samples):
    train, held = split(samples[(1.0, 0)], "train"), split(samples[(1.0, 1)], "held-out")
    assert len(train.frame) > 500 and len(held.frame) > 500
    assert set(train.frame.tolist()).isdisjoint(held.frame.tolist())
    model = fit_noise([train])
    on_held = Calibration.of(held.mahalanobis(model))
    assert 1.5 <= on_held.mean <= 2.6 and 0.7 <= on_held.median <= 1.8, on_held
    assert on_held.beyond_999 < 0.03, on_held
    wide = NoiseModel(major=tuple(w + np.log(3.0) * (i == 0) for i, w in enumerate(model.major)),
                      minor=tuple(w + np.log(3.0) * (i == 0) for i, w in enumerate(model.minor)))
    assert Calibration.of(held.mahalanobis(wide)).mean < 0.4  # sigmas three times too wide: caught


def test_the_logistic_fit_recovers_the_weights_of_a_known_score():
    rng = np.random.default_rng(4)
    n = 40000
    features = np.column_stack([np.ones(n), rng.normal(0.0, 1.0, (n, len(FEATURES) - 1))])
    weights = np.round(rng.uniform(-1.0, 1.0, len(FEATURES)), 1)
    truth = rng.uniform(size=n) < CircleScore(tuple(weights)).probability(features)
    np.testing.assert_allclose(fit_logistic(features, truth), weights, atol=0.1)


def test_the_score_passes_no_unrefined_detection_beyond_its_range_whatever_it_rates_it():
    features = np.zeros((4, len(FEATURES)))
    features[:, 0] = 1.0
    features[:, FEATURES.index("log range")] = np.log([6.5, 6.5, 7.5, 7.5])
    features[:, FEATURES.index("not refined")] = [0.0, 1.0, 0.0, 1.0]
    sure = (9.0,) + (0.0,) * (len(FEATURES) - 1)  # rates every detection 0.9999 likely a circle
    assert CircleScore(sure).passes(features, MIN_CIRCLE_SCORE).tolist() == [True, True, True, False]
    assert CircleScore(sure, unrefined_range=6.0).passes(features, MIN_CIRCLE_SCORE).tolist() == [True, False, True, False]
    assert CircleScore(sure, unrefined_range=np.inf).passes(features, MIN_CIRCLE_SCORE).all()
    assert not CircleScore((-9.0,) + (0.0,) * (len(FEATURES) - 1)).passes(features, MIN_CIRCLE_SCORE).any()
    with pytest.raises(ConfigError, match="unrefined_range"):
        CircleScore(unrefined_range=0.0)


def test_the_front_ends_circle_score_keeps_circles_and_sets_clutter_aside_on_held_out_frames(samples):
    held = split(samples[(1.0, 1)], "held-out")
    at = {s.threshold: s for s in sorting(CircleScore(), [held])}[MIN_CIRCLE_SCORE]
    assert at.circles > 500 and at.clutter > 50
    assert at.circles_kept >= 0.85 and at.clutter_kept <= 0.05, at  # measured: 89 % and 1.6 %
    blind = {s.threshold: s for s in sorting(CircleScore((0.0,) * len(FEATURES)), [held])}[0.5]
    assert blind.circles_kept == blind.clutter_kept == 1.0  # a score of 0.5 for all tells nothing apart


def test_the_score_is_asked_where_it_doubts_and_hands_over_what_it_passes(samples):
    held = split(samples[(1.0, 1)], "held-out")
    features, truth = held.det_features, held.det_true
    ok = np.all(np.isfinite(features), axis=1)
    features, truth = features[ok], truth[ok]
    score = CircleScore()
    p = score.probability(features)
    far = (features[:, FEATURES.index("not refined")] == 1.0) & (np.exp(features[:, FEATURES.index("log range")]) > 7.0)
    handed = sorting(score, [held])[-1]
    assert handed.unrefined_range == 7.0 and handed.threshold == MIN_CIRCLE_SCORE
    kept = (p >= MIN_CIRCLE_SCORE) & ~far
    assert handed.circles_kept == pytest.approx(kept[truth].mean()) and handed.clutter_kept == pytest.approx(kept[~truth].mean())
    d = doubt(score, [held], thresholds=(0.0, MIN_CIRCLE_SCORE))
    assert d.counts == (far.sum(), (far & (p >= MIN_CIRCLE_SCORE)).sum()) and d.counts[0] > d.counts[1] > 0
    assert d.circles[0] == pytest.approx(truth[far].mean()) and d.mean_scores[0] == pytest.approx(p[far].mean())


def test_the_streams_own_model_is_calibrated_and_unbiased_on_its_frames(samples):
    stream = samples[(1.0, 0)]
    c = Calibration.of(stream.mahalanobis())
    np.testing.assert_allclose(np.sum(stream.whitened() ** 2, axis=1), stream.mahalanobis(), rtol=1e-9)
    assert len(stream.landmark) == len(stream.frame) and np.all(stream.landmark >= 0)
    assert 1.5 <= c.mean <= 2.6, c
    assert abs(np.mean(stream.radial_error())) < 0.0005  # the known-radius floor centre
    per_bin = [b.calibration.mean for b in bins(stream, by_quality=False) if b.calibration.count >= 30]
    assert per_bin and all(1.0 <= m <= 3.5 for m in per_bin), per_bin


def test_the_fitted_centres_are_more_accurate_than_frontend_8s_moments(samples):
    errors = PixelErrors.of(samples[(1.0, 0)])
    assert errors.count == len(samples[(1.0, 0)].frame)
    assert errors.median_major < 0.6 * FRONTEND_8_PIXELS.median_major, errors
    assert errors.median_minor < 0.6 * FRONTEND_8_PIXELS.median_minor, errors
    assert errors.p999 < FRONTEND_8_PIXELS.p999, errors
    assert errors.median_major <= errors.p99 <= errors.p999


def test_rates_and_association_changes_add_up(samples):
    s = samples[(1.0, 0)]
    r = rates(s)
    assert sum(r.in_view) <= len(s.vis_range) and sum(r.detections) <= len(s.det_range)
    assert all(p is None or 0 <= p <= 1 for p in r.recall + r.precision)
    a = associations(s)
    assert a.observations_now == int(np.sum(s.det_id >= 0)) == len(s.frame)
    assert a.correct_before + a.relabelled + a.now_clutter == a.observations_before
    assert a.observations_now == a.correct_before + a.relabelled + a.now_identified


def _twins(rng: np.random.Generator, repeat: float) -> dict:
    """Fake samples of one light under two image seeds: the same 4000 detections (8 per frame),
    their errors a fixed part of weight `repeat` plus fresh noise; seed 1 lists them reversed."""
    class Fake:
        pass

    n = 4000
    frame, ids = np.arange(n) // 8, np.arange(n) % 8
    fixed = rng.normal(0, 1, (n, 2))
    out = {}
    for seed in (0, 1):
        order = np.arange(n) if seed == 0 else np.arange(n)[::-1]
        error = repeat * fixed + np.sqrt(1 - repeat**2) * rng.normal(0, 1, (n, 2))
        fake = Fake()
        fake.features = np.ones((n, 1))[order]
        fake.frame, fake.det_frame, fake.det_id = frame[order], frame[order], ids[order]
        fake.angle, fake.pixel_error = np.zeros(n), error[order]
        out[(1.0, seed)] = fake
    return out


def test_repeatability_tells_a_fixed_error_from_fresh_noise():
    rng = np.random.default_rng(5)
    noise = repeatability(_twins(rng, 0.0), lights=(1.0,))
    assert noise.pairs == 4000
    assert all(abs(c) < 0.06 for c in noise.correlation)
    assert all(abs(a / b - 1) < 0.1 for a, b in zip(noise.noise_sd, noise.total_sd))
    fixed = repeatability(_twins(rng, 0.95), lights=(1.0,))
    assert all(0.85 < c < 0.95 for c in fixed.correlation), fixed.correlation
    assert all(a < 0.5 * b for a, b in zip(fixed.noise_sd, fixed.total_sd))
    # Gaussian errors: the features alone are calibrated; knowing the fixed part's size helps the median
    assert 1.8 < noise.features.mean < 2.2 and 1.2 < noise.features.median < 1.6
    assert fixed.oracle.median > 0.9 * fixed.features.median
    assert 1.8 < fixed.noise_part.mean < 2.2 and 1.2 < fixed.noise_part.median < 1.6  # Gaussian noise part


def test_track_correlation_recovers_an_ar1_errors_correlation_at_each_lag():
    rng = np.random.default_rng(7)
    rho, n = 0.8, 5000
    frames, marks, values = [], [], []
    for mark in (11, 12, 13):  # three circles' tracks, each an AR(1) per component
        x = np.zeros((n, 2))
        x[0] = rng.normal(0, 1, 2)
        for t in range(1, n):
            x[t] = rho * x[t - 1] + np.sqrt(1 - rho**2) * rng.normal(0, 1, 2)
        seen = rng.random(n) < 0.9  # with gaps: a lag pairs only sightings that both exist
        frames.append(np.arange(n)[seen]), marks.append(np.full(seen.sum(), mark)), values.append(x[seen])
    frame, mark, value = (np.concatenate(v) for v in (frames, marks, values))
    order = rng.permutation(len(frame))  # the order of the sightings does not matter
    t = track_correlation(frame[order], mark[order], value[order], lags=(1, 3, 8))
    assert t.lags == (1, 3, 8)
    assert abs(t.pairs[0] - 3 * (n - 1) * 0.81) < 200
    for lag, c in zip(t.lags, t.correlation):
        assert all(abs(v - rho**lag) < 0.06 for v in c), (lag, c)  # sd of the estimate about 0.02
    shuffled = track_correlation(frame, mark, rng.permutation(value), lags=(1,))
    assert all(abs(v) < 0.05 for v in shuffled.correlation[0])
    lone = track_correlation(np.array([0, 1]), np.array([5, 6]), np.zeros((2, 2)), lags=(1,))
    assert lone.pairs == (0,) and all(np.isnan(v) for v in lone.correlation[0])


def test_view_of_measures_the_edge_out_of_view_and_the_clipped_window_by_brute_force():
    from filters.ellipse_fit import MARGIN, coverage

    h, w = 60, 80
    image = np.full((h, w, 3), 120, np.uint8)
    floor = np.ones((h, w), bool)
    floor[:, 60:] = False  # a wall from column 60 on
    image[30:34, 20:23, 1] = 255  # one channel clipped on 12 pixels beside the first ellipse
    centres = np.array([[20.0, 31.0], [0.0, 10.0], [60.0, 45.0], [40.0, 15.0]])  # clear, at the border, at the wall, clear
    axes = np.array([[4.0, 2.0], [4.0, 2.0], [3.0, 3.0], [5.0, 1.0]])
    angle = np.array([0.0, 0.0, 0.3, 0.5])
    hidden, clipped = view_of(image, floor, centres, axes, angle)
    np.testing.assert_allclose(hidden[[0, 3]], 0.0, atol=1e-12)
    for k in (1, 2):  # the share of the edge beyond column -0.5 or on the wall, summed pixel by pixel
        u, v = np.meshgrid(np.arange(-20, 100), np.arange(-20, 80))
        _, du, dv = coverage((u - centres[k, 0]).reshape(1, -1), (v - centres[k, 1]).reshape(1, -1),
                             axes[k:k + 1], angle[k:k + 1])
        edge = (np.abs(du) + np.abs(dv)).reshape(u.shape)
        seen = (u >= 0) & (u < w) & (v >= 0) & (v < h) & (u < 60)
        assert abs(hidden[k] - (1 - edge[seen].sum() / edge.sum())) < 1e-9
    assert 0.35 < hidden[1] < 0.65 and 0.35 < hidden[2] < 0.65  # about half of each edge
    window = np.hypot(*np.meshgrid(np.arange(w) - 20.0, np.arange(h) - 31.0)) <= 4.0 + MARGIN
    assert clipped[0] == window[30:34, 20:23].sum() / window.sum() > 0
    assert clipped[1] == clipped[2] == clipped[3] == 0.0
    assert view_of(image, floor, np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))[0].shape == (0,)


def test_the_tail_anatomy_puts_each_observation_in_one_group_and_finds_a_planted_tail(samples):
    s = samples[(1.0, 0)]
    groups = tail_groups(s)
    member = np.array([k for _, k in groups])
    assert np.all(member.sum(axis=0) == 1)  # every observation in exactly one group
    anatomy = tail_anatomy(s)
    assert sum(g.calibration.count for g in anatomy) == len(s.frame)
    assert abs(sum(g.share for g in anatomy) - 1) < 1e-12
    # plant a tail: errors ten sigmas long on the first 40 observations, marked as cut
    d2 = s.mahalanobis()
    far = np.argsort(d2)[:40]  # the best-covered ones, so the planted errors are all the cut group's tail
    error = s.floor - s.truth
    error[far] *= 10.0 * np.sqrt(CHI2_999 / np.maximum(d2[far], 1e-12))[:, None]
    hidden = np.zeros(len(s.frame))
    hidden[far] = 0.5
    planted = tail_anatomy(replace(s, floor=s.truth + error, hidden=hidden))
    cut = planted[0]
    assert cut.name.startswith("cut") and cut.calibration.count == 40 and cut.calibration.beyond_999 == 1.0
    assert abs(sum(g.tail_share for g in planted) - 1) < 1e-12
    tails = int(np.sum(d2 > CHI2_999)) - int(np.sum(d2[far] > CHI2_999)) + 40
    assert abs(cut.tail_share - 40 / tails) < 1e-12


def test_a_noise_model_told_the_input_the_errors_depend_on_covers_them_and_without_it_does_not(samples):
    rng = np.random.default_rng(11)
    data = {}
    for key, s in samples.items():  # pixel errors ten times larger wherever the window holds a clipped pixel
        sigma = np.where(s.clipped > 0, 0.3, 0.03)
        along, across = rng.normal(0, 1, (2, len(s.frame))) * sigma
        c, n = np.cos(s.angle), np.sin(s.angle)
        data[key] = replace(s, pixel_error=np.column_stack([along * c - across * n, along * n + across * c]))
    assert 0.1 < np.mean(samples[(1.0, 0)].clipped > 0) < 0.9
    r = richer_noise(data, lights=(1.0,))
    assert r.features.count == r.with_view.count > 1000
    assert 1.8 < r.with_view.mean < 2.2 and 1.25 < r.with_view.median < 1.55, r.with_view
    assert r.features.median < r.with_view.median - 0.1, r  # a scale mixture to the features alone
    assert r.features.beyond_999 > r.with_view.beyond_999, r


def test_gate_ids_take_the_nearest_landmark_within_the_gate():
    from bench.sim.render import World

    world = World(landmarks=np.array([[0.0, 0.0], [1.0, 0.0]]), polarity=np.zeros(2, bool), walls=np.zeros((0, 2, 2)),
                  lamps=np.zeros((0, 2)), ids=np.array([100, 101]))
    ids = gate_ids(np.array([[0.1, 0.0], [0.9, 0.1], [0.5, 0.5], [np.nan, np.nan], [0.05, 0.0]]), np.zeros(3), world)
    assert ids.tolist() == [-1, 101, -1, -1, 100]


@pytest.fixture(scope="module")
def optics_samples():
    return sample(Scenario(cache_dir=None), lights=(1.0,), seeds=(0, 1), every=8, workers=2, optics=Optics())


def test_a_blurring_lens_and_its_front_end_keep_every_circle_and_calibrate_better(samples, optics_samples):
    held_out = {}
    for name, data in (("sharp", samples), ("blurred", optics_samples)):
        train, held = split(data[(1.0, 0)], "train"), split(data[(1.0, 1)], "held-out")
        held_out[name] = Calibration.of(held.mahalanobis(fit_noise([train])))
    assert len(optics_samples[(1.0, 0)].frame) >= len(samples[(1.0, 0)].frame)  # calibration not bought with circles
    assert held_out["blurred"].median >= 1.2 > held_out["sharp"].median, held_out
    assert held_out["blurred"].beyond_999 < held_out["sharp"].beyond_999, held_out


def test_with_optics_the_report_scores_the_fit_now_and_says_so(tmp_path):
    result = calibrate(Scenario(cache_dir=None, max_steps=60), every=6, workers=1, optics=Optics())
    assert result.matches and result.used == result.fitted and result.score_used == result.score_fitted
    text = markdown(result, "c")
    assert "Optics: every frame rendered through a lens" in text and f"sd {Optics().psf:g} px" in text
    assert f"within {Optics().grow:g} px of a circle's image" in text
    assert "fitted as a quadratic, each fit bounded to its reach" in text
    plane = markdown(replace(result, optics=Optics(background=1, bounded=False)), "c")
    assert "fitted as a plane, and a detection" in plane
    assert "With these optics the stream's model is the one fitted now" in text and "DIFFERS" not in text
    written = write_calibration(result, tmp_path / "calibration_optics.md", "c")
    assert written[1] == tmp_path / "figures" / "calibration_optics_qq.png" and written[1].stat().st_size > 0
    assert "figures/calibration_optics_qq.png" in written[0].read_text()


def test_the_report_states_every_target(tmp_path):
    result = calibrate(Scenario(cache_dir=None, max_steps=160), every=4, workers=1)
    text = markdown(result, "vslam-bench calibrate --every 4")
    for word in ("mean", "median", "tail", "range bins", "radial bias", "held out", "QQ plot", "frontend-7",
                 "The detector's accuracy", "frontend-8", "Do the errors repeat under fresh image noise?",
                 "the features and the oracle", "The circle score, fitted and held out", "score >= 0.9",
                 "score >= 0.9, unrefined beyond 7 m aside (handed over)",
                 "Why the unrefined detections beyond 7 m are set aside whatever their score",
                 "Do the errors repeat from frame to frame?", "| frames apart | pairs |",
                 "## Where the tail is", "| the rest, b >= 1.5 px |", "the features and where the tail lies"):
        assert word in text
    written = write_calibration(result, tmp_path / "calibration.md", "vslam-bench calibrate")
    assert all(p.stat().st_size > 0 for p in written)
    assert len(FEATURES) == len(result.fitted.major)


def test_the_report_says_whether_the_streams_model_is_the_fit():
    result = calibrate(Scenario(cache_dir=None, max_steps=60), every=6, workers=1)
    assert not result.matches  # so few frames give another fit
    assert "DIFFERS" in markdown(result, "c")

    same = replace(result, fitted=result.used, score_fitted=result.score_used)
    assert same.matches and same.largest_difference == 0 and "is the same" in markdown(same, "c")
    assert not replace(result, fitted=result.used).matches  # the circle score's fit differs yet
    assert "CIRCLE_WEIGHTS); the fit now DIFFERS" in markdown(result, "c")


def _ekf_rmse(dataset, robust: str, truth: np.ndarray) -> float:
    """The RMSE (m) of the EKF run by hand on `dataset` under `robust`, measured here."""
    import estimators.registry
    from bench.core.runner import run_one

    run = run_one("ekf", lambda: estimators.registry.create_under("ekf", robust), dataset, progress="never")
    return float(np.sqrt(np.mean(np.sum((run.trajectory[:, :2] - truth[:, :2]) ** 2, axis=1))))


def test_the_estimators_run_the_stream_these_frames_make_as_built_and_redrawn(tmp_path):
    from bench.experiments.consistency import REDRAW_SEED, redrawn

    scenario = Scenario(cache_dir=tmp_path / "streams", max_steps=60)
    result = calibrate(scenario, every=6, workers=1, estimators=("ekf",), seeds=2)
    checked = result.estimators
    assert checked is not None and checked.built.seeds == (0, 1) and checked.computed == 4
    (built,), (again,) = checked.built.rows, checked.redrawn.rows
    assert built.ok and again.ok
    truth = scenario.route.truth
    for seed in (0, 1):  # the default camera's stream is the main job's: each seed's run made again by hand
        dataset = scenario.dataset(seed)
        for row, data in ((built, dataset), (again, redrawn(dataset, np.random.default_rng(REDRAW_SEED + seed)))):
            assert row.rmse_per_seed[seed] == pytest.approx(_ekf_rmse(data, checked.robust, truth), rel=1e-9)
    assert built.rmse_per_seed != again.rmse_per_seed  # the redrawn errors are other errors
    text = markdown(result, "c")
    assert "## What the estimators make of this stream" in text and "the main job's stream itself (the default camera)" in text
    assert "| ekf | " in text.split("## What the estimators make of this stream")[1]
    assert "## What the estimators make" not in markdown(replace(result, estimators=None), "c")


def test_with_optics_the_estimators_run_the_stream_those_optics_make_stating_the_fit_now(tmp_path):
    from bench.frontend.pipeline import StreamConfig
    from bench.frontend.scenario import true_odometry
    from bench.frontend.stream import build_stream

    scenario = Scenario(cache_dir=tmp_path / "streams", max_steps=40)
    optics = Optics()
    result = calibrate(scenario, every=8, workers=1, optics=optics, estimators=("ekf",), seeds=1)
    truth = scenario.route.truth
    (row,) = result.estimators.built.rows

    def by_hand(stream) -> float:
        return _ekf_rmse(scenario.dataset(0, stream), result.estimators.robust, truth)

    lens = build_stream(scenario.world, truth, true_odometry(truth),
                        StreamConfig(light=1.0, seed=0, optics=optics, noise=result.fitted), cache_dir=None, quiet=True)
    assert row.rmse_per_seed[0] == pytest.approx(by_hand(lens), rel=1e-9)
    assert row.rmse_per_seed[0] != pytest.approx(by_hand(Scenario(cache_dir=None, max_steps=40).stream(quiet=True)),
                                                 rel=1e-6)  # not the default camera's stream
    assert "makes through these optics, stating the noise model fitted now" in markdown(result, "c")


def test_calibrate_takes_no_estimator_seeds_and_refuses_negative_ones(capsys):
    from bench.cli.main import build_parser, main

    argv = ["calibrate", "--seeds", "0"]
    assert build_parser(argv).parse_args(argv).seeds == 0
    with pytest.raises(SystemExit) as exited:
        main(["calibrate", "--seeds", "-1"])
    assert exited.value.code == 2
    assert "--seeds: must be an integer >= 0, got -1" in capsys.readouterr().err
