"""What a data set's own ids say of its stated noise: the Gaussian least-squares optimum on
those ids (the prior, each odometry step, each observation: `adjust`), the odometry's variance
factor by variance component estimation (Foerstner 1979) with the observations' stated
covariance as the unit (`odometry_factor`), and pairs of ids that name one landmark twice
(`indistinct`).

Why: a data set without ground truth is measured against its batch optimum, and an association
stage gates on the covariances it states. Victoria Park states one odometry covariance for
every step, standing still or not; on its own ids the EKF's heading error is a median 1.4-13 of
its standard deviations against the optimum, and its ids are themselves an association (its
authors'): trees seen again after a loop carry a second id. Both are facts of the data set,
measured here from its numbers alone, never from an associator's result.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
import scipy.sparse as sparse
import scipy.sparse.linalg as sparse_linalg

from associators.gates import gate
from bench.core.dataset import Dataset, StepsBuilder
from bench.core.errors import BenchError
from bench.core.runner import run_estimators
from estimators.messages import Observation, Odometry
from estimators.models import between_many, observe_jacobians_many, observe_many, wrap_angle
from estimators.robust import NONE

SAME_PLACE = 0.5  # m: two landmarks nearer than this are one (no two of the park's trunks, or the
# building's circles, stand so close)
CHUNK = 512  # right-hand sides solved at once for the observations' redundancy


class AdjustmentError(BenchError):
    """The least-squares adjustment did not converge (names the data set and the round)."""


@dataclass(frozen=True)
class Adjustment:
    """The Gaussian optimum of a data set on its ids, under its covariances with the odometry's
    scaled by `odometry_scale`: poses (T + 1, 3), landmarks (id -> (2,)), the joint covariance of
    the landmarks (`landmark_ids` order, 2 rows each), and per group (odometry, observations) the
    weighted squared residuals and the redundancy (its share of the degrees of freedom left:
    its count less the trace of its part of the hat matrix)."""

    trajectory: np.ndarray
    landmarks: dict[int, np.ndarray]
    landmark_ids: tuple[int, ...]
    landmark_cov: np.ndarray
    odometry_scale: float
    chi2_odometry: float
    chi2_observations: float
    redundancy_odometry: float
    redundancy_observations: float

    @property
    def odometry_factor(self) -> float:
        """The odometry's variance factor: its squared residuals over its redundancy (1 when
        its covariance, as scaled, is right against the observations')."""
        return self.chi2_odometry / self.redundancy_odometry

    @property
    def observation_factor(self) -> float:
        return self.chi2_observations / self.redundancy_observations

    @cached_property
    def _row(self) -> dict[int, int]:
        """Landmark id -> its first row in `landmark_cov`."""
        return {lid: 2 * k for k, lid in enumerate(self.landmark_ids)}

    def landmark_block(self, a: int, b: int) -> np.ndarray:
        """The (4, 4) joint covariance of landmarks `a` and `b`."""
        at = self._row
        rows = np.r_[at[a]:at[a] + 2, at[b]:at[b] + 2]
        return self.landmark_cov[np.ix_(rows, rows)]


@dataclass(frozen=True)
class OdometryFactor:
    """The odometry's variance factor (`factor`: its stated covariance times this is right
    against the observations'), the rounds it took, and the adjustment under it."""

    factor: float
    rounds: int
    adjustment: Adjustment


