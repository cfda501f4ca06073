"""iSAM2 and the batch optimum: the exact xy factor against estimators.models, covariance
frames, conformance, convergence errors, and on the whole of Victoria Park the optimum checked
by an independent Gauss-Newton solver written here in numpy / scipy.sparse."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
import scipy.sparse
import scipy.sparse.linalg

from bench.data import load
from estimators import Observation, Odometry, create, models
from estimators.batch import BatchSLAM, ConvergenceError
from estimators.factors import landmark_key, pose_array, pose_key, time_series, xy_factor
from estimators.feeding import feed
from estimators.isam2 import ISAM2SLAM
from estimators.robust import Robust
from estimators.testing import check_estimator, run, square_loop

RNG_SEED = 20240611


def random_cov(rng: np.random.Generator, n: int) -> np.ndarray:
    a = rng.normal(size=(n, n)) * 0.3
    return a @ a.T + 0.05 * np.eye(n)


def test_xy_factor_is_the_filters_measurement_model() -> None:
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(20):
        pose = rng.uniform([-50, -50, -np.pi], [50, 50, np.pi])
        point = pose[:2] + rng.normal(size=2) * 10
        obs = Observation(3, rng.normal(size=2) * 5, random_cov(rng, 2))
        factor = xy_factor(7, obs)
        values = gtsam.Values()
        values.insert(pose_key(7), gtsam.Pose2(*pose))
        values.insert(landmark_key(3), point)
        residual = models.observe(pose, point) - obs.xy
        whitener = np.linalg.inv(np.linalg.cholesky(obs.cov))  # W^T W = cov^-1
        np.testing.assert_allclose(factor.unwhitenedError(values), residual, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(
            np.linalg.norm(factor.whitenedError(values)), np.linalg.norm(whitener @ residual), rtol=1e-10
        )
        assert factor.error(values) == pytest.approx(0.5 * residual @ np.linalg.solve(obs.cov, residual), rel=1e-10)
        # Jacobians: GTSAM's Pose2 tangent is (body translation, theta), ours is world (x, y, theta)
        jac, b = factor.linearize(values).jacobian()
        h_pose, h_point = models.observe_jacobians(pose, point)
        to_world = np.eye(3)
        to_world[:2, :2] = models.rotation(pose[2])
        expected = np.hstack([h_pose @ to_world, h_point])
        # a whitened Jacobian is determined up to an orthogonal factor: compare A^T A and A^T b
        info = np.linalg.inv(obs.cov)
        np.testing.assert_allclose(jac.T @ jac, expected.T @ info @ expected, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(jac.T @ b, -expected.T @ info @ residual, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("make", [ISAM2SLAM, BatchSLAM])
def test_pose_covariance_is_in_the_world_frame(make) -> None:
    """One step from a rotated prior: the marginal equals first-order propagation F P F^T + G Q G^T."""
    rng = np.random.default_rng(RNG_SEED + 1)
    pose, prior = np.array([2.0, -1.0, 2.4]), random_cov(rng, 3) * 1e-2
    odometry = Odometry([1.0, 0.3, 0.2], random_cov(rng, 3) * 1e-3)
    est = make()
    est.reset(pose, prior)
    mean0, cov0 = est.pose()
    np.testing.assert_allclose(cov0, prior, rtol=1e-9, atol=1e-14)
    est.predict(odometry)
    mean, cov = est.pose()
    f_pose, f_delta = models.compose_jacobians(pose, odometry.delta)
    np.testing.assert_allclose(mean, models.compose(pose, odometry.delta), atol=1e-12)
    np.testing.assert_allclose(cov, f_pose @ prior @ f_pose.T + f_delta @ odometry.cov @ f_delta.T, rtol=1e-8, atol=1e-14)


@pytest.mark.parametrize("name", ["isam2", "batch"])
def test_conformance(name: str) -> None:
    check_estimator(name)


@pytest.mark.parametrize("every", [1, 7])
def test_batching_does_not_change_the_settled_estimate(every: int) -> None:
    """Relinearising everything, iSAM2 settles on the batch optimum whatever the batching; with
    the default threshold it stays within the relinearisation tolerance of it."""
    scenario = square_loop(2, seed=5)
    reference = run(BatchSLAM(robust=None), scenario).trajectory()
    exact = run(ISAM2SLAM(robust=None, update_every=every, relinearize_threshold=0.0, relinearize_skip=1), scenario)
    assert np.abs(exact.trajectory() - reference).max() < 1e-7
    default = run(ISAM2SLAM(robust=None, update_every=every), scenario)
    assert np.abs(default.trajectory() - reference).max() < 2e-3


def test_lm_that_does_not_converge_raises() -> None:
    est = run(BatchSLAM(robust=None, max_iterations=1, update_every=1000), square_loop(2, noise=3.0, seed=2))
    with pytest.raises(ConvergenceError, match="did not converge .* after 1 iterations"):
        est.trajectory()


def test_negative_landmark_id_is_rejected() -> None:
    est = ISAM2SLAM(robust=None)
    with pytest.raises(ValueError, match="ids >= 0, got -4"):
        est.update([Observation(-4, [1.0, 0.0], np.eye(2))])


# -- Victoria Park: the optimum, checked independently -----------------------------------------
def _between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a^-1 b for (N, 3) poses."""
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    dx, dy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, b[:, 2] - a[:, 2]], axis=1)


