"""One outlier policy for every estimator (issue 12, item 1): the weights are GTSAM's own
M-estimators, the filters weigh an innovation exactly as GTSAM's robust noise model weighs the
same residual under the same covariance, and each kind acts in the filters as it should."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest

from estimators import Observation, Odometry
from estimators.ekf import EKFSLAM
from estimators.factors import kernel
from estimators.gaussian import Stacked
from estimators.models import observe
from estimators.robust import DEFAULT_THRESHOLDS, KINDS, NONE, Robust, robust_of

POLICIES = [Robust(kind, k) for kind in DEFAULT_THRESHOLDS for k in (None, 0.8, 3.0)]
COV = np.diag([0.02, 0.01]) ** 2


@pytest.mark.parametrize("policy", POLICIES, ids=str)
def test_each_weight_is_gtsams_m_estimator(policy):
    estimator = kernel(policy)
    for d in np.linspace(0.0, 12.0, 97):
        assert policy.weight(d) == pytest.approx(estimator.weight(d), rel=1e-12, abs=1e-15), (str(policy), d)


def _filter(policy: Robust) -> EKFSLAM:
    est = EKFSLAM(robust=policy, local_landmarks=None)
    est.reset(np.zeros(3), np.diag([0.01, 0.01, 0.004]))
    est.update([Observation(7, [2.0, 1.0], COV)])
    est.predict(Odometry(np.array([0.5, 0.0, 0.1]), np.diag([0.02, 0.02, 0.01]) ** 2))
    return est


@pytest.mark.parametrize("policy", POLICIES, ids=str)
def test_a_filter_weighs_an_innovation_as_gtsam_weighs_the_same_residual(policy):
    est = _filter(policy)
    pose, _ = est.pose()
    (lm, _), = est.landmarks().values()
    for shift in ([0.01, 0.0], [0.03, -0.02], [0.2, 0.1], [1.0, 2.0]):
        obs = Observation(7, observe(pose, lm) + np.array(shift), COV)
        st = Stacked.of(np.array([est.index[7]]), [obs])
        h, innovation = est._linearise(st)
        s = h @ est.covariance()[np.ix_(st.active, st.active)] @ h.T + COV  # the innovation's covariance
        gaussian = gtsam.noiseModel.Gaussian.Covariance(s)
        robust = gtsam.noiseModel.Robust.Create(kernel(policy), gaussian)
        expected = robust.weight(gaussian.whiten(innovation))
        assert est._weights(st, (h, innovation), est._projected(st, (h, innovation)) + st.noise())[0] == pytest.approx(expected, rel=1e-9), (str(policy), shift)


def test_tukey_leaves_a_gross_outlier_out_and_huber_bounds_its_pull():
    far = None
    moved = {}
    for policy in (NONE, Robust("huber"), Robust("cauchy"), Robust("tukey")):
        est = _filter(policy)
        before = est.pose()[0]
        (lm, _), = est.landmarks().values()
        far = observe(before, lm) + np.array([1.5, -1.0])  # tens of sigmas off
        est.update([Observation(7, far, COV)])
        moved[policy.kind] = np.linalg.norm(est.pose()[0][:2] - before[:2])
        assert est.rejected == (1 if policy.kind == "tukey" else 0)
        assert est.downweighted == (0 if policy.kind == "none" else 1)
    assert moved["tukey"] == 0.0
    assert 0 < moved["cauchy"] < moved["huber"] < moved["none"]


def test_policies_are_spelled_and_checked():
    assert [str(Robust.parse(t)) for t in ("none", "huber", "cauchy:2", "tukey:4.5")] == \
        ["none", "huber:1.345", "cauchy:2", "tukey:4.5"]
    assert Robust.parse(str(Robust("cauchy", 1.7))) == Robust("cauchy", 1.7)
    assert str(Robust("huber", 1.3450001)) != str(Robust("huber", 1.345))  # the spelling keys the run cache
    assert set(KINDS) == {"none", *DEFAULT_THRESHOLDS}
    assert robust_of(None, "x") == NONE and robust_of("huber", "x") == Robust("huber", 1.345)
    for bad, said in (("welsch", "unknown kind 'welsch'"), ("huber:0", "> 0"), ("huber:x", "not a number"),
                      ("none:1", "takes no threshold"), ("tukey:inf", "> 0")):
        with pytest.raises(ValueError, match=said):
            Robust.parse(bad)
    with pytest.raises(ValueError, match="EKFSLAM robust: outlier policy: unknown kind"):
        EKFSLAM(robust="welsch")
    with pytest.raises(ValueError, match="EKFSLAM robust: expected an outlier policy"):
        EKFSLAM(robust=1.345)


def test_gtsams_indeterminate_system_becomes_one_line_naming_the_variable():
    from estimators.factors import IndeterminateError, explained

    gtsam_text = ("\nIndeterminate linear system detected while working near variable\n7782220156096217350 "
                  "(Symbol: l262).\n\nThrown when a linear system is ill-posed. " + "More text. " * 40)

    @explained
    def solve(text):
        raise RuntimeError(text)

    with pytest.raises(IndeterminateError) as said:
        solve(gtsam_text)  # as GTSAM words it, across lines
    assert str(said.value).startswith("GTSAM: the linear system is indeterminate near landmark 262:")
    assert "\n" not in str(said.value) and len(str(said.value)) < 200
    with pytest.raises(RuntimeError, match="^something else$"):
        solve("something else")
