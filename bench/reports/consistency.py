"""results/consistency.md and its two NEES-over-time figures from a `ConsistencyResult`.
Presentation only: the numbers come from `bench.experiments.consistency`."""

from __future__ import annotations

from pathlib import Path

from bench.core.machine import machine_line
from bench.experiments.consistency import REDRAW_SEED, ConsistencyResult
from bench.experiments.table2 import Row
from bench.reports.files import write_report
from bench.reports.table2 import footnote, nees_figure, runs_text, section_md

FIGURES = {"built": "consistency_nees_built.png", "redrawn": "consistency_nees_redrawn.png"}


def _number(value: float | None, fmt: str) -> str:
    return "n/a" if value is None else format(value, fmt)


def side_by_side(result: ConsistencyResult) -> list[str]:
    """Each estimator's NEES and NIS on the two streams, next to each other."""
    again = {r.name: r for r in result.redrawn.rows}
    lines = ["| estimator | NEES, as built | NEES, redrawn | 95% bounds | steps inside, as built | steps inside, "
             "redrawn | NIS per dof, as built | NIS per dof, redrawn | RMSE m, as built | RMSE m, redrawn |",
             "|---|---|---|---|---|---|---|---|---|---|"]

    def inside(row: Row) -> str:
        return _number(None if row.nees_steps_inside is None else 100 * row.nees_steps_inside, ".0f") + " %"

    for built in result.built.rows:
        other = again[built.name]
        bounds = "n/a" if built.nees_bounds is None else f"[{built.nees_bounds[0]:.2f}, {built.nees_bounds[1]:.2f}]"
        lines.append(f"| {built.name} | {_number(built.nees, '.2f')} | {_number(other.nees, '.2f')} | {bounds} | "
                     f"{inside(built)} | {inside(other)} | {_number(built.nis, '.3f')} | {_number(other.nis, '.3f')} | "
                     f"{_number(built.rmse_mean, '.3f')} | {_number(other.rmse_mean, '.3f')} |")
    return lines + [""]


def markdown(result: ConsistencyResult, command: str) -> str:
    lines = ["# Consistency: the stream as built against its observations redrawn from their stated covariances",
             "", f"Command: `{command}`  ", f"Machine: {machine_line()}", "",
             "Every estimator runs the building's Monte Carlo seeds twice: on the observation stream as the "
             "front-end built it, and on the same observations redrawn, each error replaced by an independent draw "
             f"of N(0, its stated covariance) about the true landmark (seed s draws with default_rng({REDRAW_SEED} "
             "+ s); the same landmarks at the same steps, the same odometry). The redrawn stream is the model every "
             "estimator assumes, so an estimator consistent there and not on the built stream is let down by its "
             "input; one inconsistent on both, by its own approximations.", "",
             f"Outlier policy: `{result.robust}`. " + runs_text(result.computed, result.cached, result.cache_notes), "",
             "## Side by side", ""]
    lines += side_by_side(result)
    lines += ["## The stream as built", "", f"![NEES over time](figures/{FIGURES['built']})", ""]
    lines += section_md(result.built)
    lines += ["## Its observations redrawn from their stated covariances", "",
              f"![NEES over time](figures/{FIGURES['redrawn']})", ""]
    lines += section_md(result.redrawn)
    return "\n".join(lines + [footnote("the figures above"), ""])


def write_consistency(result: ConsistencyResult, out: Path, command: str) -> list[Path]:
    """OUT/consistency.md and its figures in OUT/figures."""
    written = [write_report(out / "consistency.md", markdown(result, command))]
    for key, curves in (("built", result.built_curves), ("redrawn", result.redrawn_curves)):
        if curves:
            what = "as built" if key == "built" else "redrawn from its stated covariances"
            written.append(nees_figure(curves, out / "figures" / FIGURES[key], f"NEES over time, the stream {what}"))
    return written