class _Problem:
    """A data set's factors as arrays: the prior, the odometry chain, the observations."""

    def __init__(self, dataset: Dataset) -> None:
        steps = list(dataset.steps)
        self.n_poses = len(steps) + 1
        self.deltas = np.array([s.odometry.delta for s in steps], float).reshape(-1, 3)
        self.odometry_covs = np.array([s.odometry.cov for s in steps], float).reshape(-1, 3, 3)
        seen = [(0, o) for o in dataset.initial_observations]
        seen += [(t, o) for t, s in enumerate(steps, start=1) for o in s.observations]
        self.ids = tuple(sorted({o.landmark for _, o in seen}))
        if min(self.ids, default=0) < 0:
            raise AdjustmentError(f"{dataset.name}: clutter (ids < 0) has no place in an adjustment on the ids")
        column = {lid: 3 * self.n_poses + 2 * k for k, lid in enumerate(self.ids)}
        self.pose_of = np.array([t for t, _ in seen], np.int64)
        self.column = np.array([column[o.landmark] for _, o in seen], np.int64)
        self.z = np.array([o.xy for _, o in seen], float).reshape(-1, 2)
        self.z_covs = np.array([o.cov for _, o in seen], float).reshape(-1, 2, 2)
        self.prior_pose, self.prior_cov = np.asarray(dataset.prior_pose, float), np.asarray(dataset.prior_cov, float)
        # the whiteners, once: a scale k of a covariance divides its whitener by sqrt(k)
        self.w_odometry, self.w_z = _whitener(self.odometry_covs), _whitener(self.z_covs)
        self.w_prior = _whitener(self.prior_cov[None])
        self.size = 3 * self.n_poses + 2 * len(self.ids)
        self.rows = 3 * len(steps) + 2 * len(seen) + 3
        self.name = dataset.name

    def whitened(self, x: np.ndarray, odometry_scale: float) -> tuple[sparse.csr_matrix, np.ndarray, int, int]:
        """The whitened Jacobian of the predictions and the whitened residuals (measured less
        predicted) at `x`; the rows where the observations start and end."""
        poses = x[:3 * self.n_poses].reshape(-1, 3)
        a, b = poses[:-1], poses[1:]
        r_odometry = self.deltas - between_many(a, b)
        r_odometry[:, 2] = wrap_angle(r_odometry[:, 2])
        # between's position is b's seen from a (`observe`); its heading is b's less a's
        xy_a, xy_b = observe_jacobians_many(a, b[:, :2])
        j_a, j_b = np.zeros((len(a), 3, 3)), np.zeros((len(a), 3, 3))
        j_a[:, :2], j_a[:, 2, 2] = xy_a, -1.0
        j_b[:, :2, :2], j_b[:, 2, 2] = xy_b, 1.0
        q = poses[self.pose_of]
        landmarks = x[self.column[:, None] + np.arange(2)]
        r_z = self.z - observe_many(q, landmarks)
        j_q, j_l = observe_jacobians_many(q, landmarks)
        w_odometry = self.w_odometry / np.sqrt(odometry_scale)
        r_prior = self.prior_pose - poses[0]
        r_prior[2] = wrap_angle(r_prior[2])
        n_odometry, z0 = len(a), 3 * len(a)
        blocks = [(3 * np.arange(n_odometry), 3 * np.arange(n_odometry), w_odometry @ j_a),
                  (3 * np.arange(n_odometry), 3 * np.arange(1, n_odometry + 1), w_odometry @ j_b),
                  (z0 + 2 * np.arange(len(q)), 3 * self.pose_of, self.w_z @ j_q),
                  (z0 + 2 * np.arange(len(q)), self.column, self.w_z @ j_l),
                  (np.array([self.rows - 3]), np.array([0]), -self.w_prior)]
        rows, cols, values = [], [], []
        for r0, c0, m in blocks:
            k, h, w = m.shape
            rows.append(np.broadcast_to(r0[:, None, None] + np.arange(h)[None, :, None], (k, h, w)).ravel())
            cols.append(np.broadcast_to(c0[:, None, None] + np.arange(w)[None, None, :], (k, h, w)).ravel())
            values.append(m.ravel())
        jacobian = sparse.csr_matrix((np.concatenate(values), (np.concatenate(rows), np.concatenate(cols))),
                                     shape=(self.rows, self.size))
        e = np.concatenate([np.einsum("kij,kj->ki", w_odometry, r_odometry).ravel(),
                            np.einsum("kij,kj->ki", self.w_z, r_z).ravel(), self.w_prior[0] @ r_prior])
        return jacobian, e, z0, z0 + 2 * len(q)


def _whitener(covs: np.ndarray) -> np.ndarray:
    """W with W^T W = C^-1 per covariance, so that |W r|^2 is r's squared Mahalanobis length."""
    return np.swapaxes(np.linalg.cholesky(np.linalg.inv(covs)), 1, 2)


def _factor(normal: sparse.spmatrix):
    return sparse_linalg.splu(normal.tocsc(), permc_spec="MMD_AT_PLUS_A")


