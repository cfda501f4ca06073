"""The conformance suite every estimator, built-in or plug-in, runs in its own tests.

In the spirit of scikit-learn's `check_estimator`: `check_estimator("my-filter")` (or a class,
or a zero-argument factory) runs every check in `CHECKS` on fresh instances and raises an
AssertionError naming the failed check and the estimator. Before them it checks that the
factory states its outlier policy: it takes `robust` (and can be built under every kind of
`estimators.robust`) or declares `ignores_robust = True`. The problems are tiny (tens of steps,
a handful of landmarks) and generated from fixed seeds, so the whole suite takes well under a
second for a filter and stays affordable for smoothers. Smoothers (isam2, batch) answer the same
checks: trajectory() is their smoothed path, pose() and landmarks() their current estimate with
marginal covariances. The problem builders (`simulate`, `square_loop`, `circles`) and `run` are
public so that an estimator's own tests can reuse them.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from types import MappingProxyType

import numpy as np

from estimators.feeding import drive
from estimators.messages import PRIOR_COV, Observation, Odometry
from estimators.models import between, compose, inverse_observe, observe, wrap_angle
from estimators.protocol import Estimator
from estimators.registry import create, factory, takes_robust
from estimators.robust import KINDS, Robust

Factory = Callable[[], Estimator]
PROTOCOL_METHODS = ("reset", "predict", "update", "pose", "landmarks", "trajectory")


# -- problems ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Problem:
    """A simulated run: the prior, the steps (odometry, observations after it) and the truth.
    Read-only throughout, so that one instance can serve every check."""

    prior_pose: np.ndarray
    prior_cov: np.ndarray
    initial_observations: tuple[Observation, ...]
    steps: tuple[tuple[Odometry, tuple[Observation, ...]], ...]
    truth: np.ndarray  # (T + 1, 3)
    landmarks: Mapping[int, np.ndarray]


def simulate(
    moves: np.ndarray,
    landmarks: dict[int, Sequence[float]],
    *,
    start: Sequence[float] = (0.0, 0.0, 0.0),
    odometry_sigma: Sequence[float] = (0.01, 0.01, 0.005),
    observation_sigma: float = 0.05,
    noise: float = 1.0,
    seed: int = 0,
    max_range: float = 8.0,
    half_fov: float = np.deg2rad(75.0),
) -> Problem:
    """A run driving the true `moves` (T, 3) among `landmarks`, seen within range and field of
    view; measurements carry `noise` times the stated standard deviations (0: noiseless)."""
    rng = np.random.default_rng(seed)
    odometry_cov = np.diag(np.square(odometry_sigma))
    observation_cov = np.eye(2) * observation_sigma**2
    truth = [np.asarray(start, dtype=float)]
    lm = {lid: _read_only(np.array(p, dtype=float)) for lid, p in landmarks.items()}

    def seen(pose: np.ndarray) -> tuple[Observation, ...]:
        out = []
        for lid, point in lm.items():
            z = observe(pose, point)
            if np.hypot(*z) <= max_range and abs(np.arctan2(z[1], z[0])) <= half_fov:
                z = z + noise * observation_sigma * rng.standard_normal(2)
                out.append(Observation(lid, z, observation_cov))
        return tuple(out)

    initial = seen(truth[0])
    steps = []
    for move in np.asarray(moves, dtype=float):
        truth.append(compose(truth[-1], move))
        measured = move + noise * np.asarray(odometry_sigma) * rng.standard_normal(3)
        steps.append((Odometry(measured, odometry_cov), seen(truth[-1])))
    return Problem(
        prior_pose=_read_only(truth[0].copy()),
        prior_cov=_read_only(PRIOR_COV.copy()),
        initial_observations=initial,
        steps=tuple(steps),
        truth=_read_only(np.array(truth)),
        landmarks=MappingProxyType(lm),
    )


def _read_only(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@lru_cache(maxsize=None)
def square_loop(loops: int = 2, *, noise: float = 1.0, seed: int = 0) -> Problem:
    """Laps of a 6 m square in 1 m steps (turning left at each corner) among 6 landmarks."""
    side = [(1.0, 0.0, 0.0)] * 5 + [(1.0, 0.0, np.pi / 2)]
    landmarks = {
        101: (3.0, -1.5),
        102: (7.5, 3.0),
        103: (3.0, 7.5),
        104: (-1.5, 3.0),
        105: (3.0, 3.0),
        107: (7.5, -1.5),
    }
    return simulate(np.array(side * 4 * loops), landmarks, noise=noise, seed=seed)


@lru_cache(maxsize=None)
def circles(*, noise: float = 0.0, seed: int = 1) -> Problem:
    """Two and a half circles starting near heading pi, so the heading crosses +-pi often."""
    moves = np.tile([0.5, 0.0, 2.0 * np.pi / 16.0], (40, 1))
    landmarks = {7: (-1.0, 4.0), 8: (-4.0, -1.0), 9: (2.0, -3.0), 12: (-1.5, 1.0)}
    return simulate(moves, landmarks, start=(0.0, 0.0, np.pi - 0.2), noise=noise, seed=seed)


# -- helpers --------------------------------------------------------------------------------
def run(est: Estimator, problem: Problem, steps: int | None = None) -> Estimator:
    """Reset `est` to the problem's prior and feed it the first `steps` steps (all if None)."""
    return drive(est, problem.prior_pose, problem.prior_cov, problem.initial_observations,
                 problem.steps[:steps])


