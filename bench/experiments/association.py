"""Unknown data association measured (issue 14, results/association.md): every estimator fed
through each associator instead of the given ids, on the building's stream with its clutter at
several lights, with synthetic clutter added at light 1, and on Victoria Park (its ids as the
truth, its noise as they say it should have been stated: `bench.core.adjustment.restate`), beside
the same estimator on the given ids.

Per section, the given ids run on the data set without clutter (the building's stream as every
other command hands it over); the associators run on the detections the front-end's circle
score passes, clutter included, the truth used only for the score (`bench.core.association`). RMSE and landmark RMSE against the truth (Victoria Park:
the batch optimum on its ids). `run_association` returns an `AssociationResult`;
`bench.reports.association` writes it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

from bench.core.adjustment import Restatement, restate
from bench.core.association import GIVEN, fed_through, made_at_once, with_clutter
from bench.core.dataset import SCORE_META, Dataset
from bench.core.jobs import Built, run_all
from bench.core.run_cache import RunCache
from bench.core.runner import Benchmark, evaluate
from bench.data import load
from bench.frontend.scenario import Scenario
from estimators.robust import DEFAULT, Robust

LIGHTS = (0.0, 1.0, 2.0)
CLUTTER_SHARES = (0.1, 0.3, 0.5)  # synthetic clutter at light 1, as shares of the detections
ASSOCIATORS = ("nn", "jcbb")
ESTIMATORS = ("ekf", "ekf-fej", "ckf", "srckf", "isam2", "fixed-lag")  # batch re-solves at every frame
VICTORIA = "victoria-park"
TARGET_LIGHT = 1.0  # the targets: the building at light 1, JCBB, the EKF and iSAM2
TARGET_ESTIMATORS = ("ekf", "isam2")
TARGETS = {"precision": 0.995, "recall": 0.95, "duplicated share": 0.02, "RMSE ratio": 1.10, "median ms": 5.0}
PARK = "Victoria Park"  # its section; there the EKF's map through JCBB is to match the true ids one to one
PARK_TARGET = ("ekf", "one to one (Victoria Park)", 0.95)  # estimator, target, share of the map's landmarks
AT_LEAST = ("precision", "recall", PARK_TARGET[1])  # the targets that are lower bounds


@dataclass(frozen=True)
class AssociationRow:
    """One estimator through one associator ("given": the ids) on one section's data set:
    its association score (`Scoring.summary`, None for the given ids or a failed run), RMSE
    and landmark RMSE (m), and the RMSE of the same estimator on the given ids there."""

    section: str
    estimator: str
    associator: str
    error: str | None
    score: dict | None
    rmse: float | None
    landmark_rmse: float | None
    given_rmse: float | None

    @property
    def ratio(self) -> float | None:
        """RMSE over the given ids' RMSE."""
        if self.rmse is None or not self.given_rmse:
            return None
        return self.rmse / self.given_rmse


@dataclass(frozen=True)
class AssociationResult:
    """Every row, with the sections in order, the steps driven (None: the whole route), the
    stream hash of each section's data set fed to the associators, and how many runs were
    computed now or read from the run cache (and the entries that could not be read); per
    section of the building, what the front-end's circle score set aside before the stage
    (`Dataset.meta[SCORE_META]`), and whether its landmarks were made at once; per section
    restated (Victoria Park), what was changed."""

    rows: tuple[AssociationRow, ...]
    sections: tuple[str, ...]
    steps: int | None
    hashes: dict[str, str]
    computed: int = 0
    cached: int = 0
    cache_notes: tuple[str, ...] = ()
    set_aside: dict[str, dict] = field(default_factory=dict)
    at_once: dict[str, bool] = field(default_factory=dict)  # per section: landmarks made at once (`Associated.bind`)
    restated: dict[str, Restatement] = field(default_factory=dict)  # per section: what `restate` changed (the park's)

    def targets(self) -> list[tuple[str, str, float | None, bool | None]]:
        """The issue's targets through JCBB, on the building at light 1 and (PARK_TARGET) on
        Victoria Park: (estimator, target, value, met) per target and estimator present (value
        None: not measured)."""
        found = []
        section = building_title(TARGET_LIGHT)
        for row in self.rows:
            if row.associator != "jcbb":
                continue
            s = row.score or {}
            if row.section == PARK and row.estimator == PARK_TARGET[0]:
                found.append((row.estimator, PARK_TARGET[1], s.get("one_to_one")))
            if row.section != section or row.estimator not in TARGET_ESTIMATORS:
                continue
            true_ones = (s.get("landmarks") or 0) - (s.get("from_clutter") or 0)  # landmarks standing for a true one
            values = {"precision": s.get("precision"), "recall": s.get("recall"),
                      "duplicated share": s["duplicated"] / true_ones if true_ones else None,
                      "RMSE ratio": row.ratio, "median ms": s.get("median_ms")}
            found += [(row.estimator, name, value) for name, value in values.items()]
        return [(estimator, name, value, None if value is None else (
            value >= target(name) if name in AT_LEAST else value <= target(name))) for estimator, name, value in found]

    @property
    def failures(self) -> list[tuple[str, str]]:
        return [(f"{r.estimator}+{r.associator} on {r.section}", r.error) for r in self.rows if r.error]