def _solve(problem: _Problem, x: np.ndarray, odometry_scale: float, iterations: int = 50) -> np.ndarray:
    """Gauss-Newton from `x`, damped (Levenberg-Marquardt) where a step would not lower the cost."""
    damping = 0.0
    jacobian, e, *_ = problem.whitened(x, odometry_scale)
    cost = float(e @ e)
    for _ in range(iterations):
        normal = (jacobian.T @ jacobian).tocsc()
        gradient = jacobian.T @ e
        while True:
            damped = normal + sparse.diags(damping * normal.diagonal()) if damping else normal
            step = _factor(damped).solve(gradient)
            if float(step @ gradient) <= 1e-10 * max(cost, 1.0):  # what the step could win: nothing left
                return x
            trial = x + step
            j_trial, e_trial, *_ = problem.whitened(trial, odometry_scale)
            trial_cost = float(e_trial @ e_trial)
            if trial_cost <= cost:
                break
            damping = max(1e-6, 10 * damping)
            if damping > 1e6:
                raise AdjustmentError(f"{problem.name}: the adjustment found no step that lowers its cost")
        x, jacobian, e, cost = trial, j_trial, e_trial, trial_cost
        damping = damping / 10 if damping > 1e-6 else 0.0
    raise AdjustmentError(f"{problem.name}: the adjustment did not converge in {iterations} iterations")


def _start(problem: _Problem, dataset: Dataset) -> np.ndarray:
    """The batch estimator's optimum on the ids (GTSAM), where Gauss-Newton starts."""
    benchmark = run_estimators(dataset, ["batch"], progress=False, robust=NONE)
    result = benchmark.results[0]
    if not result.ok:
        raise AdjustmentError(f"{dataset.name}: the batch optimum to start the adjustment from failed ({result.error})")
    x = np.zeros(problem.size)
    x[:3 * problem.n_poses] = np.asarray(result.trajectory, float).ravel()
    means = result.landmark_means()
    for k, lid in enumerate(problem.ids):
        x[3 * problem.n_poses + 2 * k:3 * problem.n_poses + 2 * k + 2] = means[lid]
    return x


def _adjustment(problem: _Problem, x: np.ndarray, odometry_scale: float) -> Adjustment:
    jacobian, e, z0, z1 = problem.whitened(x, odometry_scale)
    lu = _factor(jacobian.T @ jacobian)
    j_z = jacobian[z0:z1].T.tocsc()
    hat_z = 0.0  # the trace of the observations' block of the hat matrix
    for k in range(0, j_z.shape[1], CHUNK):
        rhs = j_z[:, k:k + CHUNK].toarray()
        hat_z += float(np.sum(rhs * lu.solve(rhs)))
    j_prior = jacobian[z1:].T.toarray()
    hat_prior = float(np.sum(j_prior * lu.solve(j_prior)))
    hat_odometry = problem.size - hat_z - hat_prior  # the hat matrix's trace is the unknowns' count
    first = 3 * problem.n_poses
    unit = np.zeros((problem.size, 2 * len(problem.ids)))
    unit[first:, :] = np.eye(2 * len(problem.ids))
    landmark_cov = lu.solve(unit)[first:] if len(problem.ids) else np.zeros((0, 0))
    return Adjustment(x[:first].reshape(-1, 3).copy(),
                      {lid: x[first + 2 * k:first + 2 * k + 2].copy() for k, lid in enumerate(problem.ids)},
                      problem.ids, landmark_cov, odometry_scale, float(e[:z0] @ e[:z0]), float(e[z0:z1] @ e[z0:z1]),
                      z0 - hat_odometry, (z1 - z0) - hat_z)


def adjust(dataset: Dataset, odometry_scale: float = 1.0) -> Adjustment:
    """The Gaussian optimum of `dataset` on its ids, its odometry covariances times `odometry_scale`."""
    problem = _Problem(dataset)
    return _adjustment(problem, _solve(problem, _start(problem, dataset), odometry_scale), odometry_scale)


def odometry_factor(dataset: Dataset, tolerance: float = 1e-3, rounds: int = 30) -> OdometryFactor:
    """The factor that makes `dataset`'s odometry covariance right against its observations'
    (variance component estimation: scale, adjust, take the odometry's variance factor, until
    it is 1 within `tolerance`)."""
    problem = _Problem(dataset)
    x, scale = _start(problem, dataset), 1.0
    for k in range(1, rounds + 1):
        x = _solve(problem, x, scale)
        adjustment = _adjustment(problem, x, scale)
        if abs(adjustment.odometry_factor - 1.0) <= tolerance:
            return OdometryFactor(scale, k, adjustment)
        scale *= adjustment.odometry_factor
    raise AdjustmentError(f"{dataset.name}: the odometry's variance factor did not settle in {rounds} rounds "
                          f"(last {scale:.4g})")


