"""`python -m bench.experiments.perf`: seconds and peak memory of each built-in estimator's full Victoria
Park run, each in a fresh subprocess (its own ru_maxrss is the honest peak), plus the measured
alternatives for the exact xy factor, written to results/perf.md with the machine and command.

A run is timed from reset through every step to the final trajectory(), pose() and
landmarks() (a batch solver optimises there); loading the data set is not timed. An estimator
that fails gets a row saying why; the others still run.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import gtsam
import numpy as np

from bench.data import Dataset, load
from bench.core.machine import machine_line, usable_cpus
from bench.reports.files import write_report
from bench.core.timing import median_seconds
from estimators import available, create
from estimators.factors import (
    GraphBuilder,
    landmark_key,
    noise,
    odometry_factor,
    pose_key,
    prior_factor,
    time_series,
    xy_factor,
)

BUILTIN = ("ekf", "ckf", "srckf", "isam2", "batch")
TARGETS = {"ekf": "<= 2 s", "isam2": "<= 10 s", "batch": "<= 10 s"}
MEMORY_TARGET_MIB = 1024
DATASET = "victoria-park"


# -- one estimator run (inside the child process) --------------------------------------------
def feed(name: str, dataset: Dataset):
    """Reset, every step, then the final queries: the full run as a runner makes it."""
    est = create(name)
    dataset.drive(est)
    est.trajectory(), est.pose(), est.landmarks()
    return est


def timed_run(name: str, dataset: Dataset) -> tuple[float, object]:
    """Seconds for one full run of estimator `name` over `dataset` (see `feed`), and the estimator."""
    start = time.perf_counter()
    est = feed(name, dataset)
    return time.perf_counter() - start, est


def child(name: str) -> None:
    dataset = load(DATASET)
    seconds, _ = timed_run(name, dataset)
    peak_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    print(json.dumps({"seconds": seconds, "peak_mib": peak_kib / 1024, "hash": dataset.stream_hash()}))


def run_child(name: str, timeout: float) -> dict:
    """One fresh-process run: {"seconds", "peak_mib", "hash"} or {"error"}."""
    cmd = [sys.executable, "-m", "bench.experiments.perf", "--child", name]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"error": f"timed out after {timeout:.0f} s"}
    if proc.returncode != 0:
        lines = (proc.stderr or proc.stdout).strip().splitlines() or [f"exit status {proc.returncode}"]
        return {"error": lines[-1][:300]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


# -- the exact xy factor: measured alternatives ---------------------------------------------
def _custom_xy_factor(step: int, obs) -> gtsam.CustomFactor:
    """The exact xy factor as a Python callback (the slow alternative, measured only here)."""
    z = obs.xy.copy()

    def error(this: gtsam.CustomFactor, values: gtsam.Values, jacobians) -> np.ndarray:
        pose = values.atPose2(this.keys()[0])
        h = pose.transformTo(values.atPoint2(this.keys()[1]))
        if jacobians is not None:
            c, s = np.cos(pose.theta()), np.sin(pose.theta())
            jacobians[0] = np.array([[-1.0, 0.0, h[1]], [0.0, -1.0, -h[0]]])
            jacobians[1] = np.array([[c, s], [-s, c]])
        return h - z

    return gtsam.CustomFactor(noise(obs.cov), [pose_key(step), landmark_key(obs.landmark)], error)


def _bearing_range_factor(step: int, obs) -> gtsam.BearingRangeFactor2D:
    """The shortcut: bearing and range with the covariance transformed to polar (first order)."""
    x, y = obs.xy
    r2 = x * x + y * y
    r = np.sqrt(r2)
    jac = np.array([[-y / r2, x / r2], [x / r, y / r]])
    return gtsam.BearingRangeFactor2D(
        pose_key(step), landmark_key(obs.landmark), gtsam.Rot2(np.arctan2(y, x)), r, noise(jac @ obs.cov @ jac.T)
    )


def _graph(dataset: Dataset, xy_factor) -> gtsam.NonlinearFactorGraph:
    """The whole data set's graph with `xy_factor(step, observation)` for the observations."""
    graph = gtsam.NonlinearFactorGraph()
    graph.add(prior_factor(dataset.prior_pose, dataset.prior_cov))
    for k, step in enumerate(dataset.steps, start=1):
        graph.add(odometry_factor(k, step.odometry))
    for k, obs in _observations(dataset):
        graph.add(xy_factor(k, obs))
    return graph


