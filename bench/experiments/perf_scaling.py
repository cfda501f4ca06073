"""How the Kalman-type filters scale with the map, and how close the cubature rule gets.

Three measurements, one markdown section (`scaling_section()`, appended to results/perf.md by
`python -m bench.experiments.perf`; `python -m bench.experiments.perf_scaling` writes results/perf_scaling.md alone):
1. seconds per predict + update of one landmark against the state size, for ekf, ckf, srckf and
   filterpy's `CubatureKalmanFilter` on the full state (the naive peer), with the fitted log-log
   slopes and a plot (results/figures/perf_scaling.png);
2. the full Victoria Park run of ekf, ckf and srckf in this one process;
3. predicted moments of the active-subspace CKF and of the full-state CKF against exact Gaussian
   moments (`exact_moments`), on small problems.
Every random draw is seeded; times are medians of repeats.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from filterpy.kalman import CubatureKalmanFilter
from filterpy.kalman.CubatureKalmanFilter import spherical_radial_sigmas

from bench.core.machine import machine_line, package
from bench.core.timing import median_seconds
from estimators import Observation, Odometry, create
from estimators.models import compose, compose_jacobians, observe, rotation, wrap_angle

RESULTS = Path("results")
COMMAND = "python -m bench.experiments.perf_scaling"
OURS = ("ekf", "ckf", "srckf")
# The P-form filters with their local area switched off: every update a downdate of the whole
# P, the cost a local area saves (and what a flush of one costs).
DENSE = {"ekf dense": ("ekf", {"local_landmarks": None}), "ckf dense": ("ckf", {"local_landmarks": None})}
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


def victoria_times(repeats: int = 3) -> dict[str, float]:
    """Median seconds of the full Victoria Park run of each of OURS, in this process."""
    from bench.data import load

    data = load("victoria-park")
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


def plot(times: dict[str, dict[int, float]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for name, series in times.items():
        ks = sorted(series)
        label = "filterpy full-state CKF" if name == "naive" else name
        ax.loglog([3 + 2 * k for k in ks], [series[k] * 1e3 for k in ks], "o-", label=f"{label} (slope {slope(series):.2f})")
    ax.set_xlabel("state size n")
    ax.set_ylabel("ms per predict + update")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


# -- the report -----------------------------------------------------------------------------
def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + ["| " + " | ".join(r) + " |" for r in rows]


def scaling_section() -> str:
    """The markdown section (and results/figures/perf_scaling.png)."""
    times = scaling_times()
    figure = RESULTS / "figures" / "perf_scaling.png"
    plot(times, figure)
    vp = victoria_times()
    acc = accuracy_rows()
    big = max(NAIVE_SIZES)
    lines = [
        "## Cubature filters: cost against the map size, Victoria Park, accuracy",
        "",
        f"Machine: {machine_line([package('filterpy')])}; "
        f"command: `{COMMAND}` (also appended by `python -m bench.experiments.perf`). Medians of repeats; seeds fixed.",
        "",
        "### Seconds per predict + update of one landmark",
        "",
        f"Synthetic map of N random landmarks (`synthetic_map`), n = 3 + 2N; the naive peer is "
        f"filterpy's `CubatureKalmanFilter` on the full state, up to N = {big}. ![scaling]({figure.relative_to(RESULTS)})",
        "",
        "ekf and ckf update a local area around the robot (`estimators.local_area`, Guivant & "
        "Nebot's compressed filter, exact), so re-observing a landmark near the robot costs the "
        "same whatever the map's size; what grows with n there is only the O(n) mean update, and "
        "a write-back of the area into the whole P (O(n^2) per landmark of the area) when the robot "
        "leaves it, which this one-landmark loop never triggers. The dense rows are the same "
        "filters with `local_landmarks=None`: every update a downdate of the whole P, O(n^2); "
        "srckf keeps a square-root factor S and has no local form, so it is always O(n^2).",
        "",
    ]
    rows = []
    for k in SIZES:
        rows.append([str(k), str(3 + 2 * k)] + [
            f"{times[name][k] * 1e3:.2f}" if k in times[name] else "-" for name in (*TIMED, "naive")
        ])
    lines += _table(["N", "n"] + [f"{name} ms" for name in (*TIMED, "naive")], rows)
    top = SIZES[-3:]
    lines += ["", "Fitted log-log slope of time against n:", ""]
    lines += _table(
        ["estimator", "all sizes", f"N >= {top[0]}"],
        [[name, f"{slope(times[name]):.2f}", f"{slope(times[name], top):.2f}" if name != "naive" else "-"]
         for name in (*TIMED, "naive")],
    )
    lines += ["", f"Speed ratio at N = {big} (n = {3 + 2 * big}): naive / ckf = "
              f"{times['naive'][big] / times['ckf'][big]:.0f}x, naive / srckf = "
              f"{times['naive'][big] / times['srckf'][big]:.0f}x.", ""]
    lines += ["### Full Victoria Park run (6968 steps, 3640 observations), one process", ""]
    lines += _table(["estimator", "seconds", "x ekf"], [[n, f"{vp[n]:.2f}", f"{vp[n] / vp['ekf']:.2f}"] for n in OURS])
    lines += [
        "",
        "### Predicted moments against exact Gaussian moments",
        "",
        "Pose + N landmarks just seen from a pose with heading sd 0.3 rad (`small_problem`); exact "
        "moments by Gauss-Hermite quadrature over the heading (`exact_moments`, checked against a "
        "Monte Carlo in tests/test_ckf.py). Prediction: error of the predicted pose mean (norm) and "
        "of the whole predicted covariance (Frobenius, relative). Measurement of landmark 0 from the "
        "same predicted belief: mean error, relative errors of S and Cov(x, z).",
        "",
    ]
    keys = ["pose mean", "P", "z mean", "S", "Pxz"]
    lines += _table(
        ["N", "n"] + [f"{who} {key}" for key in keys for who in ("ckf", "naive")],
        [[str(r["landmarks"]), str(r["n"])] + [f"{r[f'{who} {key}']:.2e}" for key in keys for who in ("ckf", "naive")]
         for r in acc],
    )
    return "\n".join(lines) + "\n"


def main() -> int:
    section = scaling_section()
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "perf_scaling.md").write_text("# Cubature filter scaling\n\n" + section)
    sys.stdout.write(section)
    return 0


if __name__ == "__main__":
    sys.exit(main())
