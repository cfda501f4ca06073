"""Runs estimators on one data set's stream and collects what they produce, never letting one
failure take the others down.

Each estimator is created, reset to the data set's prior, given the initial observations, then
`predict(odometry)` and `update(observations)` step by step. "step k" in a failure reason is
the k-th odometry step (1-based, the pose index it reaches); "step 0" is the reset and the
initial observations. `seconds` is the time spent inside the estimator (perf_counter): reset,
every predict and update, and the final trajectory() and landmarks() calls (a smoother may
optimise there); of the pose() calls recorded for the NEES, see below.

What the consistency tests need is recorded as the estimator offers it (`estimators.protocol`):
pose() after every update where the covariance is cheap (`cheap_pose_covariance`, the
Kalman-type filters) or every `pose_covariance_every` steps (iSAM2), else not at all (the
online NEES is n/a); the NIS of each update (`nis()`, the filters); the covariance of every
final pose (`trajectory_covariances()`, the smoothers), asked after trajectory(). Of these only
the pose() calls of an estimator whose covariance is not cheap count in `seconds`: answering
them is its own work (iSAM2 computes a marginal); and such an estimator is asked only on a data
set with ground truth, the one kind an online NEES can be measured on (Victoria Park's iSAM2 is
not slowed for nothing).

Whatever an estimator raises fails its run only, BaseException included (a plug-in calling
sys.exit() fails its row with "called sys.exit(3)", the other rows finish): only the user
stopping the command goes through, as `Interrupted` (a signal, see `bench.cli.main`) or as a
KeyboardInterrupt where Ctrl-C still has Python's own handler (then it may be the user's).

Every estimator named from the registry is built under one outlier policy (`estimators.robust`;
`estimators.registry.create_under`), the benchmark's `robust`; one that declares it ignores
policies is built as it is, and its row says so (`policy_of`).

The reference is the data set's truth, else the batch optimum (the 'batch' estimator's
result, reused when 'batch' is among those run, otherwise run once on its own, under the same
policy: the optimum of the problem every row solves). A batch
optimum that fails leaves no reference: every metric is n/a, and the benchmark counts it as a
failure of its own (`Benchmark.failures`), saying why.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

import numpy as np

import estimators
from bench.core.dataset import Dataset
from bench.core.errors import Interrupted
from bench.core.metrics import Evaluation, Metrics, compute_metrics
from bench.core.progress import Progress
from estimators.protocol import Estimator
from estimators.robust import DEFAULT, Robust

Factory = Callable[[], Estimator]
REFERENCE_ESTIMATOR = "batch"


def stops_the_command(exc: BaseException) -> bool:
    """Whether `exc` is the user stopping the command rather than an estimator failing: an
    `Interrupted`, or a KeyboardInterrupt while SIGINT has Python's default handler (nobody
    took Ctrl-C over, so it may be the user's; where it is taken over, as by the command line,
    or ignored, as in a worker process, a KeyboardInterrupt is the estimator's own)."""
    return isinstance(exc, Interrupted) or (
        isinstance(exc, KeyboardInterrupt) and signal.getsignal(signal.SIGINT) is signal.default_int_handler)


def failure_reason(exc: BaseException) -> str:
    """What an estimator's exception says in its row: "Type: message", "called sys.exit(3)"."""
    if isinstance(exc, SystemExit):
        return f"called sys.exit({'' if exc.code is None else repr(exc.code)})"
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


@dataclass(frozen=True, eq=False)
class RunResult:
    """One estimator's run. error is None on success, else the reason ("step k: Type: ...");
    trajectory (T + 1, 3) and landmarks (id -> (mean, cov)) are None after a failure;
    pose_means / pose_covariances ((K, 3) / (K, 3, 3)) are the pose() recorded after the
    updates of steps `pose_steps` (K,), every step (0..T) where pose_steps is None, or None when
    nothing was recorded; final_covariances (T + 1, 3, 3) the covariance of each pose of the
    trajectory where the estimator gives one; nis (T + 1, 2) each update's NIS and its degrees
    of freedom where it gives them; robust the outlier policy it ran under, as its row shows it
    (`policy_of`; "as built" for a factory handed in); association the score of an estimator fed
    through the association stage (`bench.core.association.Associated`), else None, and
    association_links its pairs as lines to draw (frame, detection x, y, landmark x, y, correct)."""

    name: str
    error: str | None
    trajectory: np.ndarray | None
    landmarks: dict[int, tuple[np.ndarray, np.ndarray]] | None
    pose_means: np.ndarray | None
    pose_covariances: np.ndarray | None
    seconds: float
    n_steps: int
    robust: str = "as built"
    pose_steps: np.ndarray | None = None
    final_covariances: np.ndarray | None = None
    nis: np.ndarray | None = None
    association: dict[str, float | int | None] | None = None  # an estimator fed through the association stage
    association_links: np.ndarray | None = None  # its pairs as lines (K, 6), `Scoring.links`

    @property
    def ok(self) -> bool:
        return self.error is None

    @property
    def recorded_steps(self) -> np.ndarray | None:
        """The steps of pose_means / pose_covariances (None when nothing was recorded)."""
        if self.pose_means is None:
            return None
        return np.arange(self.n_steps + 1) if self.pose_steps is None else self.pose_steps

    def landmark_means(self) -> dict[int, np.ndarray] | None:
        return None if self.landmarks is None else {i: m for i, (m, _) in self.landmarks.items()}


