"""`vslam-bench perf`'s files: results/perf.md (the fresh-process table, the xy-factor section,
the scaling section) and results/figures/perf_scaling.png; with `--scaling-only`,
results/perf_scaling.md. Presentation only: the numbers come from `bench.experiments.perf` and
`bench.experiments.perf_scaling`."""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from pathlib import Path

from bench.core.machine import machine_line, package, usable_cpus
from bench.experiments.perf import BuildingResult, EstimatorRuns, FactorResult, PerfResult
from bench.experiments.perf_scaling import OURS, TIMED, ScalingResult, slope
from bench.reports.files import save_figure, write_report

TARGETS = {"ekf": "<= 2 s", "isam2": "<= 10 s", "batch": "<= 10 s"}
# Issue 12 item 5: the SRCKF at most this many times the EKF's time per building run, on the
# CKF's trajectory to this many metres.
SRCKF_RATIO_TARGET = 3.0
SRCKF_FROM_CKF_TARGET_M = 1e-6
MEMORY_TARGET_MIB = 1024
SCALING_COMMAND = "vslam-bench perf --scaling-only"
FIGURE = Path("figures") / "perf_scaling.png"  # beside the markdown file
TITLES = {"victoria-park": "Victoria Park"}


def _title(dataset: str) -> str:
    return TITLES.get(dataset, dataset)


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + ["| " + " | ".join(r) + " |" for r in rows]


# -- the exact xy factor ----------------------------------------------------------------------
def factor_markdown(factors: FactorResult, dataset: str) -> str:
    """How the exact factor is made fast: DeltaFactor vs CustomFactor vs bearing-range."""
    rows = [f"| {t.label} | {t.linearize:.3f} | {t.iteration:.3f} | {1e6 * t.iteration / factors.observations:.0f} |"
            for t in factors.timings]
    return "\n".join(
        [
            "## How the exact factor is made fast",
            "",
            "The xy factor error R(theta)^T (l - t) - z with the 2x2 covariance is gtsam_unstable's",
            "`DeltaFactor` (`Pose2.transformTo(point) - measured`, analytic Jacobians in C++, shipped",
            "in the gtsam wheel); `tests/test_gtsam_estimators.py` checks its error against",
            f"`estimators.models.observe` numerically. Measured on the whole {_title(dataset)} graph",
            f"({factors.factors} factors, {factors.observations} observations) at dead reckoning:",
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
            f"is a different model: its optimum lies {factors.polar_rmse:.3f} m RMSE (poses) from the exact one.",
            "A numpy linearisation into a GaussianFactorGraph was not needed: DeltaFactor is exact",
            "and already fast.",
        ]
    )


# -- the scaling section ----------------------------------------------------------------------
def scaling_figure(times: dict[str, dict[int, float]]):
    """Milliseconds per predict + update against the state size n, log-log, with the fitted slopes."""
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
    return fig