def _logmap(p: np.ndarray) -> np.ndarray:
    """Row-wise SE(2) logarithm (V(w)^-1 t, w) with w wrapped."""
    w = models.wrap_angle(p[:, 2])
    small = np.abs(w) < 1e-9
    ws = np.where(small, 1.0, w)
    a = np.where(small, 1.0 - w**2 / 6.0, np.sin(ws) / ws)
    b = np.where(small, w / 2.0, (1.0 - np.cos(ws)) / ws)
    det = a * a + b * b
    return np.stack([(a * p[:, 0] + b * p[:, 1]) / det, (-b * p[:, 0] + a * p[:, 1]) / det, w], axis=1)


def _whiteners(covs: np.ndarray) -> np.ndarray:
    return np.linalg.inv(np.linalg.cholesky(covs))


class Problem:
    """The MAP problem of a data set in plain (x, y, theta) and (x, y) coordinates."""

    def __init__(self, dataset) -> None:
        self.n_poses = len(dataset.steps) + 1
        ids = sorted(dataset.landmark_ids())
        self.landmark_index = {lid: i for i, lid in enumerate(ids)}
        self.prior = np.asarray(dataset.prior_pose, float)[None]
        self.prior_w = _whiteners(np.asarray(dataset.prior_cov, float)[None])
        self.deltas = np.array([s.odometry.delta for s in dataset.steps])
        # GTSAM perturbs a delta in the frame after it; the filters' (dx, dy, dtheta) noise is in
        # the frame before: the same noise, rotated by dtheta
        c, s = np.cos(self.deltas[:, 2]), np.sin(self.deltas[:, 2])
        rot = np.zeros((len(c), 3, 3))
        rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1], rot[:, 2, 2] = c, s, -s, c, 1.0
        covs = np.array([st.odometry.cov for st in dataset.steps])
        self.odo_w = _whiteners(rot @ covs @ rot.transpose(0, 2, 1))
        obs = [(0, o) for o in dataset.initial_observations]
        obs += [(k, o) for k, s in enumerate(dataset.steps, start=1) for o in s.observations]
        self.obs_pose = np.array([k for k, _ in obs])
        self.obs_landmark = np.array([self.landmark_index[o.landmark] for _, o in obs])
        self.z = np.array([o.xy for _, o in obs])
        self.obs_w = _whiteners(np.array([o.cov for _, o in obs]))
        self.n = 3 * self.n_poses + 2 * len(ids)

    def split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return x[: 3 * self.n_poses].reshape(-1, 3), x[3 * self.n_poses :].reshape(-1, 2)

    def blocks(self, x: np.ndarray):
        """(whitened residuals (N, m), variable columns (N, d)) of each kind of factor."""
        poses, points = self.split(x)
        k = np.arange(1, self.n_poses)
        odo = _logmap(_between(self.deltas, _between(poses[k - 1], poses[k])))
        xy = models.observe_many(poses[self.obs_pose], points[self.obs_landmark]) - self.z
        pose_cols = lambda i: 3 * i[:, None] + np.arange(3)  # noqa: E731
        lm_cols = 3 * self.n_poses + 2 * self.obs_landmark[:, None] + np.arange(2)
        return [
            (np.einsum("nij,nj->ni", self.prior_w, _logmap(_between(self.prior, poses[:1]))), pose_cols(np.array([0]))),
            (np.einsum("nij,nj->ni", self.odo_w, odo), np.hstack([pose_cols(k - 1), pose_cols(k)])),
            (np.einsum("nij,nj->ni", self.obs_w, xy), np.hstack([pose_cols(self.obs_pose), lm_cols])),
        ]

    def cost(self, x: np.ndarray) -> float:
        return 0.5 * sum(float(np.sum(r**2)) for r, _ in self.blocks(x))

    def jacobian_blocks(self, x: np.ndarray) -> list[np.ndarray]:
        """d(whitened residual)/d(variables) (N, m, d) per kind of factor: central differences
        for prior and odometry (odd and even steps apart, so that no two perturbed factors
        share a variable), the analytic derivative for the xy residual."""
        eps = 1e-6
        base = self.blocks(x)
        out = []
        for b, (r, c) in enumerate(base[:2]):
            jac = np.zeros(r.shape + (c.shape[1],))
            for parity in range(2):
                rows = np.arange(parity, r.shape[0], 2)
                for j in range(c.shape[1]):
                    up, down = x.copy(), x.copy()
                    up[c[rows, j]] += eps
                    down[c[rows, j]] -= eps
                    diff = self.blocks(up)[b][0][rows] - self.blocks(down)[b][0][rows]
                    jac[rows, :, j] = diff / (2 * eps)
            out.append(jac)
        poses, points = self.split(x)
        p, q = poses[self.obs_pose], points[self.obs_landmark]
        c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
        d0, d1 = q[:, 0] - p[:, 0], q[:, 1] - p[:, 1]
        h = np.stack(
            [
                np.stack([-c, -s, -s * d0 + c * d1, c, s], axis=1),
                np.stack([s, -c, -c * d0 - s * d1, -s, c], axis=1),
            ],
            axis=1,
        )
        out.append(np.einsum("nij,njk->nik", self.obs_w, h))
        return out

    def gauss_newton_step(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(the Gauss-Newton step, the cost's gradient) at x."""
        rows, cols, vals, res = [], [], [], []
        offset = 0
        for (r, c), jac in zip(self.blocks(x), self.jacobian_blocks(x)):
            n, m = r.shape
            rows.append(np.broadcast_to(offset + np.arange(n * m).reshape(n, m, 1), jac.shape))
            cols.append(np.broadcast_to(c[:, None, :], jac.shape))
            vals.append(jac)
            res.append(r.ravel())
            offset += n * m
        flat = lambda parts: np.concatenate([v.ravel() for v in parts])  # noqa: E731
        jac = scipy.sparse.csr_matrix((flat(vals), (flat(rows), flat(cols))), shape=(offset, self.n))
        grad = jac.T @ np.concatenate(res)
        step = scipy.sparse.linalg.spsolve((jac.T @ jac).tocsc(), -grad)
        return step, grad


def _stack(est_values: gtsam.Values, problem: Problem, landmark_ids) -> np.ndarray:
    poses = time_series([pose_key(k) for k in range(problem.n_poses)], est_values)
    points = np.array([est_values.atPoint2(landmark_key(lid)) for lid in landmark_ids])
    return np.concatenate([poses.ravel(), points.ravel()])


def _rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((a[:, :2] - b[:, :2]) ** 2, axis=1))))