@dataclass(frozen=True, eq=False)
class Reference:
    """What estimates are measured against. is_truth: ground truth (NEES applies) rather than
    an estimate such as the batch optimum; landmarks may be None."""

    source: str
    trajectory: np.ndarray
    landmarks: dict[int, np.ndarray] | None
    is_truth: bool


@dataclass(frozen=True, eq=False)
class Benchmark:
    """Every estimator's result on one stream and the reference they are measured against.
    reference None: it failed (reference_error says why, e.g. "the batch optimum failed (step 3:
    ConvergenceError: ...)"), so no row has a metric; that is a failure of its own (`failures`)."""

    dataset: str
    stream_hash: str
    n_steps: int
    results: tuple[RunResult, ...]
    reference: Reference | None
    reference_error: str  # "" when there is a reference
    robust: Robust  # the outlier policy the registry's estimators were built under

    @property
    def failed(self) -> tuple[RunResult, ...]:
        return tuple(r for r in self.results if not r.ok)

    @property
    def reference_text(self) -> str:
        """What the metrics are measured against: the reference's source, or why there is none."""
        return self.reference.source if self.reference is not None else self.reference_note

    @property
    def reference_note(self) -> str:
        """The reference line of a table without one: that it failed, why, and what that leaves."""
        return f"FAILED: {self.reference_error}, so every metric is n/a"

    @property
    def reference_failure(self) -> tuple[str, str] | None:
        """("the reference of <data set>", why) if the reference failed, else None."""
        return None if self.reference is not None else (f"the reference of {self.dataset}", self.reference_error)

    @property
    def failures(self) -> tuple[tuple[str, str], ...]:
        """(what, why) of each failure: every failed run, then the reference if it failed."""
        runs = tuple((r.name, r.error) for r in self.failed)
        return runs if self.reference_failure is None else (*runs, self.reference_failure)


def covariance_every(estimator: Estimator) -> int:
    """Every how many steps the runner records pose() (0: never; see the module docstring)."""
    every = getattr(estimator, "pose_covariance_every", None)
    if every is None:
        return 1 if getattr(estimator, "cheap_pose_covariance", False) else 0
    if isinstance(every, bool) or not isinstance(every, int) or every < 0:
        raise ValueError(f"pose_covariance_every: expected an int >= 0, got {every!r}")
    return every


def named_spec(spec: str | tuple[str, Factory] | tuple[str, Factory, str], robust: Robust = DEFAULT
               ) -> tuple[str, Factory, str]:
    """A registry name (built under the outlier policy `robust`), a (name, factory) pair (built
    as the factory does) or a (name, factory, policy) triple (a factory whose policy is known:
    a registry estimator wrapped, as the association stage does), as (name, factory, the policy
    its row shows: `policy_of`, "as built" for a pair)."""
    if isinstance(spec, str):
        return spec, lambda: estimators.registry.create_under(spec, robust), policy_of(spec, robust)
    name, factory, *policy = spec
    return name, factory, policy[0] if policy else "as built"


def policy_of(name: str, robust: Robust) -> str:
    """The outlier policy a row of registry estimator `name` runs under `robust`: its spelling,
    "ignored" (the estimator declares it has no use for one), "as built" (not a registry name)
    or "none stated" (an estimator that neither takes nor ignores one: its row fails)."""
    try:
        return estimators.registry.policy_label(name, robust)
    except estimators.registry.UnknownEstimatorError:
        return "as built"
    except (ImportError, TypeError):
        return "none stated"


def _finite(name: str, value: np.ndarray) -> None:
    if not np.all(np.isfinite(value)):
        raise FloatingPointError(f"{name} is not finite")