def scaling_markdown(scaling: ScalingResult, figure: Path = FIGURE) -> str:
    """The scaling section; `figure` is the plot's path relative to the markdown file."""
    times, vp, acc = scaling.times, scaling.full_runs, scaling.accuracy
    big = max(scaling.naive_sizes)
    lines = [
        "## Cubature filters: cost against the map size, Victoria Park, accuracy",
        "",
        f"Machine: {machine_line([package('filterpy')])}; "
        f"command: `{SCALING_COMMAND}` (also appended by `vslam-bench perf`). Medians of repeats; seeds fixed.",
        "",
        "### Seconds per predict + update of one landmark",
        "",
        f"Synthetic map of N random landmarks (`synthetic_map`), n = 3 + 2N; the naive peer is "
        f"filterpy's `CubatureKalmanFilter` on the full state, up to N = {big}. ![scaling]({figure.as_posix()})",
        "",
        "ekf and ckf update a local area around the robot (`estimators.local_area`, Guivant & "
        "Nebot's compressed filter, exact), so re-observing a landmark near the robot costs the "
        "same whatever the map's size; what grows with n there is only the O(n) mean update, and "
        "a write-back of the area into the whole P (O(n^2) per landmark of the area) when the robot "
        "leaves it, which this one-landmark loop never triggers. srckf keeps its square-root "
        "factor S with the area's rows in its first d columns (`estimators.local_factor`, exact): "
        "an update rotates those d columns of every row, O(n d), linear in n. The dense rows are "
        "the same filters with `local_landmarks=None`: every update a downdate of the whole P or "
        "S, O(n^2).",
        "",
    ]
    rows = []
    for k in scaling.sizes:
        rows.append([str(k), str(3 + 2 * k)] + [
            f"{times[name][k] * 1e3:.2f}" if k in times[name] else "-" for name in (*TIMED, "naive")
        ])
    lines += _table(["N", "n"] + [f"{name} ms" for name in (*TIMED, "naive")], rows)
    top = scaling.sizes[-3:]
    lines += ["", "Fitted log-log slope of time against n:", ""]
    lines += _table(
        ["estimator", "all sizes", f"N >= {top[0]}"],
        [[name, f"{slope(times[name]):.2f}", f"{slope(times[name], top):.2f}" if name != "naive" else "-"]
         for name in (*TIMED, "naive")],
    )
    lines += ["", f"Speed ratio at N = {big} (n = {3 + 2 * big}): naive / ckf = "
              f"{times['naive'][big] / times['ckf'][big]:.0f}x, naive / srckf = "
              f"{times['naive'][big] / times['srckf'][big]:.0f}x.", ""]
    lines += [f"### Full {_title(scaling.full_run_dataset)} run ({scaling.full_run_steps} steps, "
              f"{scaling.full_run_observations} observations), one process", ""]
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


# -- results/perf.md --------------------------------------------------------------------------
def _median(runs: EstimatorRuns) -> float | None:
    """The median seconds of an estimator's successful runs (None if none succeeded)."""
    secs = [r.seconds for r in runs.runs if r.ok]
    return statistics.median(secs) if secs else None


def _status(runs, stream_hash: str) -> str:
    ok = [r for r in runs if r.ok]
    if not ok:
        return f"failed: {runs[0].error}"
    bad_hash = {r.stream_hash for r in ok} - {stream_hash}
    if bad_hash:
        return f"different stream hash {sorted(bad_hash)}"
    return "ok" if len(ok) == len(runs) else f"{len(runs) - len(ok)} runs failed: {runs[0].error or ''}"


def _status_row(name: str, runs, stream_hash: str) -> str:
    ok = [r for r in runs if r.ok]
    target = TARGETS.get(name, "")
    if not ok:
        return f"| {name} | - | - | {target} | - | {_status(runs, stream_hash)} |"
    secs = [r.seconds for r in ok]
    peak = max(r.peak_mib for r in ok)
    return (f"| {name} | {statistics.median(secs):.2f} | {', '.join(f'{s:.2f}' for s in secs)} | {target} "
            f"| {peak:.0f} (target <= {MEMORY_TARGET_MIB}) | {_status(runs, stream_hash)} |")


def _met(value: float, target: float) -> str:
    return "met" if value <= target else "missed"


