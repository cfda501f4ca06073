"""Fixed-lag smoothing and mapping: the factors of `estimators.factors` (the same odometry and xy
factors, noise models, keys X(k) / L(id) and outlier policy as iSAM2 and the batch optimum) in
GTSAM's fixed-lag smoother, which keeps the variables of the last `lag` seconds and marginalises
the older ones out, between a filter (which marginalises every pose at once) and a full smoother
(which marginalises none).

Time: the messages carry none, so step k is at k * `step_seconds` (default: the simulated
building's frame period, 0.15 m at 0.93 m/s; a data set of another rate sets its own). A pose
is stamped with its step's time; a landmark with the time it was last seen, so it stays in the
window while it is seen and leaves it `lag` seconds after its last sighting.

The answer: a pose that has left the window keeps the estimate (and marginal covariance) it had
at the last update before it left: what the fixed-lag smoother said of it last; the poses still
inside have the window's current estimate. `trajectory()` is that path, `trajectory_covariances()`
those covariances (their NEES is the fixed-lag answer's); `pose()` is the window's newest pose,
the online answer. Landmarks alike: one that has left keeps its last estimate.

A landmark seen again after it left starts afresh (`reobserved="new"`, the default): a new
variable under its key, with no prior. That is the consistent choice. When it left, what its
sightings said went into the marginal factor on the window, so a prior made from its last
estimate and covariance would count those sightings a second time, as if independent of the
window they are already in, and make every estimate after the loop closure overconfident. Keeping
every landmark in the window instead (only poses marginalised) would be exact, but marginalising
the poses then couples every landmark to every other in one dense block that iSAM2 refactors at
every update, the cost the filters escape only through their local-area update (measured on the
building at a 10 s lag: 40.6 s for its first 1,500 steps and 451 landmarks, against 4.4 s, and
growing with the map). So the fixed-lag smoother closes loops only within its lag.
`reobserved="prior"` re-adds the landmark with that prior anyway (what the loop closure is worth
to it, at the price of the double count), as a comparison.

The smoother is gtsam_unstable's IncrementalFixedLagSmoother: iSAM2 on the window, which
marginalises through iSAM2's leaves. What leaves the window is final, and there is no settle to
mend it as iSAM2 has, so it relinearises every variable that moved by more than 1 mm or 1 mrad
(`relinearize_threshold` 0.001, at every update), where iSAM2's coarse 0.1 left the window at
its dead-reckoning linearisation (the building, seed 0, 10 s lag: RMSE 0.256 m at 0.1, 0.110 at
0.01, 0.050 at 0.001, 0.0496 at 0; GTSAM's BatchFixedLagSmoother, Levenberg-Marquardt to
convergence on the same window, also 0.0496, in three times the time, both by Cholesky). It
factorises by QR: a window that has forgotten the map knows its absolute place ever less while
its steps stay sharp (on Victoria Park a condition number of 5e8 by step 2,734), and there
Cholesky declares the system indeterminate; QR costs about twice as much (the 10 s lag on the
building: 24.5 s against 12.0 s). The batch smoother is not offered: its marginals, which the
answer needs, come from Python only through `gtsam.Marginals`, which eliminates by Cholesky and
fails there.

Every update() hands its step to the smoother (a query between predict() and update() hands
the pending step over early). `pose_covariance_every` = 50: the runner reads the online answer
as often as it reads iSAM2's, its marginal counted in the seconds as iSAM2's is, so that their
seconds compare (at every step it added 3 s to the 12 s of a 10 s lag on the building, by
Cholesky). Of its seconds, the marginal covariance of each variable as it leaves the window
(`trajectory_covariances()` needs it then, it is gone after) takes a large share: 43 % at a 30 s
lag on the building's first 1,200 steps, where iSAM2 computes its covariances after the run.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import gtsam
import numpy as np

from estimators.factors import (
    GraphBuilder,
    explained,
    joint_state,
    landmark_key,
    noise,
    landmark_marginals,
    observed_from,
    online_pose,
    pose_array,
    pose_key,
    pose_marginal,
    time_series,
)
from estimators.messages import Observation, Odometry
from estimators.robust import DEFAULT, Robust, robust_of

BUILDING_STEP_SECONDS = 0.15 / 0.93  # the simulated building's frame period (bench.sim.route: STEP / SPEED)
REOBSERVED = ("new", "prior")
ONLINE_EVERY = 50  # steps between the online answers the runner records (as iSAM2's update_every)


def _is_pose(key: int) -> bool:
    return chr(gtsam.symbolChr(key)) == "x"


class FixedLagSLAM:
    """Fixed-lag smoothing and mapping through GTSAM's IncrementalFixedLagSmoother.

    lag: seconds of history the window keeps (> 0; the studied range is 1-30 s);
    step_seconds: the time of one step (> 0; default the building's frame period);
    reobserved: a landmark seen again after it left the window: "new" (a fresh variable, the
    consistent choice) or "prior" (re-added with a prior from its last estimate; it double
    counts), see the module docstring;
    relinearize_threshold, relinearize_skip: its iSAM2's settings (see `ISAM2SLAM` and the
    module docstring: fine, and considered at every update);
    robust: the outlier policy on every observation, as GTSAM's M-estimator (see `ISAM2SLAM`).
    """

    def __init__(
        self,
        *,
        lag: float = 10.0,
        step_seconds: float = BUILDING_STEP_SECONDS,
        reobserved: str = "new",
        relinearize_threshold: float = 0.001,
        relinearize_skip: int = 1,
        robust: Robust | str | None = DEFAULT,
    ) -> None:
        for key, value in (("lag", lag), ("step_seconds", step_seconds)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"FixedLagSLAM {key}: must be a number of seconds > 0 (the studied lags are 1-30 s), "
                                 f"got {value!r}")
        if reobserved not in REOBSERVED:
            raise ValueError(f"FixedLagSLAM reobserved: {reobserved!r} is not one of {', '.join(REOBSERVED)}")
        if relinearize_skip < 1:
            raise ValueError(f"FixedLagSLAM relinearize_skip: must be >= 1, got {relinearize_skip}")
        self.lag = float(lag)
        self.step_seconds = float(step_seconds)
        self.reobserved = reobserved
        self.pose_covariance_every = ONLINE_EVERY
        self.params = gtsam.ISAM2Params()
        self.params.setRelinearizeThreshold(float(relinearize_threshold))
        self.params.relinearizeSkip = int(relinearize_skip)
        self.params.setFactorization("QR")
        self.graph = GraphBuilder(robust_of(robust, "FixedLagSLAM"))
        self.reset(self.graph.prior_pose, self.graph.prior_cov)

    # -- the Estimator protocol -------------------------------------------------------------
    def reset(self, pose, cov) -> None:
        self.graph.reset(pose, cov)
        self.smoother = gtsam.IncrementalFixedLagSmoother(self.lag, self.params)
        self._stamps: dict[int, float] = {}  # key -> timestamp of every variable in the window
        self._seen_now: set[int] = set()  # landmarks sighted since the last hand-over
        self._left_poses: list[tuple[np.ndarray, np.ndarray]] = []  # X(0), X(1), ... as they left
        self._left_landmarks: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # id -> as it left, until seen again

    def predict(self, odometry: Odometry) -> None:
        self.graph.add_odometry(odometry)

    @explained
    def update(self, observations: Sequence[Observation]) -> None:
        self.graph.add_observations(observations)
        self._seen_now.update(obs.landmark for obs in observations)
        self._hand_over()

    @explained
    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The window's newest pose and its marginal covariance (the online answer)."""
        self._hand_over()
        return online_pose(self.smoother, self.graph.step)

    @explained
    def landmarks(self) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        self._hand_over()
        inside = [lid for lid in self.graph.landmark_ids if landmark_key(lid) in self._stamps]
        out = dict(self._left_landmarks)
        out.update(landmark_marginals(self.smoother.calculateEstimate(), self.smoother.marginalCovariance, inside))
        return {lid: (mean.copy(), cov.copy()) for lid, (mean, cov) in sorted(out.items())}

    @explained
    def predicted(self, ids: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """What the window expects to observe of the landmarks `ids` from its newest pose (see
        `estimators.factors.predicted_observations`): those inside it through its iSAM2's joint
        marginal, cross terms included; one that has left through the estimate and covariance it
        left with, uncorrelated with the rest (its cross terms went into the window's marginal
        factor, out of reach), as its next sighting will find it: afresh."""
        self._hand_over()
        missing = [i for i in ids if landmark_key(i) not in self._stamps and i not in self._left_landmarks]
        if missing:
            raise KeyError(f"predicted: landmarks {missing} are not in the graph, nor have they left it")
        if len(ids) == 0:
            return np.zeros((0, 2)), np.zeros((0, 0))
        inside = [i for i in ids if landmark_key(i) in self._stamps]
        left = [i for i in ids if landmark_key(i) not in self._stamps]
        state, cov = joint_state(self.smoother.getISAM2(), self.graph.step, inside)
        if left:
            state = np.concatenate([state, *(self._left_landmarks[i][0] for i in left)])
            cov = np.pad(cov, (0, 2 * len(left)))
            for k, i in enumerate(left, start=len(inside)):
                cov[3 + 2 * k:5 + 2 * k, 3 + 2 * k:5 + 2 * k] = self._left_landmarks[i][1]
        z, s = observed_from(state, cov)
        at = [(inside + left).index(i) for i in ids]  # back to the order asked for
        rows = np.ravel([[2 * k, 2 * k + 1] for k in at])
        return z[at], s[np.ix_(rows, rows)]

    @explained
    def trajectory(self) -> np.ndarray:
        self._hand_over()
        left = np.array([mean for mean, _ in self._left_poses]).reshape(-1, 3)
        inside = [pose_key(k) for k in range(len(self._left_poses), self.graph.step + 1)]
        return np.vstack([left, time_series(inside, self.smoother.calculateEstimate())])

    @explained
    def trajectory_covariances(self) -> np.ndarray:
        """(T + 1, 3, 3): each pose's marginal covariance as it left the window, or the window's
        current one for the poses still inside."""
        self._hand_over()
        values, marginal = self.smoother.calculateEstimate(), self.smoother.marginalCovariance
        inside = [pose_marginal(values, marginal, k)[1] for k in range(len(self._left_poses), self.graph.step + 1)]
        return np.array([cov for _, cov in self._left_poses] + inside).reshape(-1, 3, 3)

    # -- the window ---------------------------------------------------------------------------
    def _hand_over(self) -> None:
        """Give the smoother what is pending, with the timestamps of its new variables and of
        the landmarks seen again; first record the last estimate of what this update will
        marginalise (every key stamped before the newest time minus the lag, GTSAM's rule)."""
        if not self.graph.pending:
            return
        now = self.graph.step * self.step_seconds
        readmitted = [lid for lid in self._seen_now if lid in self._left_landmarks]
        factors, values = self.graph.take()
        for lid in readmitted:
            mean, cov = self._left_landmarks.pop(lid)
            if self.reobserved == "prior":
                factors.add(gtsam.PriorFactorPoint2(landmark_key(lid), mean, noise(cov)))
        stamps = {landmark_key(lid): now for lid in self._seen_now}
        for key in values.keys():
            if _is_pose(key):
                stamps[key] = gtsam.symbolIndex(key) * self.step_seconds
        self._seen_now = set()
        self._stamps.update(stamps)
        cutoff = max(self._stamps.values()) - self.lag
        leaving = sorted((key for key, stamp in self._stamps.items() if stamp < cutoff), key=self._stamps.get)
        if leaving:
            self._record(leaving)
        self.smoother.update(factors, values, stamps)
        for key in leaving:
            del self._stamps[key]
        if len(self.smoother.timestamps()) != len(self._stamps):
            raise RuntimeError(f"FixedLagSLAM: the smoother keeps {len(self.smoother.timestamps())} variables, "
                               f"expected {len(self._stamps)}")
        self.graph.guess = pose_array(self.smoother.calculateEstimatePose2(pose_key(self.graph.step)))

    def _record(self, leaving: list[int]) -> None:
        """Keep the current estimate and marginal covariance of the keys about to leave."""
        values, marginal = self.smoother.calculateEstimate(), self.smoother.marginalCovariance
        for key in leaving:
            index = int(gtsam.symbolIndex(key))
            if _is_pose(key):
                if index != len(self._left_poses):
                    raise RuntimeError(f"FixedLagSLAM: pose {index} left the window before pose {len(self._left_poses)}")
                self._left_poses.append(pose_marginal(values, marginal, index))
            else:
                self._left_landmarks.update(landmark_marginals(values, marginal, [index]))
                self.graph.drop_landmark(index)