def target(name: str) -> float:
    """The value a target of `AssociationResult.targets` is held to."""
    return PARK_TARGET[2] if name == PARK_TARGET[1] else TARGETS[name]


def building_title(light: float, share: float = 0.0) -> str:
    return f"the building, light {light:g}" + (f", +{share:.0%} synthetic clutter" if share else "")


def _rows(section: str, benchmark: Benchmark, names: Sequence[str], associators: Sequence[str],
          given: dict[str, float | None]) -> list[AssociationRow]:
    by_name = {r.name: r for r in benchmark.results}
    out = []
    for associator in associators:
        for name in names:
            r = by_name[name if associator == GIVEN else f"{name}+{associator}"]
            m = evaluate(r, benchmark.reference) if r.ok and benchmark.reference is not None else None
            error = r.error or (None if m is not None else benchmark.reference_note)
            out.append(AssociationRow(section, name, associator, error, r.association,
                                      None if m is None else m.rmse, None if m is None else m.landmark_rmse,
                                      given.get(name)))
    return out


def run_association(names: Sequence[str] = ESTIMATORS, associators: Sequence[str] = ASSOCIATORS,
                    lights: Sequence[float] = LIGHTS, shares: Sequence[float] = CLUTTER_SHARES,
                    victoria: bool = True, base: Scenario | None = None, workers: int | None = None,
                    timeout: float | None = None, robust: Robust = DEFAULT, cache: RunCache | None = None
                    ) -> AssociationResult:
    """Every estimator of `names` on the given ids and through each of `associators`, on the
    building at each of `lights`, at light 1 with each share of synthetic clutter, and on
    Victoria Park (if `victoria`); `base` the scenario whose route and caches are used (its
    light replaced); runs made earlier by the same code on the same data set come from `cache`
    (`bench.core.run_cache`; None: none)."""
    base = base or Scenario()
    plain: list[tuple[str, Dataset]] = []  # (section, the data set the given ids run on)
    # (section, the given ids' section beside it, the data set the associators run on)
    cluttered: list[tuple[str, str, Dataset]] = []
    set_aside: dict[str, dict] = {}
    for light in lights:
        scenario = replace(base, light=light)
        title = building_title(light)
        plain.append((title, scenario.dataset(0)))
        everything = scenario.dataset(0, clutter=True)
        cluttered.append((title, title, everything))
        set_aside[title] = everything.meta[SCORE_META]
        if light == TARGET_LIGHT:
            for share in shares:
                cluttered.append((building_title(light, share), title, with_clutter(everything, share)))
                set_aside[building_title(light, share)] = everything.meta[SCORE_META]
    restatements: dict[str, Restatement] = {}
    if victoria:
        park, restatements[PARK] = restate(load(VICTORIA))
        plain.append((PARK, park))
        cluttered.append((PARK, PARK, park))
    specs = [spec for associator in associators for spec in fed_through(names, associator, robust)]
    plain_runs = run_all([Built(d) for _, d in plain], list(names), cache=cache, workers=workers, timeout=timeout,
                         label="association", names=[s for s, _ in plain], robust=robust)
    fed_runs = run_all([Built(d) for *_, d in cluttered], specs, cache=cache, workers=workers, timeout=timeout,
                       label="association", names=[s for s, *_ in cluttered], robust=robust)
    given, fed = plain_runs.benchmarks, fed_runs.benchmarks
    given_rmse: dict[str, dict[str, float | None]] = {}
    rows: list[AssociationRow] = []
    for (section, _), benchmark in zip(plain, given):
        section_rows = _rows(section, benchmark, names, [GIVEN], {})
        given_rmse[section] = {r.estimator: r.rmse for r in section_rows}
        rows += section_rows
    for (section, plain_section, _), benchmark in zip(cluttered, fed):
        rows += _rows(section, benchmark, names, associators, given_rmse[plain_section])
    sections = tuple(dict.fromkeys([s for s, _ in plain] + [s for s, *_ in cluttered]))
    ordered = sorted(rows, key=lambda r: (sections.index(r.section), r.associator != GIVEN,
                                          list(associators).index(r.associator) if r.associator in associators else -1))
    hashes = {section: benchmark.stream_hash for (section, *_), benchmark in zip(cluttered, fed)}
    return AssociationResult(tuple(ordered), sections, base.max_steps, hashes,
                             plain_runs.computed + fed_runs.computed, plain_runs.cached + fed_runs.cached,
                             fed_runs.cache_notes, set_aside,  # the cache's list: the first call's notes are in it
                             {section: made_at_once(d) for section, _, d in cluttered}, restatements)