@pytest.fixture(scope="module")
def victoria():
    dataset = load("victoria-park")
    batch = run(BatchSLAM(robust=None), dataset_scenario(dataset))
    isam2 = run(ISAM2SLAM(robust=None), dataset_scenario(dataset))
    problem = Problem(dataset)
    ids = sorted(problem.landmark_index)
    x = _stack(batch.optimum().values, problem, ids)
    first_step, gradient = problem.gauss_newton_step(x)
    reference = x.copy()
    for _ in range(10):  # Gauss-Newton to convergence: the exact optimum of this model
        step, _ = problem.gauss_newton_step(reference)
        reference += step
        if np.abs(step).max() < 1e-10:
            break
    return dict(dataset=dataset, batch=batch, isam2=isam2, problem=problem, x=x,
                first_step=first_step, gradient=gradient, reference=reference)


def dataset_scenario(dataset):
    """A bench Dataset in the shape `estimators.testing.run` feeds."""

    class Feed:
        prior_pose, prior_cov = dataset.prior_pose, dataset.prior_cov
        initial_observations = dataset.initial_observations
        steps = tuple((s.odometry, s.observations) for s in dataset.steps)

    return Feed


def test_victoria_batch_is_the_exact_optimum(victoria) -> None:
    problem, x, batch = victoria["problem"], victoria["x"], victoria["batch"]
    optimum = batch.optimum()
    # the same cost, computed here independently of GTSAM's factors
    assert problem.cost(x) == pytest.approx(optimum.cost, rel=1e-9)
    assert optimum.cost < optimum.initial_cost
    # stationary: a Gauss-Newton step moves no pose by 1 mm and would lower the cost by less
    # than 1e-6 (its predicted decrease -g.step / 2, which weighs the gradient by the Hessian)
    step = victoria["first_step"]
    assert np.abs(problem.split(step)[0][:, :2]).max() < 1e-3
    assert -victoria["gradient"] @ step / 2 < 1e-6
    ref_poses = problem.split(victoria["reference"])[0]
    assert problem.cost(victoria["reference"]) <= optimum.cost * (1 + 1e-9)
    assert _rmse(batch.trajectory(), ref_poses) < 0.01


