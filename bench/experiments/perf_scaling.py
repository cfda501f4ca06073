"""How the Kalman-type filters scale with the map, and how close the cubature rule gets.

`run_scaling()` makes three measurements and returns them as a `ScalingResult` (its section
and plot are drawn by `bench.reports.perf`; `vslam-bench perf` appends it to results/perf.md,
`vslam-bench perf --scaling-only` writes results/perf_scaling.md alone):
1. seconds per predict + update of one landmark against the state size, for ekf, ckf, srckf and
   filterpy's `CubatureKalmanFilter` on the full state (the naive peer), with the fitted log-log
   slopes (`slope`);
2. the full Victoria Park run of ekf, ckf and srckf in this one process;
3. predicted moments of the active-subspace CKF and of the full-state CKF against exact Gaussian
   moments (`exact_moments`), on small problems.
Every random draw is seeded; times are medians of repeats.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import CubatureKalmanFilter
from filterpy.kalman.CubatureKalmanFilter import spherical_radial_sigmas

from bench.core.timing import median_seconds
from bench.data import Dataset, load
from estimators import Observation, Odometry, create
from estimators.models import compose, compose_jacobians, observe, rotation, wrap_angle

VICTORIA = "victoria-park"
OURS = ("ekf", "ckf", "srckf")
# The filters with their local area switched off: every update a downdate of the whole P (or
# S), the cost a local area saves (and what a flush of one costs).
DENSE = {name + " dense": (name, {"local_landmarks": None}) for name in OURS}
TIMED = (*OURS, *DENSE)


def make(name: str):
    """A new estimator of TIMED by its label."""
    registered, params = DENSE.get(name, (name, {}))
    return create(registered, **params)
SIZES = (50, 100, 200, 400, 800, 1400, 2000)
NAIVE_SIZES = (50, 100, 200, 400)


# -- the naive peer -------------------------------------------------------------------------
def _move(x: np.ndarray, dt: float, delta: np.ndarray) -> np.ndarray:
    out = x.copy()
    moved = compose(x[:3], delta)
    out[:2] = moved[:2]
    out[2] = x[2] + wrap_angle(moved[2] - x[2])  # continuous: filterpy averages headings plainly
    return out


def _observe(x: np.ndarray, offset: int) -> np.ndarray:
    return observe(x[:3], x[offset : offset + 2])


class FullStateCKF:
    """filterpy's CubatureKalmanFilter over the whole SLAM state (2n points, O(n^3) a step).

    Its only noise model is additive, so the odometry noise enters linearised at the mean
    (G Q G^T). filterpy's update reuses the points of the last prediction, which miss Q; we
    redraw them from the current belief before each update, which is the textbook CKF.
    """

    def __init__(self, x: np.ndarray, cov: np.ndarray, index: dict[int, int]) -> None:
        n = x.shape[0]
        self.kf = CubatureKalmanFilter(dim_x=n, dim_z=2, dt=1.0, hx=_observe, fx=_move)
        self.kf.x = np.array(x, dtype=float).reshape(n, 1)  # filterpy works with a column
        self.kf.P = np.array(cov, dtype=float)
        self.index = dict(index)

    @classmethod
    def like(cls, est) -> FullStateCKF:
        """A full-state CKF holding the belief of a filter with `covariance()` (ckf, srckf)."""
        return cls(est.x, est.covariance(), est.index)

    @property
    def x(self) -> np.ndarray:
        """The state mean (n,)."""
        return self.kf.x.ravel()

    def predict(self, odometry: Odometry) -> None:
        g = compose_jacobians(self.x[:3], odometry.delta)[1]
        q = np.zeros_like(self.kf.P)
        q[:3, :3] = g @ odometry.cov @ g.T
        self.kf.Q = q
        self.kf.predict(fx_args=(odometry.delta,))
        self.kf.x[2] = wrap_angle(self.kf.x[2])

    def update(self, observations: Sequence[Observation]) -> None:
        for obs in observations:
            self.kf.sigmas_f = spherical_radial_sigmas(self.kf.x, self.kf.P)
            self.kf.update(obs.xy[:, None], R=obs.cov, hx_args=(self.index[obs.landmark],))

    def predicted_measurement(self, landmark: int, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Mean, covariance (noise included) and Cov(state, z) of the full-state points."""
        pts = spherical_radial_sigmas(self.kf.x, self.kf.P)
        z = np.array([_observe(p, self.index[landmark]) for p in pts])
        z_mean = z.mean(axis=0)
        dz, dx = z - z_mean, pts - self.x
        return z_mean, dz.T @ dz / len(pts) + cov, dx.T @ dz / len(pts)


