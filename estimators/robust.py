"""The outlier policy every built-in estimator applies alike: an M-estimator's weight on each
observation's whitened residual, one definition shared by the filters and the smoothers.

A residual r with covariance C is whitened to C^(-1/2) r; its length d is in sigmas. The
filters whiten the innovation by its predicted covariance S = H P H^T + R and fuse an
observation of weight w with its covariance R / w (the reweighted innovation covariance; w = 0
leaves it out); the smoothers hand GTSAM the same kernel with the same threshold
(gtsam.noiseModel.Robust, which weighs the residual whitened by R), so a policy means one thing
in every row. The weights are GTSAM's own definitions (`gtsam.noiseModel.mEstimator`), with its
default thresholds: 95 % efficiency for a one-dimensional Gaussian.

    none    w = 1
    huber   w = 1 for d <= k, else k / d
    cauchy  w = 1 / (1 + (d / k)^2)
    tukey   w = (1 - (d / k)^2)^2 for d <= k, else 0
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

KINDS = ("none", "huber", "cauchy", "tukey")
DEFAULT_THRESHOLDS = {"huber": 1.345, "cauchy": 2.3849, "tukey": 4.6851}


@dataclass(frozen=True)
class Robust:
    """An outlier policy: the kernel's kind (KINDS) and threshold k in sigmas (None for none).
    `str` gives its spelling on the command line, "huber:1.345" or "none"."""

    kind: str = "none"
    threshold: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"outlier policy: unknown kind {self.kind!r}; known: {', '.join(KINDS)}")
        if self.kind == "none":
            if self.threshold is not None:
                raise ValueError(f"outlier policy none takes no threshold, got {self.threshold!r}")
            return
        k = DEFAULT_THRESHOLDS[self.kind] if self.threshold is None else self.threshold
        if isinstance(k, bool) or not isinstance(k, (int, float)) or not 0 < k < float("inf"):
            raise ValueError(f"outlier policy {self.kind}: the threshold must be a number of sigmas > 0, got {k!r}")
        object.__setattr__(self, "threshold", float(k))

    @classmethod
    def parse(cls, text: str) -> Robust:
        """"none", "huber", "huber:2.5" (kind, then optionally ":" and the threshold in sigmas)."""
        kind, _, k = text.strip().partition(":")
        if not k:
            return cls(kind)
        try:
            value = float(k)
        except ValueError:
            raise ValueError(f"outlier policy {text!r}: the threshold {k!r} is not a number") from None
        return cls(kind, value)

    @property
    def active(self) -> bool:
        return self.kind != "none"

    def weight(self, d: np.ndarray) -> np.ndarray:
        """The weight of each whitened residual length `d` (sigmas, >= 0)."""
        d = np.abs(np.asarray(d, dtype=float))
        if self.kind == "none":
            return np.ones_like(d)
        k = self.threshold
        if self.kind == "huber":
            return np.where(d <= k, 1.0, k / np.maximum(d, k))
        if self.kind == "cauchy":
            return 1.0 / (1.0 + (d / k) ** 2)
        return np.where(d <= k, (1.0 - np.minimum(d / k, 1.0) ** 2) ** 2, 0.0)  # tukey

    def __str__(self) -> str:
        return self.kind if self.kind == "none" else f"{self.kind}:{self.threshold:.12g}"  # exact: it keys the run cache


NONE = Robust()
# The policy every built-in estimator runs under unless told otherwise, and the command line's
# default, chosen by measurement (`vslam-bench sweep --lights 1 --seeds 5 --robust none huber huber:3
# cauchy tukey`, results/policies; README, "Outlier policy"): Huber at 3 sigmas keeps every
# estimator within 9 % of the RMSE of its own best policy on the building, where none costs iSAM2
# 32 %, Huber at GTSAM's 1.345 costs the filters 22 %, Cauchy 31 %, and Tukey leaves the smoothers
# an indeterminate system.
DEFAULT = Robust("huber", 3.0)


def robust_of(value: Robust | str | None, owner: str) -> Robust:
    """An estimator's `robust` argument as a policy: a Robust, its spelling, or None (none)."""
    if value is None:
        return NONE
    if isinstance(value, Robust):
        return value
    if isinstance(value, str):
        try:
            return Robust.parse(value)
        except ValueError as err:
            raise ValueError(f"{owner} robust: {err}") from None
    raise ValueError(f"{owner} robust: expected an outlier policy (estimators.robust.Robust, or its spelling "
                     f"such as 'huber:1.345'), or None, got {value!r}")
