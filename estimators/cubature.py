"""The cubature algebra shared by the CKF and the SRCKF, as pure functions.

The third-degree spherical-radial rule (Arasaratnam & Haykin 2009) puts 2m equally weighted
points at mean +- sqrt(m) L e_j, L L^T the covariance, on the *active* inputs of a model only
(pose and odometry noise for a motion, m = 6; pose and the k landmarks of a frame for a
measurement, m = 3 + 2k; pose and measurement for a new landmark, m = 5). What a filter needs
from the propagated points is their statistical linear regression y ~ mean + gain (x - x_mean)
+ e with e ~ N(0, noise noise^T): the gain carries every cross-covariance with the untouched
rest of the state exactly (P_y,rest = gain P_active,rest), so a filter pays O(n) per motion and
O(n^2) per update instead of the O(n^3) of points over the whole state.

Headings are averaged after wrapping every point relative to one of them, and every deviation of
a heading is wrapped, so a mean near +-pi is no different from one near 0.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cache

import numpy as np

from estimators.models import compose_many, inverse_observe_many, observe_many, wrap_angle


@dataclass(frozen=True, eq=False)
class Regression:
    """y = f(x, w) ~ mean + gain (x - x_mean) + e, e ~ N(0, noise noise^T).

    gain: d y / d x in the statistical sense (ny x nx, x the state inputs only); noise: a
    square root (ny x k, not triangular) of everything the gain does not explain (the input
    noise w, any additive noise and the nonlinearity seen by the points).
    """

    mean: np.ndarray
    gain: np.ndarray
    noise: np.ndarray

    def covariance(self, input_cov: np.ndarray) -> np.ndarray:
        """Cov(y) for Cov(x) = input_cov: gain input_cov gain^T + noise noise^T, symmetric."""
        cov = self.gain @ input_cov @ self.gain.T + self.noise @ self.noise.T
        return 0.5 * (cov + cov.T)


def tria(a: np.ndarray) -> np.ndarray:
    """A lower-triangular T with T T^T = A A^T, from a QR factorisation of A^T (A is m x k).

    The square-root filters' triangularisation: it never forms A A^T, so the condition number
    is that of A, not its square. The diagonal of T is made non-negative.
    """
    a = np.asarray(a, dtype=float)
    m, k = a.shape
    r = min(m, k)
    h = np.linalg.qr(a.T, mode="raw")[0]  # m x k; its lower triangle is R^T ("raw" skips triu)
    t = np.zeros((m, m))
    t[:, :r] = h[:, :r] * _lower(m, r)
    return t * np.where(np.diagonal(t) < 0.0, -1.0, 1.0)


@cache
def _lower(m: int, r: int) -> np.ndarray:
    return np.tril(np.ones((m, r)))


def tria_upper(a: np.ndarray) -> np.ndarray:
    """An upper-triangular U with U U^T = A A^T (`tria` in reversed order)."""
    return tria(np.asarray(a)[::-1])[::-1, ::-1]


def points(mean: np.ndarray, sqrt_cov: np.ndarray) -> np.ndarray:
    """The 2m cubature points (rows) of N(mean, L L^T): mean + sqrt(m) L e_j, then minus."""
    m = mean.shape[0]
    offsets = np.sqrt(m) * sqrt_cov.T
    return np.concatenate([mean + offsets, mean - offsets])


def weighted_mean(values: np.ndarray, angles: Sequence[int] = ()) -> np.ndarray:
    """The equally weighted mean of the rows of `values`; columns in `angles` are headings,
    wrapped relative to the first row before averaging (the result is wrapped)."""
    mean = values.mean(axis=0)
    for k in angles:
        ref = values[0, k]
        mean[k] = wrap_angle(ref + wrap_angle(values[:, k] - ref).mean())
    return mean


def deviations(values: np.ndarray, mean: np.ndarray, angles: Sequence[int] = ()) -> np.ndarray:
    """values - mean row by row, heading columns wrapped."""
    dev = values - mean
    for k in angles:
        dev[:, k] = wrap_angle(dev[:, k])
    return dev


def regress(
    f: Callable[[np.ndarray], np.ndarray],
    mean: np.ndarray,
    sqrt_cov: np.ndarray,
    *,
    noise: tuple[np.ndarray, np.ndarray] | None = None,
    additive: np.ndarray | None = None,
    angles: Sequence[int] = (),
) -> Regression:
    """The statistical linear regression of y = f([x, w]) through cubature points.

    x ~ N(mean, sqrt_cov sqrt_cov^T) are the state inputs; w ~ N(noise[0], noise[1] noise[1]^T)
    an independent input noise (points span [x, w] jointly); `additive` a square root of noise
    added to y. f maps points (rows) to outputs (rows); output columns in `angles` are headings.
    With D_j = y(+j) - y(-j) and r_j = (y(+j) + y(-j))/2 - y_mean the gain over x is
    D_x L^-1 / (2 sqrt m), which for an affine f is its exact matrix, and the residual square
    root is [D_w / (2 sqrt m), r / sqrt m] (r = 0 for an affine f).
    """
    nx = mean.shape[0]
    if noise is not None:
        w_mean, w_sqrt = noise
        nw = w_mean.shape[0]
        joint_sqrt = np.zeros((nx + nw, nx + nw))
        joint_sqrt[:nx, :nx] = sqrt_cov
        joint_sqrt[nx:, nx:] = w_sqrt
        joint_mean = np.concatenate([mean, w_mean])
    else:
        joint_sqrt, joint_mean = sqrt_cov, mean
    m = joint_mean.shape[0]
    y = f(points(joint_mean, joint_sqrt))
    y_mean = weighted_mean(y, angles)
    dev = deviations(y, y_mean, angles)
    diff = (dev[:m] - dev[m:]).T  # ny x m
    resid = (0.5 * (dev[:m] + dev[m:])).T
    scale = 1.0 / (2.0 * np.sqrt(m))
    gain = np.linalg.solve(sqrt_cov.T, diff[:, :nx].T).T * scale
    parts = [diff[:, nx:] * scale, resid / np.sqrt(m)]
    if additive is not None:
        parts.append(additive)
    return Regression(y_mean, gain, np.hstack(parts))


def motion(pose: np.ndarray, pose_sqrt: np.ndarray, delta: np.ndarray, delta_sqrt: np.ndarray) -> Regression:
    """The pose after `delta`: points over [pose, delta] (m = 6), so the odometry noise goes
    through the model instead of being linearised; the gain is over the pose (3 x 3)."""
    return regress(
        lambda p: compose_many(p[:, :3], p[:, 3:]), pose, pose_sqrt, noise=(delta, delta_sqrt), angles=(2,)
    )


def measurement(
    active: np.ndarray, active_sqrt: np.ndarray, noise_sqrt: np.ndarray, slots: np.ndarray | None = None
) -> Regression:
    """The stacked measurement of landmarks: points over active = [pose, l_1, ..., l_k]
    (m = 3 + 2k), observation j of landmark slots[j] (default: each landmark once, in order),
    additive noise; the gain is the statistical H (2 len(slots) x m) and `noise` a square root
    of R plus the residual."""
    if slots is None:
        slots = np.arange((active.shape[0] - 3) // 2)
    cols = 3 + 2 * np.asarray(slots)[:, None] + np.arange(2)  # each observation's landmark columns

    def observe_all(p: np.ndarray) -> np.ndarray:
        poses = np.repeat(p[:, :3], cols.shape[0], axis=0)
        return observe_many(poses, p[:, cols].reshape(-1, 2)).reshape(p.shape[0], -1)

    return regress(observe_all, active, active_sqrt, additive=noise_sqrt)


def new_landmark(pose: np.ndarray, pose_sqrt: np.ndarray, z: np.ndarray, z_sqrt: np.ndarray) -> Regression:
    """A newly seen landmark in the world: points over [pose, measurement] (m = 5); the gain
    is over the pose (2 x 3) and `noise` carries the measurement noise."""
    return regress(
        lambda p: inverse_observe_many(p[:, :3], p[:, 3:]), pose, pose_sqrt, noise=(z, z_sqrt)
    )


def cholesky(cov: np.ndarray, what: str) -> np.ndarray:
    """The lower Cholesky factor of `cov`, or a ValueError naming `what` and its eigenvalues."""
    try:
        return np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        eig = np.linalg.eigvalsh(0.5 * (cov + cov.T))
        raise ValueError(f"{what} is not positive definite (eigenvalues {eig.tolist()})") from None