# -- exact moments --------------------------------------------------------------------------
def exact_moments(
    affine: Callable[[float], np.ndarray], mean: np.ndarray, cov: np.ndarray, heading: int, order: int = 80
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean, covariance and Cov(y, v) of y = affine(v[heading]) @ v, v ~ N(mean, cov).

    For a fixed heading both SLAM models are linear in the rest (t + R(theta) d,
    R(theta)^T (l - t)), so Gauss-Hermite quadrature over the heading alone (`order` nodes)
    with the exact conditional Gaussian of the rest gives the moments to rounding.
    """
    nodes, weights = np.polynomial.hermite.hermgauss(order)
    weights = weights / np.sqrt(np.pi)
    sd = np.sqrt(cov[heading, heading])
    gain = cov[:, heading] / cov[heading, heading]
    cond_cov = cov - np.outer(gain, cov[heading])
    means, covs, crosses, v_means = [], [], [], []
    for t in mean[heading] + np.sqrt(2.0) * sd * nodes:
        m = affine(t)
        v_mean = mean + gain * (t - mean[heading])
        means.append(m @ v_mean)
        covs.append(m @ cond_cov @ m.T)
        crosses.append(m @ cond_cov)
        v_means.append(v_mean)
    means, v_means = np.array(means), np.array(v_means)
    y_mean = weights @ means
    dy, dv = means - y_mean, v_means - mean
    y_cov = np.tensordot(weights, np.array(covs), 1) + (weights * dy.T) @ dy
    cross = np.tensordot(weights, np.array(crosses), 1) + (weights * dy.T) @ dv
    return y_mean, y_cov, cross


def motion_matrix(n: int) -> Callable[[float], np.ndarray]:
    """The pose after the step as affine(theta) @ [state (n), delta (3)]."""

    def affine(theta: float) -> np.ndarray:
        m = np.zeros((3, n + 3))
        m[:2, :2] = np.eye(2)
        m[:2, n : n + 2] = rotation(theta)
        m[2, 2] = m[2, n + 2] = 1.0
        return m

    return affine


def measurement_matrix(n: int, offset: int) -> Callable[[float], np.ndarray]:
    """The measurement of the landmark at `offset` as affine(theta) @ state."""

    def affine(theta: float) -> np.ndarray:
        m = np.zeros((2, n))
        r_t = rotation(theta).T
        m[:, :2] = -r_t
        m[:, offset : offset + 2] = r_t
        return m

    return affine


def small_problem(landmarks: int, seed: int, heading_sd: float = 0.3):
    """A CKF holding pose + `landmarks` just seen from a pose with a large heading
    uncertainty (strong heading-landmark correlations), with an odometry step and R."""
    rng = np.random.default_rng(seed)
    ckf = create("ckf")
    ckf.reset([1.0, -2.0, 0.4], np.diag([0.04, 0.03, heading_sd**2]))
    r = np.diag([0.02, 0.03])
    ckf.update([Observation(i, rng.uniform(-8, 8, 2), r) for i in range(landmarks)])
    odometry = Odometry([1.0, 0.2, 0.3], np.diag([0.02, 0.01, 0.02]))
    return ckf, odometry, r


def accuracy_rows(sizes: Sequence[int] = (2, 5, 10, 20), seed: int = 0) -> list[dict[str, float]]:
    """Relative errors of both CKFs against `exact_moments`, for a prediction and for the
    measurement of landmark 0 after it (mean: the norm of the error; covariances: Frobenius,
    relative to the exact one)."""
    rows = []
    for k in sizes:
        ckf, odometry, r = small_problem(k, seed)
        n = 3 + 2 * k
        naive = FullStateCKF.like(ckf)
        v_mean = np.concatenate([naive.x, odometry.delta])
        v_cov = np.zeros((n + 3, n + 3))
        v_cov[:n, :n] = naive.kf.P
        v_cov[n:, n:] = odometry.cov
        pose, pose_cov, pose_cross = exact_moments(motion_matrix(n), v_mean, v_cov, 2)
        exact_p = naive.kf.P.copy()
        exact_p[:3] = pose_cross[:, :n]
        exact_p[:, :3] = pose_cross[:, :n].T
        exact_p[:3, :3] = pose_cov
        ckf.predict(odometry)
        naive.predict(odometry)
        row: dict[str, float] = {"landmarks": k, "n": n}
        for name, est_x, est_p in (("ckf", ckf.pose()[0], ckf.covariance()), ("naive", naive.x, naive.kf.P)):
            err = est_x[:3] - pose
            err[2] = wrap_angle(err[2])
            row[f"{name} pose mean"] = float(np.linalg.norm(err))
            row[f"{name} P"] = float(np.linalg.norm(est_p - exact_p) / np.linalg.norm(exact_p))
        # the measurement of landmark 0 from the same predicted belief
        z, s, p_zx = exact_moments(measurement_matrix(n, 3), ckf.x, ckf.covariance(), 2)
        for name, est in (("ckf", ckf), ("naive", FullStateCKF.like(ckf))):
            z_hat, s_hat, p_xz = est.predicted_measurement(0, r)
            row[f"{name} z mean"] = float(np.linalg.norm(z_hat - z))
            row[f"{name} S"] = float(np.linalg.norm(s_hat - s - r) / np.linalg.norm(s + r))
            row[f"{name} Pxz"] = float(np.linalg.norm(p_xz - p_zx.T) / np.linalg.norm(p_zx))
        rows.append(row)
    return rows


# -- timing ---------------------------------------------------------------------------------
def synthetic_map(make: Callable[[], object], landmarks: int, seed: int = 0):
    """A filter holding `landmarks` random landmarks (all seen from the start, then a few
    steps of re-observation so that the covariance is dense), and the step to time."""
    rng = np.random.default_rng(seed)
    truth = rng.uniform(-40.0, 40.0, (landmarks, 2))
    r = np.diag([0.05, 0.05])
    est = make()
    est.reset(np.zeros(3), np.diag([0.01, 0.01, 0.001]))
    est.update([Observation(i, truth[i] + rng.normal(0, 0.2, 2), r) for i in range(landmarks)])
    odometry = Odometry([0.5, 0.0, 0.01], np.diag([0.01, 0.01, 0.001]))
    for k in range(3):
        est.predict(odometry)
        est.update([Observation(k, truth[k] + rng.normal(0, 0.2, 2), r)])
    return est, odometry, Observation(landmarks // 2, truth[landmarks // 2], r)


def time_step(est, odometry: Odometry, obs: Observation, repeats: int) -> float:
    """Median seconds of one predict + one update of a known landmark."""

    def step() -> None:
        est.predict(odometry)
        est.update([obs])

    return median_seconds(step, repeats)


def scaling_times(sizes: Sequence[int] = SIZES, naive_sizes: Sequence[int] = NAIVE_SIZES) -> dict[str, dict[int, float]]:
    """Median seconds per step: estimator -> landmarks -> seconds."""
    out: dict[str, dict[int, float]] = {name: {} for name in (*TIMED, "naive")}
    for k in sizes:
        for name in TIMED:
            est, odometry, obs = synthetic_map(lambda: make(name), k)
            out[name][k] = time_step(est, odometry, obs, repeats=15 if k <= 400 else 7)
            if name == "ckf" and k in naive_sizes:
                naive = FullStateCKF.like(est)
                out["naive"][k] = time_step(naive, odometry, obs, repeats=3)
            del est
    return out


def slope(times: dict[int, float], sizes: Sequence[int] | None = None) -> float:
    """The least-squares slope of log(seconds) against log(n), n = 3 + 2 landmarks."""
    ks = [k for k in (sizes or times) if k in times]
    return float(np.polyfit(np.log([3 + 2 * k for k in ks]), np.log([times[k] for k in ks]), 1)[0])


def full_run_times(data: Dataset, repeats: int = 3) -> dict[str, float]:
    """Median seconds of the full run of each of OURS over `data`, in this process."""
    out = {}
    for name in OURS:
        times = []
        for _ in range(repeats):
            est = create(name)
            t0 = time.perf_counter()
            data.drive(est)
            times.append(time.perf_counter() - t0)
        out[name] = float(np.median(times))
    return out


@dataclass(frozen=True)
class ScalingResult:
    """The three measurements of `run_scaling`."""

    sizes: tuple[int, ...]  # map sizes N (landmarks) timed for TIMED
    naive_sizes: tuple[int, ...]  # those also timed for the naive peer
    times: dict[str, dict[int, float]]  # TIMED and "naive" -> N -> median seconds per predict + update
    full_run_dataset: str  # the data set of the full runs (its name), its steps and observations
    full_run_steps: int
    full_run_observations: int
    full_runs: dict[str, float]  # each of OURS -> median seconds of its full run, in this process
    accuracy: tuple[dict[str, float], ...]  # `accuracy_rows`


def run_scaling(sizes: Sequence[int] = SIZES, naive_sizes: Sequence[int] = NAIVE_SIZES, dataset: str = VICTORIA,
                repeats: int = 3) -> ScalingResult:
    """Per-update times at `sizes` (the naive peer at `naive_sizes`), `repeats` full runs over the
    data set `dataset` (a `bench.data.load` spec) and the accuracy rows."""
    times = scaling_times(sizes, naive_sizes)
    data = load(dataset)
    full_runs = full_run_times(data, repeats)
    return ScalingResult(tuple(sizes), tuple(naive_sizes), times, data.name, len(data.steps), data.n_observations,
                         full_runs, tuple(accuracy_rows()))
