"""CKF and SRCKF SLAM (estimators/ckf.py, estimators/srckf.py) against a Kalman filter, the
EKF, each other, exact moments and filterpy's full-state CKF."""

import numpy as np
import pytest

from bench.experiments.perf_scaling import accuracy_rows, exact_moments, measurement_matrix, motion_matrix, small_problem
from estimators import Observation, Odometry, create
from estimators.ckf import CKFSLAM
from estimators.models import compose, compose_many, observe, observe_many, rotation
from estimators.srckf import SRCKFSLAM
from estimators.testing import check_estimator


def scenario(steps, landmarks, *, odo_cov, obs_cov, seed=0, delta=(0.3, 0.05, 0.08), noisy=True):
    """(truth poses, steps of (Odometry, [Observation])) on a circle among random landmarks."""
    rng = np.random.default_rng(seed)
    lms = rng.uniform(-4, 4, (landmarks, 2))
    pose, poses, out = np.zeros(3), [np.zeros(3)], []
    for k in range(steps):
        pose = compose(pose, np.asarray(delta))
        poses.append(pose)
        d = np.asarray(delta) + (rng.multivariate_normal(np.zeros(3), odo_cov) if noisy else 0.0)
        seen = [i for i in range(landmarks) if (k + i) % 3 != 0]
        obs = [Observation(i, observe(pose, lms[i]) + (rng.multivariate_normal(np.zeros(2), obs_cov) if noisy else 0.0),
                           obs_cov) for i in seen]
        out.append((Odometry(d, odo_cov), obs))
    return np.array(poses), out


def run(est, prior_cov, steps):
    est.reset(np.zeros(3), prior_cov)
    for odo, obs in steps:
        est.predict(odo)
        est.update(obs)
    return est


@pytest.mark.parametrize("name", ["ckf", "srckf"])
def test_conformance(name):
    check_estimator(name)


def test_factor_reproduces_the_covariance_and_keeps_its_invariant():
    _, steps = scenario(40, 6, odo_cov=np.diag([0.01, 0.02, 0.005]), obs_cov=np.diag([0.05, 0.03]))
    prior = np.diag([0.1, 0.1, 0.02])
    ckf, sr = run(CKFSLAM(initial_capacity=1), prior, steps), run(SRCKFSLAM(initial_capacity=1), prior, steps)
    np.testing.assert_allclose(sr.covariance(), ckf.covariance(), atol=1e-9)
    np.testing.assert_allclose(sr.x, ckf.x, atol=1e-9)
    assert np.all(sr._s.matrix[3:, :3] == 0.0)  # pose columns are zero outside the pose rows


def kalman_reference(theta0, prior_xy, steps):
    """A plain linear Kalman filter over [t, landmarks] for a heading known exactly."""
    s, p, theta, index = np.zeros(2), prior_xy.copy(), theta0, {}
    for odo, obs in steps:
        r = rotation(theta)
        s[:2] += r @ odo.delta[:2]
        p[:2, :2] += r @ odo.cov[:2, :2] @ r.T
        theta += odo.delta[2]
        r = rotation(theta)
        for o in obs:
            if o.landmark not in index:
                index[o.landmark] = len(s)
                j = np.zeros((2, len(s)))
                j[:, :2] = np.eye(2)
                s = np.r_[s, s[:2] + r @ o.xy]
                p = np.block([[p, p @ j.T], [j @ p, j @ p @ j.T + r @ o.cov @ r.T]])
                continue
            i = index[o.landmark]
            h = np.zeros((2, len(s)))
            h[:, :2], h[:, i : i + 2] = -r.T, r.T
            w = h @ p @ h.T + o.cov
            k = p @ h.T @ np.linalg.inv(w)
            s = s + k @ (o.xy - h @ s)
            p = p - k @ w @ k.T
    return s, p, index


def test_linear_gaussian_case_matches_a_kalman_filter():
    """Heading known (variance 1e-20): the models are linear in the rest and both cubature
    filters must be the Kalman filter."""
    tiny = 1e-20
    odo_cov, obs_cov = np.diag([0.02, 0.01, tiny]), np.array([[0.05, 0.01], [0.01, 0.03]])
    rng_steps = scenario(30, 5, odo_cov=odo_cov, obs_cov=obs_cov, seed=4)[1]
    steps = [(Odometry(o.delta * [1, 1, 0] + [0, 0, 0.08], o.cov), obs) for o, obs in rng_steps]
    prior = np.diag([0.1, 0.2, tiny])
    s, p, index = kalman_reference(0.0, prior[:2, :2], steps)
    rows = np.r_[0:2, 3 : 3 + 2 * len(index)]  # [t, landmarks] in the filters' state
    # no robust weighting: this checks the algebra on a stream the test made inconsistent on purpose
    for est in (run(CKFSLAM(robust=None), prior, steps), run(SRCKFSLAM(robust=None), prior, steps)):
        assert est.index == {lid: i + 1 for lid, i in index.items()}
        np.testing.assert_allclose(est.x[rows], s, atol=1e-9)
        np.testing.assert_allclose(est.covariance()[np.ix_(rows, rows)], p, atol=1e-9)