def building_markdown(building: BuildingResult) -> str:
    """The Kalman filters' section: their building runs against the EKF's, issue 12's SRCKF
    targets."""
    data = building.data
    medians = {e.name: _median(e) for e in building.estimators}
    ekf = medians.get("ekf")
    rows = []
    for e in building.estimators:
        median, secs = medians[e.name], [f"{r.seconds:.2f}" for r in e.runs if r.ok]
        ratio = f"{median / ekf:.2f}" if median is not None and ekf else "-"
        rows.append([e.name, "-" if median is None else f"{median:.2f}", ", ".join(secs) or "-", ratio,
                     _status(e.runs, data.stream_hash)])
    lines = [
        "## Kalman filters on the building",
        "",
        f"The simulated building of Table 2, Monte Carlo seed 0 ({data.name}: {data.steps} steps, "
        f"{data.observations} observations, {data.landmarks} landmarks, stream hash {data.stream_hash}), "
        f"timed as above, but each process with one BLAS thread (OPENBLAS_NUM_THREADS=1: with its small "
        f"matrices a second thread only contends on a shared 2-core machine): median of {building.repeats} "
        "fresh-process runs each.",
        "",
        *_table(["estimator", "seconds (median)", "all runs (s)", "x ekf", "status"], rows),
        "",
    ]
    srckf = medians.get("srckf")
    if srckf is not None and ekf:
        ratio = srckf / ekf
        lines.append(f"- srckf / ekf = {ratio:.2f} (target <= {SRCKF_RATIO_TARGET:g}: {_met(ratio, SRCKF_RATIO_TARGET)})")
    gap = building.srckf_from_ckf
    lines += [
        f"- largest distance between the srckf's and the ckf's positions over the run: {gap:.1e} m "
        f"(target <= {SRCKF_FROM_CKF_TARGET_M:g} m: {_met(gap, SRCKF_FROM_CKF_TARGET_M)}; one run each, in "
        "the parent process)",
        "",
        "The srckf updates only the first d columns of its square-root factor, those the local area's "
        "rows live in, and only the area's rows at once: the others' means move at once, their factor "
        "settles when the area changes (`estimators.local_factor`, exact), where the whole factor cost "
        "it O(n^2) a frame.",
    ]
    return "\n".join(lines)


def markdown(result: PerfResult, command: str, figure: Path = FIGURE) -> str:
    """results/perf.md; `figure` is the scaling plot's path relative to it."""
    data = result.data
    lines = [
        f"# Performance: each estimator's full {_title(data.name)} run",
        "",
        f"Command: `{command}` (from the repository root).",
        "",
        "The main job's own time and memory (`vslam-bench table2` cold, warm and with `--recompute`) "
        "are in `perf_table2.md` (`vslam-bench perf-table2`).",
        "",
        f"- machine: {machine_line([usable_cpus()])}",
        f"- data: {data.name}, {data.steps} steps, {data.observations} observations, "
        f"{data.landmarks} landmarks, stream hash {data.stream_hash}",
        "",
        f"Seconds: median of {result.repeats} runs, each in a fresh process, from reset through every step to the",
        "final trajectory(), pose() and landmarks() (loading the data is not timed). Peak memory: the",
        "largest ru_maxrss of those processes (Python, numpy, gtsam and the data set included).",
        "",
        "| estimator | seconds (median) | all runs (s) | target | peak memory (MiB) | status |",
        "| --- | --- | --- | --- | --- | --- |",
        *(_status_row(e.name, e.runs, data.stream_hash) for e in result.estimators),
        "",
    ]
    if result.building is not None:
        lines += [building_markdown(result.building), ""]
    elif result.building_error is not None:  # its failure does not lose the table above
        lines += [f"(bench.experiments.perf.run_building failed: {result.building_error})", ""]
    lines += [factor_markdown(result.factors, data.name), ""]
    if result.scaling is not None:
        lines.append(scaling_markdown(result.scaling, figure))
    else:  # its failure does not lose the table above
        lines.append(f"(bench.experiments.perf_scaling.run_scaling failed: {result.scaling_error})")
    return "\n".join(lines) + "\n"


def write_perf(result: PerfResult, out: Path, command: str) -> list[Path]:
    """OUT (results/perf.md) and, beside it, figures/perf_scaling.png; the markdown first, so
    that a failing plot cannot lose the table."""
    written = [write_report(out, markdown(result, command))]
    if result.scaling is not None:
        written.append(save_figure(scaling_figure(result.scaling.times), out.parent / FIGURE))
    return written


def write_scaling(scaling: ScalingResult, out: Path) -> list[Path]:
    """The scaling section alone (results/perf_scaling.md) and its plot beside it."""
    written = [write_report(out, "# Cubature filter scaling\n\n" + scaling_markdown(scaling))]
    written.append(save_figure(scaling_figure(scaling.times), out.parent / FIGURE))
    return written
