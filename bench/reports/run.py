"""A benchmark's results as files a user keeps: a markdown table, CSV, metrics.json and TUM
trajectories. Presentation only: the numbers come from `bench.core.runner.evaluate`.

metrics.json is `{name: {"rmse", "max_error_x", "max_error_y", "landmark_rmse", "nees",
"online_nees", "nis", "seconds", "robust"}}` in metres and seconds, null where a number does not
exist (a failed run, no reference, no common landmark, no covariance, no truth), "robust" the
outlier policy the row ran under (`bench.core.metrics.Metrics` says what each NEES is). The markdown table is headed by the data set, the stream hash, the reference,
the machine and the exact command, since rows are comparable only on the same stream.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from bench.core.errors import ConfigError
from bench.core.machine import machine_line
from bench.core.metrics import Metrics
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


def evaluated(benchmark: Benchmark) -> list[tuple[RunResult, Metrics]]:
    return [(r, evaluate(r, benchmark.reference)) for r in benchmark.results]


def metrics_json(benchmark: Benchmark) -> dict[str, dict[str, float | str | None]]:
    return {r.name: {**{f: getattr(m, f) for f in JSON_FIELDS}, "robust": r.robust} for r, m in evaluated(benchmark)}


def _values(benchmark: Benchmark, result: RunResult, metrics: Metrics) -> list:
    """One row's cells, in the order of COLUMNS."""
    return [status(result, benchmark) if c.csv_name == "status" else c.value(result, metrics) for c in COLUMNS]


def _cell(value, fmt: str) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, str):
        return " ".join(value.split()).replace("|", "\\|")
    return format(value, fmt)


def markdown(benchmark: Benchmark, command: str) -> str:
    rows = evaluated(benchmark)
    lines = [
        f"# {benchmark.dataset}",
        "",
        f"- stream hash: `{benchmark.stream_hash}` ({benchmark.n_steps} steps)",
        f"- reference: {benchmark.reference_text}",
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
        "| " + " | ".join(c.heading for c in COLUMNS) + " |",
        "|" + "|".join("---" for _ in COLUMNS) + "|",
    ]
    lines += ["| " + " | ".join(_cell(v, c.fmt) for c, v in zip(COLUMNS, _values(benchmark, r, m))) + " |"
              for r, m in rows]
    return "\n".join(lines) + "\n"


def csv_text(benchmark: Benchmark) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow([c.csv_name for c in COLUMNS] + ["stream_hash", "reference"])
    for r, m in evaluated(benchmark):
        values = _values(benchmark, r, m)
        writer.writerow(["" if v is None else v for v in values] + [benchmark.stream_hash, benchmark.reference_text])
    return out.getvalue()


def write_outputs(benchmark: Benchmark, out_dir: str | Path, command: str) -> list[Path]:
    """DIR/<name>.tum for each successful run, DIR/reference.tum, DIR/metrics.json,
    DIR/table.md and DIR/table.csv; returns the paths written."""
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
        "metrics.json": json.dumps(metrics_json(benchmark), indent=2) + "\n",
        "table.md": markdown(benchmark, command),
        "table.csv": csv_text(benchmark),
    }
    for name, text in texts.items():
        written.append(out / name)
        written[-1].write_text(text)
    return written