def test_victoria_isam2_final_path_is_near_the_optimum(victoria) -> None:
    ref_poses = victoria["problem"].split(victoria["reference"])[0]
    assert _rmse(victoria["isam2"].trajectory(), ref_poses) < 0.02


@pytest.mark.parametrize("name", ["isam2", "batch"])
@pytest.mark.parametrize("kind", ["huber", "cauchy", "tukey"])
def test_the_smoothers_conform_under_every_policy(name: str, kind: str) -> None:
    check_estimator(name, robust=Robust(kind))


def _with_outliers(scenario, every: int = 5, offset=(2.0, -1.5)):
    """The scenario with every `every`-th re-observation moved by `offset` metres (gross)."""
    steps, seen, k = [], set(o.landmark for o in scenario.initial_observations), 0
    for odometry, observations in scenario.steps:
        out = []
        for o in observations:
            if o.landmark in seen:
                k += 1
                if k % every == 0:
                    o = Observation(o.landmark, o.xy + offset, o.cov)
            seen.add(o.landmark)
            out.append(o)
        steps.append((odometry, tuple(out)))
    return type(scenario)(**{**scenario.__dict__, "steps": tuple(steps)})


def test_huber_kernel_resists_gross_outliers_that_drag_the_gaussian_optimum() -> None:
    clean = square_loop(2, noise=0.3, seed=5)
    dirty = _with_outliers(clean)
    truth = clean.truth
    gauss = run(BatchSLAM(robust=None), dirty).trajectory()
    robust = run(BatchSLAM(robust=Robust("huber")), dirty).trajectory()
    reference = run(BatchSLAM(robust=None), clean).trajectory()
    err = lambda t: _rmse(t[:, :2], truth[:, :2])  # noqa: E731
    assert err(gauss) > 3 * err(robust)
    assert err(robust) < 2 * err(reference) + 0.02
    with pytest.raises(ValueError, match="robust"):
        BatchSLAM(robust=-1.0)


def _wrapped_max_diff(a: np.ndarray, b: np.ndarray) -> float:
    d = np.array(a, float) - b
    d[..., -1] = models.wrap_angle(d[..., -1])
    return float(np.abs(d).max())


def _run_querying(est, scenario):
    """`run`, asking for pose() after every step as closed-loop navigation does."""
    for _ in feed(est, scenario.prior_pose, scenario.prior_cov, scenario.initial_observations, scenario.steps):
        est.pose()
    return est


@pytest.mark.parametrize(
    "settings, feed",
    [({}, run), ({"update_every": 5}, run), ({"update_every": 5}, _run_querying)],
    ids=["one hand-over", "many hand-overs", "a pose() every step"],
)
def test_huber_settle_reaches_the_batch_huber_optimum(settings, feed) -> None:
    """iSAM2 under Huber, on its coarse incremental settings plus a settle that relinearises
    everything, lands on the batch's Huber optimum: queried once at the end after one hand-over (the default
    batching on 96 steps) or many, or with its online pose() asked at every step as well (which
    settles nothing). Tolerance: the settle stops once a pass moves no
    pose by more than 1 mm and the passes contract (Gauss-Newton reweighting, ratio below 1/2
    here), so what is left is below 1 mm; LM stops at 1e-9 relative. 2 mm leaves a factor 2;
    without the full settle the same settings end more than 1 cm away, so the check tells the
    two apart."""
    dirty = _with_outliers(square_loop(4, noise=1.0, seed=3))
    optimum = run(BatchSLAM(robust=Robust("huber")), dirty)
    path, points = optimum.trajectory(), optimum.landmarks()

    def distance(est) -> float:
        found = est.landmarks()
        assert sorted(found) == sorted(points)
        moved = max(float(np.abs(found[i][0] - points[i][0]).max()) for i in points)
        return max(_wrapped_max_diff(est.trajectory(), path), moved)

    assert distance(feed(create("isam2", robust=Robust("huber"), **settings), dirty)) < 2e-3
    assert distance(feed(create("isam2", robust=Robust("huber"), **settings, settle_all=False), dirty)) > 1e-2