def outputs(est: Estimator) -> dict[str, np.ndarray]:
    """Every number the estimator reports, keyed by what it is."""
    mean, cov = est.pose()
    out = {"pose mean": np.asarray(mean), "pose cov": np.asarray(cov), "trajectory": np.asarray(est.trajectory())}
    for lid, (lm_mean, lm_cov) in sorted(est.landmarks().items()):
        out[f"landmark {lid} mean"] = np.asarray(lm_mean)
        out[f"landmark {lid} cov"] = np.asarray(lm_cov)
    return out


def assert_same_outputs(a: dict[str, np.ndarray], b: dict[str, np.ndarray], what: str) -> None:
    """Two `outputs` agree to rounding (rtol 1e-9)."""
    assert a.keys() == b.keys(), f"{what}: different outputs {sorted(a)} vs {sorted(b)}"
    for key in a:
        assert a[key].shape == b[key].shape, f"{what}: {key} has shapes {a[key].shape} vs {b[key].shape}"
        assert np.allclose(a[key], b[key], rtol=1e-9, atol=1e-12), (
            f"{what}: {key} differs by up to {float(np.max(np.abs(a[key] - b[key]))):.3g}"
        )


def assert_symmetric_psd(cov: np.ndarray, what: str) -> None:
    """cov is symmetric and positive semi-definite up to rounding (1e-9 of its scale)."""
    scale = max(float(np.max(np.abs(cov))), 1e-300)
    asym = float(np.max(np.abs(cov - cov.T)))
    assert asym <= 1e-9 * scale, f"{what} is not symmetric (max |C - C^T| = {asym:.3g}): {cov.tolist()}"
    low = float(np.min(np.linalg.eigvalsh(0.5 * (cov + cov.T))))
    assert low >= -1e-9 * scale, f"{what} is not positive semi-definite (eigenvalue {low:.3g})"


def _trajectory_like_truth(est: Estimator, problem: Problem) -> np.ndarray:
    traj = np.asarray(est.trajectory(), dtype=float)
    assert traj.shape == problem.truth.shape, (
        f"trajectory() has shape {traj.shape} after {len(problem.steps)} steps, expected {problem.truth.shape}"
    )
    return traj


def _assert_float_array(value, shape: tuple[int, ...], what: str) -> None:
    assert isinstance(value, np.ndarray), f"{what}: expected a numpy array, got {type(value).__name__}"
    assert np.issubdtype(value.dtype, np.floating), f"{what}: expected a float array, got dtype {value.dtype}"
    assert value.shape == shape, f"{what}: expected shape {shape}, got {value.shape}"
    assert np.all(np.isfinite(value)), f"{what}: contains a non-finite number"