def test_ckf_approaches_the_ekf_as_the_noise_vanishes():
    diffs = []
    for scale in (1e-2, 1e-4, 1e-6):
        odo_cov, obs_cov = scale * np.diag([1.0, 0.5, 0.2]), scale * np.diag([1.0, 2.0])
        _, steps = scenario(60, 5, odo_cov=odo_cov, obs_cov=obs_cov, seed=2)
        prior = scale * np.diag([1.0, 1.0, 0.1])
        ckf, ekf = run(create("ckf"), prior, steps), run(create("ekf"), prior, steps)
        diffs.append(np.abs(ckf.trajectory() - ekf.trajectory()).max() / np.sqrt(scale))
    # relative to the noise level sigma the gap shrinks like sigma: 10x per 100x in variance
    assert diffs[0] > 5 * diffs[1] > 25 * diffs[2], diffs
    assert diffs[2] < 5e-3, diffs


def test_ckf_and_srckf_agree_on_victoria_park():
    from bench.data import load

    data = load("victoria-park")
    out = []
    for name in ("ckf", "srckf"):
        est = data.drive(create(name))
        out.append(est.trajectory())
    assert est.shrinks >= 5 and est.admissions >= 50, (est.shrinks, est.admissions)  # its area moved
    assert out[0].shape == (len(data.steps) + 1, 3)
    assert np.abs(out[0][:, :2] - out[1][:, :2]).max() < 1e-6


def test_srckf_stays_positive_definite_where_the_plain_form_breaks():
    """Heading variance 1e-14 in the prior and every odometry step, a start position known to
    1 km only and a 3e-5 m sensor: P spans 1e6 to 1e-13, and after thousands of landmark
    observations the plain covariance update loses positive definiteness."""
    odo_cov, obs_cov = np.diag([1e-2, 1e-2, 1e-14]), 1e-9 * np.eye(2)
    truth, steps = scenario(700, 4, odo_cov=odo_cov, obs_cov=obs_cov, seed=0, delta=(0.05, 0.0, 0.02))
    prior = np.diag([1e6, 1e6, 1e-14])
    with pytest.raises(ValueError, match="not positive definite"):
        run(CKFSLAM(), prior, steps)
    sr = run(SRCKFSLAM(), prior, steps)
    s = sr._s.matrix
    assert np.all(np.isfinite(s)) and np.all(s[3:, :3] == 0.0)
    assert np.linalg.svd(s, compute_uv=False).min() > 0.0  # S nonsingular: P = S S^T is PD
    pose, _ = sr.pose()
    for lid, (mean, cov) in sr.landmarks().items():
        np.linalg.cholesky(cov)
        # relative geometry is still recovered to the sensor's precision
        rel = observe(pose, mean)
        true_rel = observe(truth[-1], scenario_landmark(lid))
        assert np.linalg.norm(rel - true_rel) < 1e-3


def scenario_landmark(lid, landmarks=4, seed=0):
    return np.random.default_rng(seed).uniform(-4, 4, (landmarks, 2))[lid]


def test_exact_moments_agree_with_monte_carlo():
    ckf, odometry, _ = small_problem(3, seed=5)
    n = ckf.n
    x, p = ckf.x.copy(), ckf.covariance()
    rng = np.random.default_rng(6)
    v = rng.multivariate_normal(x, p, size=400_000)
    z = observe_many(v[:, :3], v[:, 5:7])
    z_mean, z_cov, cross = exact_moments(measurement_matrix(n, 5), x, p, 2)
    np.testing.assert_allclose(z.mean(axis=0), z_mean, atol=5e-3)
    np.testing.assert_allclose(np.cov(z.T), z_cov, atol=5e-3)
    np.testing.assert_allclose((v - x).T @ (z - z.mean(0)) / len(v), cross.T, atol=5e-3)
    d = rng.multivariate_normal(odometry.delta, odometry.cov, size=len(v))
    moved = compose_many(v[:, :3], d)
    m_mean, m_cov, _ = exact_moments(motion_matrix(n), np.r_[x, odometry.delta],
                                     np.block([[p, np.zeros((n, 3))], [np.zeros((3, n)), odometry.cov]]), 2)
    np.testing.assert_allclose(moved.mean(axis=0), m_mean, atol=5e-3)
    np.testing.assert_allclose(np.cov(moved.T), m_cov, atol=5e-3)


def test_active_subspace_ckf_is_closer_to_the_exact_moments_than_filterpys():
    rows = accuracy_rows()
    for r in rows:
        assert r["ckf pose mean"] <= r["naive pose mean"], r
        assert r["ckf P"] <= r["naive P"], r
        if r["landmarks"] >= 10:  # see results/perf.md: with 2-5 landmarks filterpy's points
            for key in ("z mean", "S", "Pxz"):  # happen to sit better for this measurement
                assert r[f"ckf {key}"] <= r[f"naive {key}"], (key, r)


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="initial_capacity"):
        SRCKFSLAM(initial_capacity=0)
    ckf = CKFSLAM()
    with pytest.raises(ValueError, match="landmark 7 is not in the state"):
        ckf.predicted_measurement(7, np.eye(2))