def _answers(est) -> dict[str, np.ndarray]:
    """Every settled answer of a smoother: path, landmarks and their covariances."""
    out = {"trajectory": est.trajectory(), "trajectory covariances": est.trajectory_covariances()}
    for lid, (mean, cov) in est.landmarks().items():
        out[f"landmark {lid}"] = np.concatenate([mean, cov.ravel()])
    return out


@pytest.mark.parametrize("robust", [None, Robust("huber", 3.0)], ids=["gaussian", "huber:3"])
def test_asking_online_changes_no_answer(robust) -> None:
    """The settled answers do not depend on how often anyone asked along the way: a run asked
    pose() at every step, and trajectory() and landmarks() every 10 steps, ends exactly where a
    run never asked ends (the queries work on copies; the hand-over schedule alone feeds
    iSAM2). Before, each query settled into iSAM2, so a run asked every 50 steps on the
    building ended 0.6 mm of RMSE away from one never asked."""
    problem = square_loop(2, noise=1.0, seed=3)
    quiet = run(ISAM2SLAM(robust=robust, update_every=7), problem)
    asked = ISAM2SLAM(robust=robust, update_every=7)
    online = []
    for k in feed(asked, problem.prior_pose, problem.prior_cov, problem.initial_observations, problem.steps):
        online.append(asked.pose()[0])
        if k % 10 == 5:
            asked.trajectory(), asked.landmarks()
    expected, got = _answers(quiet), _answers(asked)
    assert got.keys() == expected.keys()
    for key in expected:
        np.testing.assert_allclose(got[key], expected[key], rtol=0, atol=1e-12, err_msg=key)
    np.testing.assert_allclose(online[-1], quiet.pose()[0], rtol=0, atol=1e-12)


def test_the_online_answer_settles_nothing_and_is_near_the_settled_one(monkeypatch) -> None:
    """pose() answers from the incremental iSAM2 with what is pending, never from a settle; on
    a noisy loop under the default policy its mean is within 5 cm of the settled last pose (it
    has not reweighted every observation; measured: 1.5 cm) and its covariance a symmetric
    positive definite 3 x 3 within 20 % of the settled marginal (measured: 8 %)."""
    est = run(ISAM2SLAM(update_every=7), square_loop(2, noise=1.0, seed=3))
    monkeypatch.setattr(est, "_settle", lambda: pytest.fail("pose() settled"))
    mean, cov = est.pose()
    monkeypatch.undo()
    assert cov.shape == (3, 3) and np.allclose(cov, cov.T, rtol=0, atol=1e-15)
    assert np.linalg.eigvalsh(cov).min() > 0
    settled_mean, settled_cov = est.trajectory()[-1], est.trajectory_covariances()[-1]
    assert 0 < _wrapped_max_diff(mean, settled_mean) < 0.05
    assert np.linalg.norm(cov - settled_cov) < 0.2 * np.linalg.norm(settled_cov)
    np.testing.assert_array_equal(est.pose()[0], mean)  # the settle left the online answer as it was


def test_time_series_equals_reading_each_pose() -> None:
    """The one-call pose extraction against `Values.atPose2` per key: keys inserted out of
    order, landmarks (whose keys sort before the poses) mixed in, headings past +-pi, any
    subset in any order; a key with no Pose2 is an error naming it."""
    rng = np.random.default_rng(RNG_SEED + 2)
    values = gtsam.Values()
    steps = rng.permutation(40)
    for k in steps:
        values.insert(pose_key(int(k)), gtsam.Pose2(*rng.uniform([-50, -50, -7], [50, 50, 7])))
        if k % 3 == 0:
            values.insert(landmark_key(int(k)), rng.normal(size=2))
    keys = [pose_key(int(k)) for k in rng.permutation(40)[:25]]
    per_key = np.array([pose_array(values.atPose2(key)) for key in keys])
    np.testing.assert_array_equal(time_series(keys, values), per_key)
    assert np.all(np.abs(per_key[:, 2]) <= np.pi)
    est = run(ISAM2SLAM(robust=None, update_every=3), square_loop(2, seed=4))
    poses = est.estimate()
    expected = np.array([pose_array(poses.atPose2(key)) for key in est.graph.pose_keys()])
    np.testing.assert_array_equal(est.trajectory(), expected)
    for missing, name in ((pose_key(40), "x40"), (landmark_key(3), "l3")):
        with pytest.raises(KeyError, match=f"no Pose2 value for key {name}"):
            time_series(keys + [missing], values)
