"""A benchmark's results as files a user keeps: a markdown table, CSV, metrics.json and TUM
trajectories. Presentation only: the numbers come from `bench.core.runner.evaluate`.

metrics.json is `{name: {"rmse", "max_error_x", "max_error_y", "landmark_rmse", "nees",
"online_nees", "nis", "seconds", "robust", "alignment", "rpe"}}` in metres and seconds, null where
a number does not exist (a failed run, no reference, no common landmark, no covariance, no truth),
"robust" the outlier policy the row ran under (`bench.core.metrics.Metrics` says what each NEES
is), "alignment" the one the absolute errors were taken after, "rpe" a list of `{"distance",
"translation", "rotation", "pairs"}` (m, m, deg; one per --rpe distance, empty without). The
markdown table is headed by the data set, the stream hash, the reference, the alignment, the
machine and the exact command, since rows are comparable only on the same stream; with --rpe it
has a translation and a rotation column per distance.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

from bench.core.errors import ConfigError
from bench.core.machine import machine_line
from bench.core.metrics import Evaluation, Metrics
from bench.core.runner import Benchmark, RunResult, evaluate
from bench.data.tum import write_tum

JSON_FIELDS = ("rmse", "max_error_x", "max_error_y", "landmark_rmse", "nees", "online_nees", "nis", "seconds")
REFERENCE_FILE = "reference.tum"


@dataclass(frozen=True)
class Column:
    """A table column: its markdown and CSV headings and how a row fills it."""

    heading: str
    csv_name: str
    value: Callable[[RunResult, Metrics], float | str | None]
    fmt: str = ".3f"


def status(result: RunResult, benchmark: Benchmark) -> str:
    """A row's status: ok, its failure, or that its run is fine but has nothing to be measured
    against (the reference failed)."""
    if not result.ok:
        return f"failed: {result.error}"
    return "ok" if benchmark.reference is not None else f"no metrics: {benchmark.reference_error}"


COLUMNS = (
    Column("name", "name", lambda r, m: r.name, ""),
    Column("status", "status", lambda r, m: None, ""),  # filled by `status`, which needs the benchmark
    Column("outlier policy", "robust", lambda r, m: r.robust, ""),
    Column("RMSE m", "rmse", lambda r, m: m.rmse),
    Column("max \\|e_x\\| m", "max_error_x", lambda r, m: m.max_error_x),
    Column("max \\|e_y\\| m", "max_error_y", lambda r, m: m.max_error_y),
    Column("landmark RMSE m", "landmark_rmse", lambda r, m: m.landmark_rmse),
    Column("NEES", "nees", lambda r, m: m.nees, ".2f"),
    Column("online NEES", "online_nees", lambda r, m: m.online_nees, ".2f"),
    Column("NIS per dof", "nis", lambda r, m: m.nis, ".2f"),
    Column("seconds", "seconds", lambda r, m: m.seconds, ".3g"),
    Column("s/step", "seconds_per_step", lambda r, m: m.seconds_per_step, ".2e"),
)


ALIGNMENT_TEXT = {
    "none": "none (each estimate as made)",
    "first": "first (each estimate moved rigidly so that its first pose is the reference's)",
    "se2": "se2 (each estimate moved by its least-squares rigid fit to the reference in the plane, 2-D Umeyama "
           "without scale)",
}


def alignment_line(how: str) -> str:
    """What a table's absolute errors were taken after (`bench.core.alignment`)."""
    return (f"alignment of the absolute errors (RMSE, max |e_x|, |e_y|, landmark RMSE): {ALIGNMENT_TEXT[how]}; "
            "the NEES is of the estimate as made")


def rpe_line(distances: Sequence[float]) -> str:
    """What a table's RPE columns mean."""
    return (f"RPE over {', '.join(f'{d:g}' for d in distances)} m: the RMS translation (m) and rotation (deg) error "
            "of the motion between poses that far apart along the reference, consecutive pairs "
            "(`bench.core.relative_error`, evo_rpe's with --pairs_from_reference); no alignment changes it")


def rpe_columns(distances: Sequence[float]) -> tuple[Column, ...]:
    """Per RPE distance, its translation and rotation columns (the k-th of Metrics.rpe)."""
    return tuple(column for k, d in enumerate(distances) for column in (
        Column(f"RPE {d:g} m: trans. m", f"rpe_{d:g}m_translation", lambda r, m, k=k: m.rpe[k].translation),
        Column(f"RPE {d:g} m: rot. deg", f"rpe_{d:g}m_rotation_deg", lambda r, m, k=k: m.rpe[k].rotation, ".3f")))