# -- the checks -------------------------------------------------------------------------------
def check_protocol(make: Factory) -> None:
    """An instance satisfies the runtime-checkable `Estimator` protocol."""
    est = make()
    missing = [m for m in PROTOCOL_METHODS if not callable(getattr(est, m, None))]
    assert isinstance(est, Estimator), f"{type(est).__name__} lacks Estimator methods: {missing}"


def check_output_shapes(make: Factory) -> None:
    """pose(), landmarks() and trajectory() return finite float arrays of the documented shapes."""
    problem = square_loop(1)
    est = run(make(), problem)
    pose = est.pose()
    assert isinstance(pose, tuple) and len(pose) == 2, f"pose() must return (mean, cov), got {pose!r}"
    _assert_float_array(pose[0], (3,), "pose() mean")
    _assert_float_array(pose[1], (3, 3), "pose() cov")
    lms = est.landmarks()
    assert isinstance(lms, dict), f"landmarks() must return a dict, got {type(lms).__name__}"
    assert set(lms) == set(problem.landmarks), f"landmarks() ids {sorted(lms)}, expected {sorted(problem.landmarks)}"
    for lid, value in lms.items():
        assert isinstance(lid, int), f"landmarks() id {lid!r} is not an int"
        assert isinstance(value, tuple) and len(value) == 2, f"landmarks()[{lid}] must be (mean, cov)"
        _assert_float_array(value[0], (2,), f"landmarks()[{lid}] mean")
        _assert_float_array(value[1], (2, 2), f"landmarks()[{lid}] cov")
    traj = est.trajectory()
    assert np.ndim(traj) == 2, f"trajectory() must be 2-D (T + 1, 3), got shape {np.shape(traj)}"
    _assert_float_array(traj, (len(traj), 3), "trajectory()")  # its length: check_trajectory_length


def check_determinism(make: Factory) -> None:
    """Two fresh instances fed the same inputs report the same outputs."""
    problem = square_loop(1)
    assert_same_outputs(outputs(run(make(), problem)), outputs(run(make(), problem)), "two fresh instances")


def check_reset(make: Factory) -> None:
    """reset() forgets everything: a used instance, reset, behaves like a fresh one."""
    first, second = square_loop(1, seed=3), square_loop(1, seed=4)
    est = run(make(), first)
    pose, cov = np.array([1.0, -2.0, 3.0]), np.diag([0.01, 0.02, 0.003])
    est.reset(pose, cov)
    assert est.landmarks() == {}, f"landmarks() right after reset: {sorted(est.landmarks())}, expected none"
    traj = np.asarray(est.trajectory())
    assert traj.shape == (1, 3), f"trajectory() right after reset has shape {traj.shape}, expected (1, 3)"
    got_pose, got_cov = est.pose()
    assert np.allclose(got_pose, pose) and np.allclose(got_cov, cov, atol=1e-12), (
        f"pose() right after reset is {np.asarray(got_pose).tolist()}, expected the reset pose {pose.tolist()}"
    )
    assert_same_outputs(outputs(run(est, second)), outputs(run(make(), second)), "reused after reset vs fresh")


def check_empty_update(make: Factory) -> None:
    """update([]) changes nothing."""
    est = run(make(), square_loop(1), steps=10)
    before = outputs(est)
    est.update([])
    assert_same_outputs(before, outputs(est), "before vs after update([])")


def check_reobservation(make: Factory) -> None:
    """A landmark seen again: its covariance shrinks and its mean moves toward the new sight."""
    cov = np.eye(2) * 0.04
    est = make()
    est.reset(np.zeros(3), PRIOR_COV)
    est.update([Observation(5, [3.0, 1.0], cov)])
    mean1, cov1 = est.landmarks()[5]
    est.predict(Odometry([0.0, 0.0, 0.0], PRIOR_COV))
    est.update([Observation(5, [3.4, 0.8], cov)])
    mean2, cov2 = est.landmarks()[5]
    target = inverse_observe(est.pose()[0], np.array([3.4, 0.8]))
    assert np.trace(cov2) < 0.9 * np.trace(cov1), (
        f"landmark covariance did not shrink on a second sight: trace {np.trace(cov1):.4g} -> {np.trace(cov2):.4g}"
    )
    assert np.min(np.linalg.eigvalsh(cov1 - cov2)) >= -1e-9, "landmark covariance grew in some direction"
    d1, d2 = np.linalg.norm(mean1 - target), np.linalg.norm(mean2 - target)
    assert d2 < 0.75 * d1, (
        f"landmark mean did not move toward the second sight {target.tolist()}: "
        f"{np.asarray(mean1).tolist()} -> {np.asarray(mean2).tolist()}"
    )


