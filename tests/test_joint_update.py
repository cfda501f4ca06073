"""One joint measurement update per frame (estimators/gaussian.py and the three Kalman-type
filters): exact in the linear-Gaussian case, close to the sequential update otherwise, with
repeated landmarks, the documented order of stages and the exactly symmetric downdate.
The Huber weighting is off here (robust=None): it depends on the state; these check the algebra."""

import numpy as np
import pytest
from test_ckf import kalman_reference, run, scenario

from estimators import Observation, Odometry
from estimators.ckf import CKFSLAM
from estimators.ekf import EKFSLAM
from estimators.gaussian import Stacked, whiten
from estimators.local_area import LocalCovariance
from estimators.square_buffer import subtract_gram
from estimators.srckf import SRCKFSLAM

FILTERS = [EKFSLAM, CKFSLAM, SRCKFSLAM]
TINY = 1e-20  # a heading variance that makes the models linear in the rest of the state


def covariance(est) -> np.ndarray:
    return est.covariance()


def run_sequentially(est, prior_cov, steps):
    """The old per-observation update: each observation in its own `update` call."""
    est.reset(np.zeros(3), prior_cov)
    for odo, obs in steps:
        est.predict(odo)
        for o in obs:
            est.update([o])
    return est


def linear_steps(steps=30, landmarks=6, seed=4):
    odo_cov, obs_cov = np.diag([0.02, 0.01, TINY]), np.array([[0.05, 0.01], [0.01, 0.03]])
    raw = scenario(steps, landmarks, odo_cov=odo_cov, obs_cov=obs_cov, seed=seed)[1]
    # the heading advances by exactly 0.08 per step, so it is known to every filter
    return [(Odometry(o.delta * [1, 1, 0] + [0, 0, 0.08], o.cov), obs) for o, obs in raw]


def test_the_linear_scenario_fuses_several_landmarks_per_update():
    seen, most = set(), 0
    for _, obs in linear_steps():
        most = max(most, sum(o.landmark in seen for o in obs))
        seen |= {o.landmark for o in obs}
    assert most >= 4


@pytest.mark.parametrize("cls", FILTERS)
def test_linear_gaussian_case_equals_a_kalman_filter(cls):
    steps, prior = linear_steps(), np.diag([0.1, 0.2, TINY])
    s, p, index = kalman_reference(0.0, prior[:2, :2], steps)
    rows = np.r_[0:2, 3 : 3 + 2 * len(index)]  # [t, landmarks] in the filters' state
    est = run(cls(robust=None), prior, steps)
    assert est.index == {lid: i + 1 for lid, i in index.items()}
    np.testing.assert_allclose(est.x[rows], s, rtol=0, atol=1e-9)
    np.testing.assert_allclose(covariance(est)[np.ix_(rows, rows)], p, rtol=0, atol=1e-9)


