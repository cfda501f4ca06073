"""results/association.md from an `AssociationResult`: per section, every estimator on the given
ids and through each associator, and the issue's targets against what was measured.
Presentation only: the numbers come from `bench.experiments.association`."""

from __future__ import annotations

from pathlib import Path

from bench.core.association import CONFIRM
from bench.core.machine import machine_line
from bench.experiments.association import AT_LEAST, GIVEN, TARGET_LIGHT, AssociationResult, building_title, target
from bench.reports.files import write_report
from bench.reports.run import ASSOCIATION_COLUMNS, _cell, restated_line, set_aside_line
from bench.reports.table2 import runs_text

NAME = "association.md"


def _section(result: AssociationResult, section: str) -> list[str]:
    head = ["estimator", "associator", *(h for _, h, _ in ASSOCIATION_COLUMNS), "RMSE m", "RMSE / given ids",
            "landmark RMSE m"]
    aside = result.set_aside.get(section)
    scored = [] if aside is None or aside["min_score"] is None else [set_aside_line(aside), ""]
    rule = [] if section not in result.at_once else [
        f"new landmarks made at once, map once seen {CONFIRM} times (`Associated.bind`)" if result.at_once[section] else
        f"new landmarks by the tentative rule, made at their sighting {CONFIRM}: no circle score set all of this data "
        "set's clutter aside", ""]
    restated = [] if section not in result.restated else [restated_line(result.restated[section]), ""]
    lines = [f"## {section}", "", f"data set fed to the associators: `{result.hashes.get(section, 'n/a')}`", "",
             *restated, *scored, *rule,
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in result.rows:
        if r.section != section:
            continue
        if r.error:
            lines.append(f"| {r.estimator} | {r.associator} | FAILED: {_cell(r.error, '')} |" + " |" * (len(head) - 3))
            continue
        score = r.score or {}
        cells = [_cell(score.get(k), f) if r.associator != GIVEN else "" for k, _, f in ASSOCIATION_COLUMNS]
        ratio = "" if r.associator == GIVEN else _cell(r.ratio, ".2f")
        lines.append("| " + " | ".join([r.estimator, r.associator, *cells, _cell(r.rmse, ".4f"), ratio,
                                        _cell(r.landmark_rmse, ".4f")]) + " |")
    return lines + [""]


def _targets(result: AssociationResult) -> list[str]:
    found = result.targets()
    lines = [f"## Targets (JCBB: {building_title(TARGET_LIGHT)}, and Victoria Park)", ""]
    if not found:
        return lines + ["not measured (run with the EKF or iSAM2, JCBB and light 1, or the EKF on Victoria Park)", ""]
    lines += ["| estimator | target | wanted | measured | met |", "|---|---|---|---|---|"]
    for estimator, name, value, met in found:
        wanted = (">= " if name in AT_LEAST else "<= ") + format(target(name), "g")
        lines.append(f"| {estimator} | {name} | {wanted} | {_cell(value, '.4g')} | "
                     f"{'n/a' if met is None else ('yes' if met else 'no')} |")
    return lines + [""]


def markdown(result: AssociationResult, command: str) -> str:
    steps = "the whole route" if result.steps is None else f"the route's first {result.steps} steps"
    lines = ["# Unknown data association", "",
             "Every estimator fed through each associator instead of the given ids (issue 14), section by section "
             f"below: the building's stream with its clutter ({steps}; odometry of Monte Carlo seed 0; the "
             "sightings the front-end's circle score passes, results/calibration.md), with "
             "synthetic clutter added at light 1, and Victoria Park, its ids the truth, where the command ran them. "
             "The given ids' rows run on the data set without clutter; RMSE against the truth (Victoria Park: the "
             "batch optimum on its ids, the data set restated as its section says). Score columns as "
             "`vslam-bench run --association` shows them (README, \"Data association\"); the duplicated share is of "
             "the landmarks standing for a true one.", "",
             f"- machine: {machine_line()}", f"- command: `{command}`", "",
             runs_text(result.computed, result.cached, result.cache_notes), "", *_targets(result)]
    for section in result.sections:
        lines += _section(result, section)
    return "\n".join(lines)


def write_association(result: AssociationResult, out: Path, command: str) -> list[Path]:
    return [write_report(out / NAME, markdown(result, command))]
