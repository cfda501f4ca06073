"""Compatibility of detections with predictions: the squared Mahalanobis distance of each pair,
of a set of pairs taken together, and the chi-square gates they are held to."""

from __future__ import annotations

import functools

import numpy as np

from associators.problem import Detected, Predicted

DEFAULT_PROBABILITY = 0.999  # of a true pairing passing its gate


@functools.lru_cache(maxsize=1024)
def gate(dof: int, probability: float = DEFAULT_PROBABILITY) -> float:
    """The chi-square quantile a squared Mahalanobis distance of `dof` degrees of freedom stays
    below with `probability` (kept: JCBB asks for one per possible set size, every frame)."""
    from scipy import stats  # scipy loads at the first use: a command that only names an associator needs none

    if not 0.0 < probability < 1.0:
        raise ValueError(f"gate: probability must be in (0, 1), got {probability}")
    return float(stats.chi2.ppf(probability, dof))


def individual(predicted: Predicted, detected: Detected) -> np.ndarray:
    """d2 (n, m): each detection's squared Mahalanobis distance to each landmark's prediction,
    under the prediction's own block plus the detection's covariance."""
    nu = detected.z[:, None, :] - predicted.z[None, :, :]  # (n, m, 2)
    m = len(predicted.ids)
    own = predicted.cov.reshape(m, 2, m, 2)[np.arange(m), :, np.arange(m), :]  # (m, 2, 2): each its own block
    s = own[None, :, :, :] + detected.cov[:, None, :, :]  # (n, m, 2, 2)
    return np.einsum("nmi,nmij,nmj->nm", nu, np.linalg.inv(s), nu)


class Joint:
    """The joint squared Mahalanobis distance of a hypothesis (pairs of detection and landmark
    position) grown one pair at a time: the Cholesky factor of its innovation covariance and
    the whitened innovation are extended, O(k^2) a pair, so a search need not refactor."""

    def __init__(self, predicted: Predicted, detected: Detected) -> None:
        self.predicted, self.detected = predicted, detected
        self.pairs: list[tuple[int, int]] = []
        self.chol = np.zeros((0, 0))
        self.white = np.zeros(0)

    @property
    def nis(self) -> float:
        return float(self.white @ self.white)

    def extended(self, i: int, j: int) -> tuple[np.ndarray, np.ndarray] | None:
        """The factor and whitened innovation with (detection i, landmark position j) added; None
        if that covariance is not positive definite (a pairing that repeats a landmark)."""
        from scipy import linalg

        p, d = self.predicted, self.detected
        nu = d.z[i] - p.z[j]
        corner = p.block([j], [j]) + d.cov[i]
        if not self.pairs:
            try:
                chol = np.linalg.cholesky(corner)
            except np.linalg.LinAlgError:
                return None
            return chol, linalg.solve_triangular(chol, nu, lower=True)
        cross = p.block([q for _, q in self.pairs], [j])  # (2k, 2): detections are independent
        x = linalg.solve_triangular(self.chol, cross, lower=True).T  # (2, 2k)
        try:
            m = np.linalg.cholesky(corner - x @ x.T)
        except np.linalg.LinAlgError:
            return None
        k = len(self.white)
        chol = np.zeros((k + 2, k + 2))
        chol[:k, :k], chol[k:, :k], chol[k:, k:] = self.chol, x, m
        white = np.concatenate([self.white, linalg.solve_triangular(m, nu - x @ self.white, lower=True)])
        return chol, white

    def push(self, i: int, j: int, grown: tuple[np.ndarray, np.ndarray]) -> None:
        self.pairs.append((i, j))
        self.chol, self.white = grown

    def pop(self) -> None:
        self.pairs.pop()
        k = 2 * len(self.pairs)
        self.chol, self.white = self.chol[:k, :k], self.white[:k]


def joint_nis(predicted: Predicted, detected: Detected, pairs: list[tuple[int, int]]) -> float:
    """The joint squared Mahalanobis distance of `pairs` (detection, landmark position) together,
    from scratch (the reference `Joint` is tested against)."""
    from scipy import linalg

    if not pairs:
        return 0.0
    det, lm = [i for i, _ in pairs], [j for _, j in pairs]
    nu = (detected.z[det] - predicted.z[lm]).ravel()
    s = predicted.block(lm, lm) + linalg.block_diag(*detected.cov[det])
    return float(nu @ np.linalg.solve(s, nu))