def run_one(name: str, factory: Factory, dataset: Dataset, *, progress: str = "auto",
            robust: str = "as built") -> RunResult:
    """Run one estimator on `dataset`; any exception (but the user's stop, see the module
    docstring) or non-finite output becomes a failed result naming the step. `robust`: the
    policy label the result carries (`named_spec`)."""
    n = len(dataset.steps)
    seconds = 0.0
    # pose() and nis() as the steps go, filled in place (an array per pose took 330 bytes a step)
    means: np.ndarray | None = None
    covs: np.ndarray | None = None
    nis: np.ndarray | None = None
    every = 0
    stage = "create"

    def failed(reason: str) -> RunResult:
        return RunResult(name, reason, None, None, None, None, seconds, n, robust)

    def record(k: int, estimator: Estimator) -> None:
        mean, cov = estimator.pose()
        for label, value, into in (("pose() mean", mean, means), ("pose() covariance", cov, covs)):
            _finite(label, value)
            if np.shape(value) != into.shape[1:]:
                raise ValueError(f"{label} has shape {np.shape(value)}, expected {into.shape[1:]}")
            into[k // every] = value

    def record_nis(k: int, estimator: Estimator) -> None:
        value, dof = estimator.nis()
        if not (np.isfinite(value) and value >= 0 and int(dof) == dof and dof >= 0):
            raise ValueError(f"nis() returned ({value!r}, {dof!r}); expected a finite value >= 0 and an int dof >= 0")
        nis[k] = value, dof

    try:
        estimator = factory()
        bind = getattr(estimator, "bind", None)  # told what it will be fed (the association stage's wrapper)
        if callable(bind):
            stage = "bind()"
            bind(dataset)
        stage = "step 0"
        every = covariance_every(estimator)
        counted = not getattr(estimator, "cheap_pose_covariance", False)
        if counted and dataset.truth is None:
            every = 0
        if every:
            means, covs = np.empty((n // every + 1, 3)), np.empty((n // every + 1, 3, 3))
        if callable(getattr(estimator, "nis", None)):
            nis = np.empty((n + 1, 2))
        with Progress(n, name, mode=progress) as bar:
            t0 = time.perf_counter()
            for k in dataset.feed(estimator):
                asked = every and k % every == 0
                if asked and counted:
                    record(k, estimator)
                seconds += time.perf_counter() - t0
                if asked and not counted:
                    record(k, estimator)
                if nis is not None:
                    record_nis(k, estimator)
                if k:
                    bar.advance()
                stage = f"step {k + 1}"
                t0 = time.perf_counter()
        stage = "trajectory()"
        t0 = time.perf_counter()
        trajectory = np.array(estimator.trajectory(), float)
        stage = "landmarks()"
        landmarks = {
            int(i): (np.array(m, float), np.array(c, float)) for i, (m, c) in estimator.landmarks().items()
        }
        seconds += time.perf_counter() - t0
        final = None
        if callable(getattr(estimator, "trajectory_covariances", None)):
            stage = "trajectory_covariances()"
            final = np.array(estimator.trajectory_covariances(), float)
        stage = "association_score()"
        score = getattr(estimator, "association_score", None)
        association = dict(score()) if callable(score) else None
        stage = "association_links()"
        links = getattr(estimator, "association_links", None)
        links = np.asarray(links(), float).reshape(-1, 6) if callable(links) else None
    except BaseException as exc:  # one estimator must not take the benchmark down
        if stops_the_command(exc):
            raise
        return failed(f"{stage}: {failure_reason(exc)}")
    steps = None if every in (0, 1) else np.arange(0, n + 1, every)
    result = RunResult(name, None, trajectory, landmarks, means, covs, seconds, n, robust, steps, final, nis,
                       association, links)
    problem = output_problem(result)
    return result if problem is None else failed(problem)


def fed_to(name: str, dataset: Dataset) -> Dataset:
    """What run `name` is fed of `dataset`: the batch reference its identified observations
    (`Dataset.identified`: the truth has no clutter), any other run all of it."""
    return dataset.identified() if name == REFERENCE_ESTIMATOR else dataset


def output_problem(result: RunResult) -> str | None:
    """Why a successful run's output cannot be used (the trajectory's shape; a pose, landmark or
    recorded pose that is not finite), or None. Every run passes it, fresh (`run_one`) or read
    back from the run cache, so a cached entry is trusted no more than a new run."""
    n = result.n_steps
    trajectory = result.trajectory
    if trajectory is None or result.landmarks is None:
        return "no trajectory or landmarks"
    if trajectory.shape != (n + 1, 3):
        return f"trajectory(): shape {trajectory.shape}, expected ({n + 1}, 3)"
    bad_rows = np.flatnonzero(~np.all(np.isfinite(trajectory), axis=1))
    if bad_rows.size:
        return f"step {bad_rows[0]}: trajectory() pose {bad_rows[0]} is not finite"
    bad_landmarks = [i for i, (m, c) in result.landmarks.items()
                     if not (np.all(np.isfinite(m)) and np.all(np.isfinite(c)))]
    if bad_landmarks:
        return f"landmarks(): landmark {sorted(bad_landmarks)[0]} is not finite"
    for label, recorded in (("pose() mean", result.pose_means), ("pose() covariance", result.pose_covariances),
                            ("nis()", result.nis)):
        if recorded is not None and not np.all(np.isfinite(recorded)):
            return f"{label} is not finite"
    final = result.final_covariances
    if final is not None:
        if final.shape != (n + 1, 3, 3):
            return f"trajectory_covariances(): shape {final.shape}, expected ({n + 1}, 3, 3)"
        if not np.all(np.isfinite(final)):
            return "trajectory_covariances() is not finite"
    return None


def truth_reference(dataset: Dataset) -> Reference | None:
    if dataset.truth is None:
        return None
    return Reference("ground truth", np.asarray(dataset.truth, float), dataset.landmarks_truth, True)


def run_estimators(
    dataset: Dataset,
    names_or_factories: Iterable[str | tuple[str, Factory]] | Mapping[str, Factory],
    *,
    reference: Reference | None = None,
    progress: bool | str = True,
    robust: Robust = DEFAULT,
) -> Benchmark:
    """Every estimator on the same stream, and the reference they are measured against
    (`reference` if given, else the truth, else the batch optimum).

    names_or_factories: registry names and/or (name, factory) pairs, or a name -> factory map.
    progress: True / "auto" draws a bar on a terminal, "always" forces it, False / "never";
    robust: the outlier policy the registry's estimators are built under."""
    mode = ("auto" if progress else "never") if isinstance(progress, bool) else progress
    specs = list(names_or_factories.items()) if isinstance(names_or_factories, Mapping) else list(names_or_factories)
    named = [named_spec(s, robust) for s in specs]
    names = [n for n, _, _ in named]
    if len(set(names)) != len(names):
        raise ValueError(f"estimator names must be unique, got {names}")
    results = tuple(run_one(name, factory, dataset, progress=mode, robust=policy) for name, factory, policy in named)
    batch = None
    if reference is None and needs_batch(dataset, names):
        name, factory, policy = named_spec(REFERENCE_ESTIMATOR, robust)
        batch = run_one(name, factory, fed_to(name, dataset), progress=mode, robust=policy)
    return benchmark_of(dataset, results, robust, batch, reference)


def needs_batch(dataset: Dataset, names: Iterable[str]) -> bool:
    """Whether the reference must come from a batch run of its own: no truth, no 'batch' among
    the estimators."""
    return dataset.truth is None and REFERENCE_ESTIMATOR not in set(names)


def benchmark_of(dataset: Dataset, results: tuple[RunResult, ...], robust: Robust, batch: RunResult | None = None,
                 reference: Reference | None = None) -> Benchmark:
    """The benchmark of `results` on `dataset`, measured against `reference` if given, else the
    truth, else the batch optimum (`batch`, or the 'batch' estimator among the results)."""
    error = ""
    if reference is None:
        reference = truth_reference(dataset)
    if reference is None:
        batch = batch or next((r for r in results if r.name == REFERENCE_ESTIMATOR), None)
        if batch is not None and batch.ok:
            reference = Reference("batch optimum", batch.trajectory, batch.landmark_means(), False)
        else:
            error = f"the batch optimum failed ({batch.error})" if batch else "the batch optimum was not run"
    return Benchmark(dataset.name, dataset.stream_hash(), len(dataset.steps), results, reference, error, robust)


def evaluate(result: RunResult, reference: Reference | None, evaluation: Evaluation = Evaluation()) -> Metrics:
    """The metrics of one result against the reference (NEES only against ground truth), under
    `evaluation` (the alignment and RPE distances; applied here, to a run fresh or cached)."""
    on_truth = reference is not None and reference.is_truth
    return compute_metrics(
        result.trajectory,
        result.landmark_means(),
        reference=None if reference is None else reference.trajectory,
        reference_landmarks=None if reference is None else reference.landmarks,
        pose_means=result.pose_means,
        pose_covariances=result.pose_covariances,
        pose_steps=result.pose_steps,
        final_covariances=result.final_covariances,
        nis=result.nis,
        truth=reference.trajectory if on_truth else None,
        seconds=result.seconds if result.ok else None,
        n_steps=result.n_steps,
        evaluation=evaluation,
    )