def _dead_reckoning(dataset: Dataset) -> gtsam.Values:
    """Poses by composing odometry, landmarks from their first sight (GraphBuilder's guesses)."""
    builder = GraphBuilder()
    builder.reset(dataset.prior_pose, dataset.prior_cov)
    builder.add_observations(dataset.initial_observations)
    for step in dataset.steps:
        builder.add_odometry(step.odometry)
        builder.add_observations(step.observations)
    return builder.take()[1]


def _observations(dataset: Dataset):
    yield from ((0, o) for o in dataset.initial_observations)
    for k, step in enumerate(dataset.steps, start=1):
        yield from ((k, o) for o in step.observations)


def factor_section(dataset: Dataset, optimum: gtsam.Values) -> str:
    """How the exact factor is made fast: DeltaFactor vs CustomFactor vs bearing-range."""
    exact, custom, polar = (_graph(dataset, f) for f in (xy_factor, _custom_xy_factor, _bearing_range_factor))
    start = _dead_reckoning(dataset)
    n_obs = dataset.n_observations

    def gn_iteration(graph: gtsam.NonlinearFactorGraph) -> None:
        gtsam.GaussNewtonOptimizer(graph, start).iterate()

    rows = []
    for label, graph, repeats in (("DeltaFactor (C++)", exact, 5), ("CustomFactor (Python)", custom, 1)):
        lin = median_seconds(lambda: graph.linearize(start), repeats)
        it = median_seconds(lambda: gn_iteration(graph), repeats)
        rows.append(f"| {label} | {lin:.3f} | {it:.3f} | {1e6 * it / n_obs:.0f} |")
    keys = [pose_key(k) for k in range(len(dataset.steps) + 1)]
    params = gtsam.LevenbergMarquardtParams()
    params.setRelativeErrorTol(1e-10)
    polar_opt = gtsam.LevenbergMarquardtOptimizer(polar, optimum, params).optimize()
    shift = time_series(keys, polar_opt)[:, :2] - time_series(keys, optimum)[:, :2]
    rmse = float(np.sqrt(np.mean(np.sum(shift**2, axis=1))))
    return "\n".join(
        [
            "## How the exact factor is made fast",
            "",
            "The xy factor error R(theta)^T (l - t) - z with the 2x2 covariance is gtsam_unstable's",
            "`DeltaFactor` (`Pose2.transformTo(point) - measured`, analytic Jacobians in C++, shipped",
            "in the gtsam wheel); `tests/test_gtsam_estimators.py` checks its error against",
            "`estimators.models.observe` numerically. Measured on the whole Victoria Park graph",
            f"({exact.size()} factors, {n_obs} observations) at dead reckoning:",
            "",
            "| xy factor | graph.linearize (s) | one Gauss-Newton iteration (s) | us per observation per iteration |",
            "| --- | --- | --- | --- |",
            *rows,
            "",
            "This gtsam wheel is built without TBB (libgtsam links no libtbb), so restricting TBB's",
            "pool cannot help here. The cost is in the Python callback. Called from Python,",
            "`graph.linearize(values)` is cheap. Inside an optimizer every callback costs",
            "milliseconds (last column). In a separate probe, not part of this command, one",
            "CustomFactor per pose, that cost grew with the number of variables: about 2.4 ms per",
            "callback at 8000 variables. This fits the wrapper copying the optimizer's internal",
            "Values into a new Python object for each callback. A C++ factor makes no callback.",
            "",
            "The shortcut `BearingRangeFactor2D` with the covariance transformed to polar coordinates",
            f"is a different model: its optimum lies {rmse:.3f} m RMSE (poses) from the exact one.",
            "A numpy linearisation into a GaussianFactorGraph was not needed: DeltaFactor is exact",
            "and already fast.",
        ]
    )