def check_heading_wrap(make: Factory) -> None:
    """Driving in circles across +-pi: headings stay in [-pi, pi), the noiseless truth is
    tracked, and positions never jump."""
    problem = circles()
    traj = _trajectory_like_truth(run(make(), problem), problem)
    heading = traj[:, 2]
    outside = heading[(heading < -np.pi) | (heading >= np.pi)]
    assert outside.size == 0, f"headings outside [-pi, pi): {outside.tolist()}"
    pos_err = np.linalg.norm(traj[:, :2] - problem.truth[:, :2], axis=1)
    ang_err = np.abs(wrap_angle(heading - problem.truth[:, 2]))
    assert pos_err.max() < 1e-3 and ang_err.max() < 1e-3, (
        f"noiseless circles: max position error {pos_err.max():.3g} m, heading error {ang_err.max():.3g} rad "
        f"(at step {int(np.argmax(pos_err + ang_err))})"
    )
    jumps = np.linalg.norm(np.diff(traj[:, :2], axis=0), axis=1)
    true_step = np.linalg.norm(np.diff(problem.truth[:, :2], axis=0), axis=1)
    assert np.all(jumps < 2.0 * true_step), f"the position jumps by {jumps.max():.3g} m in one step"


def check_covariances_psd(make: Factory) -> None:
    """Pose and landmark covariances are symmetric positive semi-definite after many steps."""
    problem = square_loop(2)
    est = make()
    for steps in (len(problem.steps) // 2, len(problem.steps)):
        run(est, problem, steps)
        assert_symmetric_psd(np.asarray(est.pose()[1]), f"pose covariance after {steps} steps")
        for lid, (_, cov) in est.landmarks().items():
            assert_symmetric_psd(np.asarray(cov), f"landmark {lid} covariance after {steps} steps")


def check_trajectory_length(make: Factory) -> None:
    """trajectory() holds one pose more than the predicts since reset, empty updates included."""
    problem = square_loop(1)
    est = make()
    est.reset(problem.prior_pose, problem.prior_cov)
    for k, (odometry, observations) in enumerate(problem.steps[:8], start=1):
        est.predict(odometry)
        est.update(observations if k % 2 else [])
        length = len(est.trajectory())
        assert length == k + 1, f"trajectory() has {length} poses after {k} predicts, expected {k + 1}"


def check_accuracy(make: Factory) -> None:
    """On a gently noisy square loop the estimate stays close to the truth (a sanity bound)."""
    problem = square_loop(1, seed=7)
    est = run(make(), problem)
    traj = _trajectory_like_truth(est, problem)
    rmse = float(np.sqrt(np.mean(np.sum((traj[:, :2] - problem.truth[:, :2]) ** 2, axis=1))))
    final = between(problem.truth[-1], est.pose()[0])
    assert rmse < 0.3, f"position RMSE {rmse:.3f} m on a gently noisy square loop (bound 0.3 m)"
    assert abs(final[2]) < 0.1, f"final heading off by {final[2]:.3f} rad (bound 0.1 rad)"
    for lid, (mean, _) in est.landmarks().items():
        err = float(np.linalg.norm(np.asarray(mean) - problem.landmarks[lid]))
        assert err < 0.5, f"landmark {lid} off by {err:.3f} m (bound 0.5 m)"


def check_invalid_input(make: Factory) -> None:
    """predict(None) and update([None]) raise TypeError or ValueError."""
    for call, arg in (("predict", None), ("update", [None])):
        est = make()
        est.reset(np.zeros(3), np.eye(3) * 1e-4)
        try:
            getattr(est, call)(arg)
        except (TypeError, ValueError):
            continue
        raise AssertionError(f"{call}({arg!r}) did not raise TypeError or ValueError")


def check_consistency_outputs(make: Factory) -> None:
    """What an estimator offers the consistency tests (`estimators.protocol`), where it offers
    it: pose_covariance_every an int >= 0; trajectory_covariances() one symmetric PSD 3 x 3 per
    pose of trajectory(); nis() a finite value >= 0 and an int dof >= 0 after each update,
    (0.0, 0) after an empty one. An estimator offering none passes."""
    every = getattr(make(), "pose_covariance_every", None)
    assert every is None or (isinstance(every, int) and not isinstance(every, bool) and every >= 0), (
        f"pose_covariance_every must be an int >= 0, got {every!r}")
    problem = square_loop(1)
    est = make()
    est.reset(problem.prior_pose, problem.prior_cov)
    est.update(problem.initial_observations)
    offers_nis = callable(getattr(est, "nis", None))
    for k, (odometry, observations) in enumerate(problem.steps, start=1):
        est.predict(odometry)
        est.update(observations)
        if offers_nis:
            value, dof = est.nis()
            assert np.isfinite(value) and value >= 0, f"nis() value {value!r} after step {k}: expected finite >= 0"
            assert isinstance(dof, (int, np.integer)) and dof >= 0, f"nis() dof {dof!r} after step {k}: expected an int >= 0"
    if offers_nis:
        est.predict(problem.steps[0][0])
        est.update([])
        assert est.nis() == (0.0, 0), f"nis() after update([]) is {est.nis()!r}, expected (0.0, 0)"
    if callable(getattr(est, "trajectory_covariances", None)):
        covs = np.asarray(est.trajectory_covariances())
        _assert_float_array(covs, (len(est.trajectory()), 3, 3), "trajectory_covariances()")
        for k, cov in enumerate(covs):
            assert_symmetric_psd(cov, f"trajectory_covariances()[{k}]")


CHECKS: tuple[Callable[[Factory], None], ...] = (
    check_protocol,
    check_output_shapes,
    check_trajectory_length,
    check_determinism,
    check_reset,
    check_empty_update,
    check_invalid_input,
    check_covariances_psd,
    check_reobservation,
    check_accuracy,
    check_heading_wrap,
    check_consistency_outputs,
)


class ConformanceError(AssertionError):
    """Some checks failed; `failures` maps each failed check's name to its reason, in order."""

    def __init__(self, label: str, failures: dict[str, str]):
        lines = "\n".join(f"  {name}: {reason}" for name, reason in failures.items())
        super().__init__(f"estimator {label} failed {len(failures)} of {len(CHECKS)} checks:\n{lines}")
        self.failures = failures


def check_estimator(name_or_factory: str | Callable[..., Estimator], **params) -> None:
    """Run every check in CHECKS on fresh instances; raise ConformanceError (an AssertionError)
    naming the estimator and each failed check with its reason.

    name_or_factory: a registered name (built through `estimators.create(name, **params)`) or a
    class / callable returning a fresh estimator when called with `params`.
    """
    if isinstance(name_or_factory, str):
        label = repr(name_or_factory)

        def make() -> Estimator:
            return create(name_or_factory, **params)
    elif callable(name_or_factory):
        label = getattr(name_or_factory, "__qualname__", repr(name_or_factory))

        def make() -> Estimator:
            return name_or_factory(**params)
    else:
        raise TypeError(f"check_estimator expects a name or a factory, got {name_or_factory!r}")
    failures: dict[str, str] = {}
    try:
        built = factory(name_or_factory) if isinstance(name_or_factory, str) else name_or_factory
        if takes_robust(built, label):
            for policy in (None, *(Robust(kind) for kind in KINDS)):
                built(**{**params, "robust": policy})
    except Exception as exc:
        failures["states_its_outlier_policy"] = f"{type(exc).__name__}: {exc}"
    for check in CHECKS:
        try:
            check(make)
        except AssertionError as exc:
            failures[check.__name__] = str(exc)
        except Exception as exc:  # a crash inside the estimator fails this check only
            failures[check.__name__] = f"raised {type(exc).__name__}: {exc}"
    if failures:
        raise ConformanceError(label, failures)
