"""A factor-graph study (issue 13, item 5): what a smoother's settings buy, as RMSE against seconds
per run, on the building (Monte Carlo seeds, against ground truth) and on Victoria Park (against
its batch optimum, as Table 2 measures it): iSAM2's relinearisation threshold and skip, the batch
solver's Gauss-Newton, Levenberg-Marquardt and Dogleg, and the fixed-lag smoother
(`estimators.fixed_lag`) at lags of 1-30 s, each landmark seen again after it left the window
started afresh or from a prior; the EKF and the CKF as the filter end. The Pareto front of each
data set is the set of configurations that no other beats in both RMSE and seconds.

Every run goes through `bench.core.jobs.run_all` (one pool per data set, the run cache, a failed
run a row saying why), the seeds summarised as Table 2 does (`bench.experiments.table2.summarise`:
the mean and its bootstrap interval, `seed_statistics`). The fixed-lag smoother's lag is in
seconds and the messages carry no time, so each data set states its step's: the building's
frame period is exact (0.15 m at 0.93 m/s, `bench.sim.route`), Victoria Park's an assumption
(`VICTORIA_STEP_SECONDS`: gtsam's file keeps no times).

`run_factor_graphs` returns a `FactorGraphsResult`; `bench.reports.factor_graphs` writes
results/factor_graphs.md and its figure (`vslam-bench factor-graphs`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from bench.core.jobs import run_all
from bench.core.metrics import Evaluation
from bench.core.run_cache import RunCache
from bench.core.runner import Benchmark
from bench.data import SpecSource
from bench.experiments.table2 import REAL, VICTORIA, Row, simulated_title, summarise
from bench.frontend.scenario import Scenario
from bench.sim.route import SPEED, STEP
from estimators.configuration import canonical
from estimators.robust import DEFAULT, Robust

DEFAULT_SEEDS = 3  # 21 configurations x 3 seeds + Victoria Park: within 15 minutes on 2 cores, shared (6-9 measured)
FILTERS = ("ekf", "ckf")
THRESHOLDS = (0.01, 0.05, 0.1, 0.5)  # iSAM2's relinearize_threshold
SKIPS = (1, 10)  # iSAM2's relinearize_skip
OPTIMIZERS = ("gauss-newton", "levenberg-marquardt", "dogleg")  # the batch solver's
SHORT_OPTIMIZERS = {"gauss-newton": "GN", "levenberg-marquardt": "LM", "dogleg": "DL"}
LAGS = (1.0, 3.0, 10.0, 30.0)  # the fixed-lag smoother's, in seconds
REOBSERVED = ("new", "prior")  # the fixed-lag smoother's landmark seen again after it left
BUILDING_STEP_SECONDS = STEP / SPEED  # one camera frame of the simulated building (exact)
# Victoria Park's step: gtsam's file has no times, so this is an assumption (its 6968 steps are
# then 23 minutes for its 4.0 km of odometry, 2.9 m/s on average, the pace of a utility car in a
# park): the lags below are that many steps of it (1 s: 5 steps, 30 s: 150).
VICTORIA_STEP_SECONDS = 0.2
BUILDING = "building"


@dataclass(frozen=True)
class Configuration:
    """One estimator configuration of the study: the registry name it runs under, its family
    (filter, isam2, batch, fixed-lag), its label in the tables and a shorter one beside its
    point in the figure (whose legend names the family)."""

    name: str
    family: str
    label: str
    short: str


def spelled(base: str, **settings: object) -> str:
    """The registry name of `base` configured with `settings` (keys sorted, numbers as %g)."""
    return canonical(base, {k: format(v, "g") if isinstance(v, float) else str(v) for k, v in settings.items()})


def configurations(step_seconds: float = BUILDING_STEP_SECONDS, lags: Sequence[float] = LAGS
                   ) -> tuple[Configuration, ...]:
    """Every configuration of the study on a data set whose step takes `step_seconds`."""
    out = [Configuration(name, "filter", name, name) for name in FILTERS]
    out += [Configuration(spelled("isam2", relinearize_threshold=t, relinearize_skip=s), "isam2",
                          f"isam2 {t:g}/{s}", f"{t:g}/{s}") for t in THRESHOLDS for s in SKIPS]
    out += [Configuration(spelled("batch", optimizer=o), "batch", f"batch {o}", SHORT_OPTIMIZERS[o])
            for o in OPTIMIZERS]
    step = {} if step_seconds == BUILDING_STEP_SECONDS else {"step_seconds": step_seconds}  # the building's: the default
    out += [Configuration(spelled("fixed-lag", lag=float(lag), reobserved=r, **step), "fixed-lag",
                          f"fixed-lag {lag:g} s" + (", prior" if r == "prior" else ""), f"{lag:g} s")
            for r in REOBSERVED for lag in lags]
    return tuple(out)


def pareto_front(points: Sequence[tuple[str, float | None, float | None]]) -> tuple[str, ...]:
    """The names of the (name, rmse, seconds) points that no other point beats: none has an RMSE
    and seconds both at most its own and one of them smaller. Points missing either number (a
    failed row) take no part. In order of seconds (then RMSE); equal points are all kept."""
    known = [(name, rmse, seconds) for name, rmse, seconds in points if rmse is not None and seconds is not None]

    def beaten(rmse: float, seconds: float) -> bool:
        return any(r <= rmse and s <= seconds and (r < rmse or s < seconds) for _, r, s in known)

    front = [(seconds, rmse, name) for name, rmse, seconds in known if not beaten(rmse, seconds)]
    return tuple(name for _, _, name in sorted(front))


@dataclass(frozen=True)
class Point:
    """One configuration on one data set: its row over the seeds (Table 2's summary: the RMSE's
    mean and bootstrap interval, seconds, NEES, failures), the RMSE of its online answers (pose()
    as the runs went, where the runner recorded it against truth; a filter's equals its RMSE) and
    the smallest and largest seconds of its runs (how much the machine's load moved them)."""

    configuration: Configuration
    row: Row
    online_rmse: float | None
    seconds_range: tuple[float, float] | None

    @property
    def name(self) -> str:
        return self.configuration.name


@dataclass(frozen=True)
class Panel:
    """One data set: every configuration's point, the reference the RMSE is measured against, the
    stream hashes and the step period its lags were set by, and its Pareto front (names, by
    seconds)."""

    dataset: str
    title: str
    reference: str
    seeds: tuple[int, ...]
    stream_hashes: tuple[str, ...]
    step_seconds: float
    points: tuple[Point, ...]
    front: tuple[str, ...]

    def point(self, name: str) -> Point:
        return next(p for p in self.points if p.name == name)


@dataclass(frozen=True)
class FactorGraphsResult:
    """The study: one panel per data set, the outlier policy, how many runs were computed now or
    read from the run cache, and the wall time the whole study took here."""

    panels: tuple[Panel, ...]
    robust: str
    computed: int
    cached: int
    cache_notes: tuple[str, ...]
    wall_seconds: float
    evaluation: Evaluation = Evaluation()  # the alignment and RPE distances every row is measured under

    @property
    def failures(self) -> list[tuple[str, str]]:
        """(configuration on data set, reasons) of every point that failed."""
        return [(f"{p.name} ({panel.dataset})", "; ".join(p.row.failures))
                for panel in self.panels for p in panel.points if not p.row.ok]


def online_rmse(name: str, benchmarks: Sequence[Benchmark]) -> float | None:
    """The mean over the benchmarks of `name`'s RMSE of the pose() recorded online (at the steps
    the runner asked it) against ground truth, as made (never aligned); None where nothing was
    recorded against truth."""
    values = []
    for bench in benchmarks:
        result = next((r for r in bench.results if r.name == name and r.ok), None)
        if result is None or result.pose_means is None or bench.reference is None or not bench.reference.is_truth:
            continue
        truth = bench.reference.trajectory[result.recorded_steps]
        values.append(float(np.sqrt(np.mean(np.sum((result.pose_means[:, :2] - truth[:, :2]) ** 2, axis=1)))))
    return float(np.mean(values)) if values else None


def seconds_range(name: str, benchmarks: Sequence[Benchmark]) -> tuple[float, float] | None:
    """The smallest and largest seconds of `name`'s successful runs (None without one)."""
    seconds = [r.seconds for bench in benchmarks for r in bench.results if r.name == name and r.ok]
    return (min(seconds), max(seconds)) if seconds else None


def panel(dataset: str, title: str, seeds: Sequence[int], configs: Sequence[Configuration],
          benchmarks: Sequence[Benchmark], step_seconds: float, evaluation: Evaluation = Evaluation()) -> Panel:
    """The points of `configs` over `benchmarks` (one per seed), measured under `evaluation`, and
    their Pareto front."""
    pairs = list(zip(seeds, benchmarks))
    points = tuple(Point(c, summarise(c.name, pairs, evaluation), online_rmse(c.name, benchmarks),
                         seconds_range(c.name, benchmarks)) for c in configs)
    front = pareto_front([(p.name, p.row.rmse_mean, p.row.seconds) for p in points])
    return Panel(dataset, title, benchmarks[0].reference_text, tuple(seeds), tuple(b.stream_hash for b in benchmarks),
                 step_seconds, points, front)


def run_factor_graphs(seeds: int = DEFAULT_SEEDS, scenario: Scenario | None = None, victoria: bool = True,
                      workers: int | None = None, cache: RunCache | None = None, timeout: float | None = None,
                      robust: Robust = DEFAULT, building: Sequence[Configuration] | None = None,
                      victoria_park: Sequence[Configuration] | None = None,
                      evaluation: Evaluation = Evaluation()) -> FactorGraphsResult:
    """Every configuration on `seeds` seeds of the building and (unless `victoria` is False) on
    Victoria Park, under the outlier policy `robust`, measured under `evaluation`; `building` and `victoria_park`: the
    configurations of each (default `configurations` at each one's step period). Victoria Park's
    runs first, in a pool of their own: its configurations differ (the fixed-lag smoother's step),
    and its runs are the long ones."""
    started = time.perf_counter()
    scenario = scenario or Scenario()
    building = configurations(BUILDING_STEP_SECONDS) if building is None else tuple(building)
    victoria_park = configurations(VICTORIA_STEP_SECONDS) if victoria_park is None else tuple(victoria_park)
    panels, computed, cached, notes = [], 0, 0, []
    if victoria:
        outcome = run_all([SpecSource(VICTORIA)], [c.name for c in victoria_park], cache=cache, workers=workers,
                          timeout=timeout, label="factor-graphs", names=[VICTORIA], robust=robust)
        panels.append(panel(VICTORIA, REAL[VICTORIA], [0], victoria_park,
                            outcome.benchmarks, VICTORIA_STEP_SECONDS, evaluation))
        computed, cached, notes = computed + outcome.computed, cached + outcome.cached, notes + list(outcome.cache_notes)
    stream = scenario.stream()
    seed_list = list(range(seeds))
    outcome = run_all(scenario.sources(stream, seed_list), [c.name for c in building], cache=cache, workers=workers,
                      timeout=timeout, label="factor-graphs", names=[f"seed {s}" for s in seed_list], robust=robust)
    panels.insert(0, panel(BUILDING, simulated_title(scenario, seeds), seed_list, building, outcome.benchmarks,
                           BUILDING_STEP_SECONDS, evaluation))
    computed, cached, notes = computed + outcome.computed, cached + outcome.cached, notes + list(outcome.cache_notes)
    return FactorGraphsResult(tuple(panels), str(robust), computed, cached, tuple(notes),
                              time.perf_counter() - started, evaluation)