# -- the report ---------------------------------------------------------------------------------
def report(results: dict[str, list[dict]], dataset: Dataset, command: str, repeats: int, extra: list[str]) -> str:
    lines = [
        "# Performance: each estimator's full Victoria Park run",
        "",
        f"Command: `{command}` (from the repository root).",
        "",
        "The main job's own time and memory (`vslam-bench table2` cold, warm and with `--recompute`) "
        "are in `perf_table2.md` (`python -m bench.experiments.perf_table2`).",
        "",
        f"- machine: {machine_line([usable_cpus()])}",
        f"- data: {dataset.name}, {len(dataset.steps)} steps, {dataset.n_observations} observations, "
        f"{len(dataset.landmark_ids())} landmarks, stream hash {dataset.stream_hash()}",
        "",
        f"Seconds: median of {repeats} runs, each in a fresh process, from reset through every step to the",
        "final trajectory(), pose() and landmarks() (loading the data is not timed). Peak memory: the",
        "largest ru_maxrss of those processes (Python, numpy, gtsam and the data set included).",
        "",
        "| estimator | seconds (median) | all runs (s) | target | peak memory (MiB) | status |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for name, runs in results.items():
        ok = [r for r in runs if "error" not in r]
        target = TARGETS.get(name, "")
        if not ok:
            lines.append(f"| {name} | - | - | {target} | - | failed: {runs[0]['error']} |")
            continue
        bad_hash = {r["hash"] for r in ok} - {dataset.stream_hash()}
        status = "ok" if len(ok) == len(runs) else f"{len(runs) - len(ok)} runs failed: {runs[0].get('error', '')}"
        if bad_hash:
            status = f"different stream hash {sorted(bad_hash)}"
        secs = [r["seconds"] for r in ok]
        peak = max(r["peak_mib"] for r in ok)
        lines.append(
            f"| {name} | {statistics.median(secs):.2f} | {', '.join(f'{s:.2f}' for s in secs)} | {target} "
            f"| {peak:.0f} (target <= {MEMORY_TARGET_MIB}) | {status} |"
        )
    return "\n".join(lines + [""] + extra) + "\n"


def scaling() -> list[str]:
    """bench.experiments.perf_scaling's section (or why it failed)."""
    try:
        from bench.experiments.perf_scaling import scaling_section

        return ["", scaling_section()]
    except Exception as exc:  # its failure must not lose the table above
        return ["", f"(bench.experiments.perf_scaling.scaling_section failed: {type(exc).__name__}: {exc})"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.experiments.perf", description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="runs per estimator (median reported)")
    parser.add_argument("--out", default="results/perf.md")
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds allowed per run")
    parser.add_argument("--estimators", nargs="*", help="a subset of the built-ins")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        child(args.child)
        return 0
    dataset = load(DATASET)
    names = [n for n in available() if n in BUILTIN and (not args.estimators or n in args.estimators)]
    results = {}
    for name in names:
        results[name] = [run_child(name, args.timeout) for _ in range(args.repeats)]
        print(name, results[name], file=sys.stderr, flush=True)
    optimum = feed("batch", dataset).optimum().values
    extra = [factor_section(dataset, optimum), *scaling()]
    command = " ".join(["python -m bench.experiments.perf", *(argv if argv is not None else sys.argv[1:])])
    write_report(Path(args.out), report(results, dataset, command, args.repeats, extra))
    return 0


if __name__ == "__main__":
    sys.exit(main())