@pytest.mark.parametrize("cls", FILTERS)
def test_joint_equals_sequential_when_linear(cls):
    steps, prior = linear_steps(seed=7), np.diag([0.1, 0.2, TINY])
    joint, seq = run(cls(robust=None), prior, steps), run_sequentially(cls(robust=None), prior, steps)
    assert joint.index == seq.index
    np.testing.assert_allclose(joint.x, seq.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(covariance(joint), covariance(seq), rtol=0, atol=1e-9)


def test_ekf_joint_is_close_to_sequential_when_nonlinear():
    """The joint update linearises every row at the predicted state, the sequential one each
    row after the previous rows' corrections: they differ by a second-order term, so relative
    to the noise level sigma the gap shrinks like sigma (measured: 0.14, 0.016, 0.0016 sigma of
    the trajectory and 1.2e-2, 7e-4, 7e-5 of P's scale for variances scaled by 1e-2, 1e-4,
    1e-6; at the largest, heading sigma 0.01 rad per step, 1.4 cm against errors of 13 cm).
    At 100x that noise the filters themselves drift by ~1 m and so do their differences."""
    gaps, p_gaps = [], []
    for scale in (1e-2, 1e-4, 1e-6):
        odo_cov, obs_cov = scale * np.diag([0.02, 0.02, 0.01]), scale * np.diag([0.04, 0.03])
        truth, steps = scenario(60, 6, odo_cov=odo_cov, obs_cov=obs_cov, seed=3)
        prior = scale * np.diag([0.01, 0.01, 0.01])
        joint, seq = run(EKFSLAM(robust=None), prior, steps), run_sequentially(EKFSLAM(robust=None), prior, steps)
        gap = np.abs(joint.trajectory() - seq.trajectory()).max()
        gaps.append(gap / np.sqrt(scale))
        p_gaps.append(np.abs(joint.covariance() - seq.covariance()).max() / np.abs(seq.covariance()).max())
        if scale == 1e-2:
            error = min(np.abs(est.trajectory()[:, :2] - truth[:, :2]).max() for est in (joint, seq))
            assert gap < 0.2 * error, (gap, error)
    assert gaps[0] > 5 * gaps[1] > 25 * gaps[2] > 0.0, gaps  # not identical: really nonlinear
    assert gaps[2] < 5e-3 and p_gaps[2] < 2e-4, (gaps, p_gaps)
    assert p_gaps[0] > 5 * p_gaps[1] > 25 * p_gaps[2], p_gaps


@pytest.mark.parametrize("cls", FILTERS)
def test_a_landmark_seen_twice_in_a_frame_is_fused_as_two_rows(cls):
    """Linear case: two observations of one landmark in one call equal two calls, both for a
    landmark already in the state and for a new one (augmented from the first sight)."""
    steps, prior = linear_steps(steps=3), np.diag([0.1, 0.2, TINY])
    twice = [Observation(0, [1.0, 0.5], np.diag([0.04, 0.02])), Observation(0, [1.1, 0.4], np.diag([0.03, 0.05]))]
    new = [Observation(99, [2.0, -1.0], np.eye(2) * 0.02), Observation(99, [2.1, -0.9], np.eye(2) * 0.03)]
    together, apart = run(cls(robust=None), prior, steps), run(cls(robust=None), prior, steps)
    assert 0 in together.index and 99 not in together.index
    together.update(twice + new)
    for obs in twice + new:
        apart.update([obs])
    assert together.index == apart.index
    np.testing.assert_allclose(together.x, apart.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(covariance(together), covariance(apart), rtol=0, atol=1e-9)


@pytest.mark.parametrize("cls", FILTERS)
def test_re_observations_are_fused_before_new_landmarks_are_added(cls):
    """The documented order, nonlinear case: a frame [new, known, known] is exactly the known
    ones in one update, then the new one."""
    steps, prior = scenario(5, 4, odo_cov=np.diag([0.02, 0.02, 0.01]), obs_cov=np.eye(2) * 0.04, seed=1)[1], 0.01 * np.eye(3)
    frame = [Observation(50, [1.5, 0.3], 0.02 * np.eye(2)), Observation(1, [0.5, 1.0], 0.05 * np.eye(2)),
             Observation(2, [-1.0, 2.0], 0.05 * np.eye(2))]
    a, b = run(cls(robust=None), prior, steps), run(cls(robust=None), prior, steps)
    a.update(frame)
    b.update(frame[1:])
    b.update(frame[:1])
    assert list(a.index) == list(b.index)
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(covariance(a), covariance(b), rtol=0, atol=1e-12)


def test_stacked_observations_name_each_landmark_once():
    obs = [Observation(k, [float(k), 0.0], (k + 1) * np.eye(2)) for k in range(3)]
    st = Stacked.of(np.array([9, 3, 9]), obs)
    np.testing.assert_array_equal(st.active, [0, 1, 2, 3, 4, 9, 10])
    np.testing.assert_array_equal(st.slots, [1, 0, 1])
    np.testing.assert_array_equal(st.z, [0.0, 0.0, 1.0, 0.0, 2.0, 0.0])
    np.testing.assert_array_equal(st.noise(), np.diag([1.0, 1.0, 2.0, 2.0, 3.0, 3.0]))
    np.testing.assert_allclose(st.noise_sqrt() @ st.noise_sqrt().T, st.noise(), atol=1e-15)


def test_whitened_downdate_is_the_kalman_update_and_names_a_bad_innovation():
    rng = np.random.default_rng(8)
    a = rng.normal(size=(7, 7))
    p, x = a @ a.T + np.eye(7), rng.normal(size=7)
    active = np.array([0, 1, 2, 5, 6])
    h_active, r, nu = rng.normal(size=(4, 5)), np.diag([0.1, 0.2, 0.3, 0.4]), rng.normal(size=4)
    h = np.zeros((4, 7))
    h[:, active] = h_active
    s = h @ p @ h.T + r
    k = p @ h.T @ np.linalg.inv(s)
    want_x, want_p = x + k @ nu, p - k @ s @ k.T
    store = LocalCovariance(p, 7, None)
    store.downdate(active, *whiten(h_active, s, nu, "test S"), x)
    got = store.full()
    np.testing.assert_allclose(x, want_x, atol=1e-12)
    np.testing.assert_allclose(got, want_p, atol=1e-12)
    assert np.array_equal(got, got.T)
    with pytest.raises(ValueError, match="EKF innovation covariance is not positive definite"):
        whiten(h_active[:2], np.array([[1.0, 2.0], [2.0, 1.0]]), np.zeros(2), "EKF innovation covariance")


@pytest.mark.parametrize(("n", "rank", "rows"), [(1, 1, 256), (5, 3, 2), (300, 26, 64), (513, 8, 256), (130, 4, 64), (40, 60, 7)])
def test_subtract_gram_is_exact_and_exactly_symmetric(n, rank, rows):
    rng = np.random.default_rng(n)
    a = rng.normal(size=(n, n))
    target = a @ a.T
    target = target + target.T  # exactly symmetric
    g = rng.normal(size=(n, rank)) * 0.1
    want = target - g @ g.T
    subtract_gram(target, g, rows)
    assert np.array_equal(target, target.T)
    np.testing.assert_allclose(target, want, rtol=0, atol=1e-12 * np.abs(want).max())