def columns(evaluation: Evaluation) -> tuple[Column, ...]:
    """COLUMNS, with the RPE columns after the landmark RMSE when `evaluation` asks for any."""
    at = next(k for k, c in enumerate(COLUMNS) if c.csv_name == "landmark_rmse") + 1
    return (*COLUMNS[:at], *rpe_columns(evaluation.rpe_distances), *COLUMNS[at:])


def evaluated(benchmark: Benchmark, evaluation: Evaluation = Evaluation()) -> list[tuple[RunResult, Metrics]]:
    return [(r, evaluate(r, benchmark.reference, evaluation)) for r in benchmark.results]


def metrics_json(benchmark: Benchmark, evaluation: Evaluation = Evaluation()) -> dict[str, dict]:
    return {r.name: {**{f: getattr(m, f) for f in JSON_FIELDS}, "robust": r.robust, "alignment": m.alignment,
                     "rpe": [asdict(e) for e in m.rpe],
                     **({"association": r.association} if r.association is not None else {})}
            for r, m in evaluated(benchmark, evaluation)}


ASSOCIATION_COLUMNS = (("precision", "precision", ".4f"), ("recall", "recall", ".4f"), ("paired", "pairs", "d"),
                       ("landmarks", "landmarks made", "d"), ("from_clutter", "from clutter", "d"),
                       ("duplicated", "duplicated", "d"), ("merged", "merged", "d"),
                       ("one_to_one", "one to one", ".3f"),
                       ("median_ms", "ms per frame (median)", ".3g"), ("p99_ms", "ms per frame (99 %)", ".3g"),
                       ("exhausted", "frames out of budget", "d"))


def set_aside_line(aside: dict) -> str:
    """What the front-end's circle score set aside before the association stage (a data set's
    SCORE_META, its min_score not None), in words."""
    reach = aside.get("unrefined_range")
    rule = f">= {aside['min_score']:g}" + ("" if reach is None else f", the unrefined detections beyond {reach:g} m aside")
    return (f"the front-end's circle score ({rule}) set aside {aside['circles set aside']} of the circles' sightings "
            f"and {aside['clutter set aside']} of the clutter's before the association stage")


def restated_line(restatement) -> str:
    """What `bench.core.adjustment.restate` changed of a data set, in words."""
    same = "; ".join(f"{later} is {earlier} ({distance:.2f} m apart, squared Mahalanobis {d2:.1f})"
                     for later, earlier, distance, d2 in restatement.same) or "none"
    return (f"restated from its own adjustment on its ids: odometry covariance x {restatement.odometry_scale:.4g} "
            f"(its variance factor against the observations' stated covariance, {restatement.rounds} rounds; the "
            f"observations' own, left as stated: {restatement.observation_factor:.2g}); "
            f"ids naming one landmark twice (never seen in one frame, not told apart at the optimum): {same}")


def association_md(benchmark: Benchmark) -> list[str]:
    """The association scores of the runs fed through the association stage (none: no lines)."""
    return association_lines([(r.name, r.association) for r in benchmark.results if r.association is not None])


def association_lines(scored: Sequence[tuple[str, Mapping]], over: str = "") -> list[str]:
    """A table of (row name, `Scoring.summary`) pairs (none: no lines); `over` says what they
    are averaged over, if anything."""
    if not scored:
        return []
    lines = ["", "Association (each run fed through the association stage, scored against the ids the data set "
             "gives: precision and recall of its pairs, landmarks it made, of them from clutter, duplicated and "
             "merged; the associator's time per frame with detections, and the frames its search ran out of "
             f"budget{over}):", "", "| estimator | " + " | ".join(h for _, h, _ in ASSOCIATION_COLUMNS) + " |",
             "|---|" + "---|" * len(ASSOCIATION_COLUMNS)]
    lines += ["| " + " | ".join([name] + [_cell(score.get(k), f) for k, _, f in ASSOCIATION_COLUMNS]) + " |"
              for name, score in scored]
    return lines