def indistinct(dataset: Dataset, adjustment: Adjustment, within: float = SAME_PLACE,
               level: float = 0.999) -> list[tuple[int, int, float, float]]:
    """Pairs of `dataset`'s ids that name one landmark twice: never seen in one frame, their
    places at the optimum `adjustment` nearer than `within` m and not told apart (the squared
    Mahalanobis length of their difference, its joint covariance with the cross terms, within
    the chi-square `level` point for 2 dof; an id seen too seldom to place is near many and
    told from none, so nearness is asked too). Each as (id, the earlier-seen id it is,
    distance m, squared length), nearest first; an id is paired once, with its nearest such."""
    frames: dict[int, set[int]] = {}
    for lid in (o.landmark for o in dataset.initial_observations):
        frames.setdefault(lid, set()).add(0)
    for t, step in enumerate(dataset.steps, start=1):
        for o in step.observations:
            frames.setdefault(o.landmark, set()).add(t)
    bound = gate(2, level)
    ids = list(adjustment.landmark_ids)
    places = np.array([adjustment.landmarks[i] for i in ids]).reshape(-1, 2)
    found = []
    for i, a in enumerate(ids):
        for j in range(i + 1, len(ids)):
            b = ids[j]
            if frames[a] & frames[b]:
                continue
            d = places[i] - places[j]
            if np.hypot(*d) > within:
                continue
            cov = adjustment.landmark_block(a, b)
            diff_cov = cov[:2, :2] + cov[2:, 2:] - cov[:2, 2:] - cov[2:, :2]
            d2 = float(d @ np.linalg.solve(diff_cov, d))
            if d2 <= bound:
                later, earlier = (a, b) if min(frames[a]) > min(frames[b]) else (b, a)
                found.append((later, earlier, float(np.hypot(*d)), d2))
    found.sort(key=lambda p: (p[2], p[0], p[1]))
    taken: set[int] = set()
    pairs = []
    for later, earlier, distance, d2 in found:
        if later in taken or earlier in taken:
            continue
        taken.update((later, earlier))
        pairs.append((later, earlier, distance, d2))
    return pairs


def restated(dataset: Dataset, odometry_scale: float = 1.0, same: Mapping[int, int] | None = None,
             name: str | None = None) -> Dataset:
    """`dataset` with each step's odometry covariance times `odometry_scale` and each id of
    `same` (id -> the id it is) renamed; its truth and meta kept."""
    same = dict(same or {})
    built = StepsBuilder()

    def renamed(observations) -> list[Observation]:
        return [Observation(same[o.landmark], o.xy, o.cov) if o.landmark in same else o for o in observations]

    for step in dataset.steps:
        built.step(Odometry(step.odometry.delta, step.odometry.cov * odometry_scale))
        for o in renamed(step.observations):
            built.observe(o)
    return replace(dataset, name=dataset.name if name is None else name, steps=built.build(),
                   initial_observations=tuple(renamed(dataset.initial_observations)))


@dataclass(frozen=True)
class Restatement:
    """What `restate` changed of a data set: its odometry covariance times `odometry_scale` (the
    variance factor, found in `rounds` rounds) and the ids that name one landmark twice, each
    (id, the id it became, distance m, squared Mahalanobis length: `indistinct`). The
    observations' covariance is the unit and stays as stated: scaled by their own factor as well,
    the two factors do not settle (on Victoria Park the odometry's climbs past 40, theirs sinks
    under 0.07, and the association stage's gates, tightened, split the trees)."""

    odometry_scale: float
    rounds: int
    same: tuple[tuple[int, int, float, float], ...]
    observation_factor: float  # the observations' variance factor at that optimum: said, not applied


def restate(dataset: Dataset) -> tuple[Dataset, Restatement]:
    """`dataset` as its own ids say it should have been stated (`odometry_factor`, then
    `indistinct` at the optimum under it; worked out without its clutter, which keeps its -1),
    named NAME-restated, and what changed."""
    named = dataset.identified()
    found = odometry_factor(named)
    same = tuple(indistinct(named, found.adjustment))
    again = restated(dataset, found.factor, {later: earlier for later, earlier, *_ in same},
                     name=f"{dataset.name}-restated")
    return again, Restatement(found.factor, found.rounds, same, found.adjustment.observation_factor)