def _values(benchmark: Benchmark, result: RunResult, metrics: Metrics, shown: Sequence[Column]) -> list:
    """One row's cells, in the order of `shown`."""
    return [status(result, benchmark) if c.csv_name == "status" else c.value(result, metrics) for c in shown]


def _cell(value, fmt: str) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, str):
        return " ".join(value.split()).replace("|", "\\|")
    if fmt == "d" and isinstance(value, float):  # a count averaged over seeds
        return format(int(value), "d") if value.is_integer() else format(value, ".1f")
    return format(value, fmt)


def markdown(benchmark: Benchmark, command: str, evaluation: Evaluation = Evaluation()) -> str:
    rows = evaluated(benchmark, evaluation)
    shown = columns(evaluation)
    lines = [
        f"# {benchmark.dataset}",
        "",
        f"- stream hash: `{benchmark.stream_hash}` ({benchmark.n_steps} steps)",
        f"- reference: {benchmark.reference_text}",
        f"- {alignment_line(evaluation.alignment)}",
    ]
    if evaluation.rpe_distances:
        pairs = next((m.rpe for _, m in rows if any(e.pairs for e in m.rpe)), ())
        counts = f" ({', '.join(f'{e.pairs} pairs over {e.distance:g} m' for e in pairs)})" if pairs else ""
        lines.append(f"- {rpe_line(evaluation.rpe_distances)}{counts}")
    lines += [
        f"- machine: {machine_line()}",
        f"- command: `{command}`",
    ]
    bounds = next((m.nees_bounds for _, m in rows if m.nees_bounds is not None), None)
    if bounds is not None:
        lines.append(
            f"- NEES: average pose NEES (3 dof) over the {benchmark.n_steps + 1} poses of the estimate (a "
            f"smoother's final marginals); a consistent estimator lies in [{bounds[0]:.3f}, {bounds[1]:.3f}] (95%); "
            "online NEES: of pose() as the run went (a filter's is its NEES; iSAM2 every "
            "`pose_covariance_every` steps); n/a: no covariance"
        )
    if any(m.nis is not None for _, m in rows):
        lines.append("- NIS per dof: the normalised innovation squared summed over the updates, divided by its "
                     "degrees of freedom (1 for a consistent filter; `bench.core.metrics.nis_bounds`)")
    lines += [
        "",
        "| " + " | ".join(c.heading for c in shown) + " |",
        "|" + "|".join("---" for _ in shown) + "|",
    ]
    lines += ["| " + " | ".join(_cell(v, c.fmt) for c, v in zip(shown, _values(benchmark, r, m, shown))) + " |"
              for r, m in rows]
    return "\n".join(lines + association_md(benchmark)) + "\n"


def csv_text(benchmark: Benchmark, evaluation: Evaluation = Evaluation()) -> str:
    shown = columns(evaluation)
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow([c.csv_name for c in shown] + ["stream_hash", "reference", "alignment"])
    for r, m in evaluated(benchmark, evaluation):
        values = _values(benchmark, r, m, shown)
        writer.writerow(["" if v is None else v for v in values]
                        + [benchmark.stream_hash, benchmark.reference_text, evaluation.alignment])
    return out.getvalue()


def write_outputs(benchmark: Benchmark, out_dir: str | Path, command: str,
                  evaluation: Evaluation = Evaluation()) -> list[Path]:
    """DIR/<name>.tum for each successful run, DIR/reference.tum, DIR/metrics.json,
    DIR/table.md and DIR/table.csv, measured under `evaluation`; returns the paths written."""
    clash = [r.name for r in benchmark.results if r.name == Path(REFERENCE_FILE).stem or Path(r.name).name != r.name]
    if clash:
        raise ConfigError(f"estimator name {clash[0]!r} cannot name a file in {out_dir}; give the plug-in another name")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for r in benchmark.results:
        if r.trajectory is not None:
            written.append(out / f"{r.name}.tum")
            write_tum(written[-1], r.trajectory)
    if benchmark.reference is not None:
        written.append(out / REFERENCE_FILE)
        write_tum(written[-1], benchmark.reference.trajectory)
    texts = {
        "metrics.json": json.dumps(metrics_json(benchmark, evaluation), indent=2) + "\n",
        "table.md": markdown(benchmark, command, evaluation),
        "table.csv": csv_text(benchmark, evaluation),
    }
    for name, text in texts.items():
        written.append(out / name)
        written[-1].write_text(text)
    return written
