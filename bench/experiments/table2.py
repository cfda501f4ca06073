"""The paper's Table 2 under identical conditions: every estimator on ONE observation stream of
the simulated building, over Monte Carlo seeds (run in parallel processes), then on each real
data set (Victoria Park, GTSAM's two g2o graphs) against its batch optimum, with the paper's own
numbers beside ours.

`run_table2` returns a `Table2Result`: the table (`Table2`, `Section`, `Row`) and the benchmarks
behind it; `bench.reports.table2` turns it into files, `bench.recordings.table2` into a recording.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

from bench.core.association import GIVEN, fed_through
from bench.core.jobs import EstimatorSpec, run_all, spec_name
from bench.data import SpecSource
from bench.core.metrics import Evaluation, Metrics, nees_bounds, nis_bounds, nis_per_dof, reported_nees
from bench.core.run_cache import RunCache
from bench.core.runner import Benchmark, RunResult, evaluate
from bench.experiments.seed_statistics import Paired, holm, mean_interval, paired
from bench.frontend.scenario import Scenario
from estimators.robust import DEFAULT, Robust

# Table 2 of the paper (m). The CKF and SRCKF values come from another paper (Li et al. 2017,
# an underwater robot), so the paper itself says the conditions differ.
PAPER_RMSE = {"ekf": 0.13, "ckf": 0.19, "srckf": 0.15}
# The filters whose ordering the paper claims (and the consistent EKF beside its own): each pair
# of them present is compared seed by seed.
COMPARED = ("ekf", "ekf-fej", "ckf", "srckf")
PAPER_ESTIMATOR = "ekf"  # every row is also tested against it, seed by seed
DEFAULT_SEEDS = 5
VICTORIA = "victoria-park"
# The real data sets, each a section measured against its batch optimum (none has ground truth):
# loader spec -> the section's title.
REAL = {
    VICTORIA: "Victoria Park (gtsam's Data/victoria_park.txt)",
    "city-trees-1k": "City Trees, 1k steps (gtsam's Data/cityTrees_reduced_1k.g2o)",
    "victoria-park-1k": "Victoria Park, 1k steps (gtsam's Data/victoriaPark_reduced_1k.g2o)",
}


@dataclass(frozen=True)
class RpeSummary:
    """One row's relative pose error over `distance` m across its seeds: each seed's RMS
    translation (m) and rotation (deg) error (the seeds with a pair that far apart), their mean
    and standard deviation (None without such a seed), and the pairs of all of them."""

    distance: float
    translation_per_seed: tuple[float, ...]
    rotation_per_seed: tuple[float, ...]
    translation_mean: float | None
    translation_std: float | None
    rotation_mean: float | None
    rotation_std: float | None
    pairs: int


def rpe_summaries(metrics: Sequence[Metrics], distances: Sequence[float]) -> tuple[RpeSummary, ...]:
    """Per distance, the `RpeSummary` of the k-th `RelativeError` of every run's metrics."""
    out = []
    for k, d in enumerate(distances):
        found = [m.rpe[k] for m in metrics if m.rpe[k].translation is not None]
        translation, rotation = [e.translation for e in found], [e.rotation for e in found]
        out.append(RpeSummary(d, tuple(translation), tuple(rotation), _mean(translation), _std(translation),
                              _mean(rotation), _std(rotation), sum(e.pairs for e in found)))
    return tuple(out)


@dataclass(frozen=True)
class Row:
    """One estimator over the seeds it ran on; failures lists 'seed s: reason'."""

    name: str
    runs: int
    failures: tuple[str, ...]
    rmse_per_seed: tuple[float, ...]  # in the order of the seeds that ran
    rmse_mean: float | None
    rmse_std: float | None
    max_error_x: float | None
    max_error_y: float | None
    landmark_rmse: float | None
    nees: float | None  # of the estimate the row reports (`bench.core.metrics.Metrics`)
    nees_bounds: tuple[float, float] | None
    seconds: float | None
    paper_rmse: float | None
    robust: str  # the outlier policy it ran under (`bench.core.runner.RunResult.robust`)
    # Bar-Shalom's Monte Carlo test of that NEES: at each step the NEES averaged over the seeds,
    # against the two-sided 95 % bounds chi2(3 N) / N for N seeds; the share of steps inside them
    # (None without covariances, or with fewer than two seeds).
    nees_steps_inside: float | None = None
    nees_step_bounds: tuple[float, float] | None = None
    online_nees: float | None = None  # of pose() as the runs went (iSAM2: every k steps)
    online_nees_bounds: tuple[float, float] | None = None
    online_every: int | None = None  # steps between the online records (1: every step)
    nis: float | None = None  # NIS per degree of freedom over every seed's updates
    nis_bounds: tuple[float, float] | None = None
    rmse_ci: tuple[float, float] | None = None  # the mean's bootstrap 95 % interval (`seed_statistics`)
    rpe: tuple[RpeSummary, ...] = ()  # one per RPE distance asked for (`bench.core.metrics.Evaluation`)
    association: dict[str, float | None] | None = None  # through an associator: its score averaged over the seeds

    @property
    def ok(self) -> bool:
        return not self.failures


@dataclass(frozen=True)
class Section:
    """One data set's rows: the stream hashes they saw and the reference they were measured on."""

    title: str
    stream_hashes: tuple[str, ...]
    reference: str
    seeds: tuple[int, ...]
    rows: tuple[Row, ...]
    note: str = ""
    against_paper: tuple[Paired, ...] = ()  # each row against the paper's EKF (`against`)


def compare(rows: Sequence[Row], names: Sequence[str] = COMPARED) -> tuple[Paired, ...]:
    """Every pair of `names` among the rows that ran on the same seeds without failing, paired by
    seed, as one family (Holm-corrected)."""
    by = {r.name: r for r in rows if r.ok and r.rmse_per_seed}
    present = [n for n in names if n in by]
    return holm([paired(a, b, by[a].rmse_per_seed, by[b].rmse_per_seed)
                 for i, a in enumerate(present) for b in present[i + 1:]
                 if len(by[a].rmse_per_seed) == len(by[b].rmse_per_seed)])


def against(reference: str, rows: Sequence[Row]) -> tuple[Paired, ...]:
    """Each other row against `reference`'s (the paper's EKF), paired by seed, as one family
    (Holm-corrected); () without two seeds or without the reference's row."""
    by = {r.name: r for r in rows if r.ok and len(r.rmse_per_seed) > 1}
    if reference not in by:
        return ()
    base = by[reference].rmse_per_seed
    return holm([paired(r.name, reference, r.rmse_per_seed, base) for name, r in by.items()
                 if name != reference and len(r.rmse_per_seed) == len(base)])


@dataclass(frozen=True)
class Table2:
    simulated: Section
    real: dict[str, Section]  # loader spec -> its section, in the order of REAL ({} when skipped)
    observation_stream: str
    stream_totals: dict
    light: float
    use_filter: bool
    robust: str  # the outlier policy of the run (each row says what it made of it)
    computed_runs: int = 0
    cached_runs: int = 0  # read from the run cache: made earlier by the same code on the same stream
    cache_notes: tuple[str, ...] = ()  # run-cache entries that could not be read (and were re-run)
    comparisons: tuple[Paired, ...] = ()  # the simulated section's filters, paired by seed
    evaluation: Evaluation = Evaluation()  # the alignment and RPE distances every row is measured under
    association: str = GIVEN  # the associator every row was fed through, or the given ids


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def _std(values: list[float]) -> float | None:
    return float(np.std(values)) if values else None


def monte_carlo_nees(per_seed: Sequence[np.ndarray], confidence: float = 0.95
                     ) -> tuple[float, tuple[float, float]] | None:
    """The share of steps whose NEES averaged over the N runs (each (T,), the same steps) lies
    inside the two-sided `confidence` bounds of that average for a consistent estimator,
    chi2(3 N) / N, and those bounds; None for fewer than two runs or runs of unequal length."""
    n = len(per_seed)
    if n < 2 or len({len(x) for x in per_seed}) != 1:
        return None
    bounds = step_bounds(n, confidence)
    return share_inside(np.mean(np.stack(per_seed), axis=0), bounds), bounds


def share_inside(average: np.ndarray, bounds: tuple[float, float]) -> float:
    """The share of steps whose NEES averaged over the runs lies inside `bounds`."""
    return float(np.mean((average >= bounds[0]) & (average <= bounds[1])))


def step_bounds(runs: int, confidence: float = 0.95) -> tuple[float, float]:
    """The two-sided `confidence` bounds of one step's NEES averaged over `runs` runs of a
    consistent estimator: chi2(3 runs) / runs."""
    tail = (1.0 - confidence) / 2.0
    return tuple(float(stats.chi2.ppf(q, 3 * runs)) / runs for q in (tail, 1.0 - tail))


def estimate_nees(result: RunResult, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(steps, NEES at each) of the estimate a row reports: the trajectory with the smoother's
    final marginals where it gives them, else the pose() recorded online; None without either."""
    return reported_nees(result.trajectory, result.final_covariances, result.pose_means, result.pose_covariances,
                         result.pose_steps, truth)


@dataclass(frozen=True, eq=False)
class NeesCurve:
    """One estimator's NEES over time on the building: at each step the average over the seeds
    (of the estimate its row reports), and that average's 95 % bounds for that many seeds."""

    name: str
    steps: np.ndarray
    average: np.ndarray
    seeds: int
    bounds: tuple[float, float]

    @property
    def inside(self) -> float:
        """The share of its steps inside the bounds (the row's Monte Carlo test, `monte_carlo_nees`)."""
        return share_inside(self.average, self.bounds)


def nees_curve(name: str, benchmarks: Sequence[tuple[int, Benchmark]]) -> NeesCurve | None:
    """`name`'s `NeesCurve` over the benchmarks' successful runs against ground truth (None if
    none has covariances, or they were recorded at different steps)."""
    per_seed = []
    for _, bench in benchmarks:
        result = next((r for r in bench.results if r.name == name and r.ok), None)
        if result is not None and bench.reference is not None and bench.reference.is_truth:
            found = estimate_nees(result, bench.reference.trajectory)
            if found is not None:
                per_seed.append(found)
    if not per_seed or len({tuple(steps) for steps, _ in per_seed}) != 1:
        return None
    return NeesCurve(name, per_seed[0][0], np.mean([v for _, v in per_seed], axis=0), len(per_seed),
                     step_bounds(len(per_seed)))


def nees_curves(rows: Sequence[Row], benchmarks: Sequence[tuple[int, Benchmark]]) -> tuple[NeesCurve, ...]:
    """The NEES over time of every row that has one (a figure's lines)."""
    curves = (nees_curve(r.name, benchmarks) for r in rows)
    return tuple(c for c in curves if c is not None)


def summarise(name: str, benchmarks: Sequence[tuple[int, Benchmark]], evaluation: Evaluation = Evaluation()) -> Row:
    """Aggregate one estimator's results over seeds (of one outlier policy), measured under
    `evaluation`."""
    failures, metrics, n_poses, step_nees, online_poses, results = [], [], 0, [], 0, []
    for seed, bench in benchmarks:
        result = next((r for r in bench.results if r.name == name), None)
        if result is None:
            continue
        results.append(result)
        if not result.ok:
            failures.append(f"seed {seed}: {result.error}")
            continue
        if bench.reference is None:
            failures.append(f"seed {seed}: no metrics, {bench.reference_error}")
            continue
        metrics.append(evaluate(result, bench.reference, evaluation))
        if metrics[-1].nees is not None:
            step_nees.append(estimate_nees(result, bench.reference.trajectory)[1])
            n_poses += len(step_nees[-1])
        if metrics[-1].online_nees is not None:
            online_poses += len(result.recorded_steps)
    rmse = [m.rmse for m in metrics if m.rmse is not None]
    monte_carlo = monte_carlo_nees(step_nees)
    nees = [m.nees for m in metrics if m.nees is not None]
    online = [m.online_nees for m in metrics if m.online_nees is not None]
    steps = next((r.recorded_steps for r in results if r.ok and r.recorded_steps is not None), None)
    innovations = [r.nis for r in results if r.ok and r.nis is not None]
    nis = nis_per_dof(np.concatenate(innovations)) if innovations else None
    return Row(
        name=name,
        runs=len(metrics),
        failures=tuple(failures),
        rmse_per_seed=tuple(rmse),
        rmse_mean=_mean(rmse),
        rmse_std=_std(rmse),
        rmse_ci=mean_interval(rmse),
        max_error_x=max((m.max_error_x for m in metrics if m.max_error_x is not None), default=None),
        max_error_y=max((m.max_error_y for m in metrics if m.max_error_y is not None), default=None),
        landmark_rmse=_mean([m.landmark_rmse for m in metrics if m.landmark_rmse is not None]),
        nees=_mean(nees),
        nees_bounds=nees_bounds(n_poses) if nees else None,
        seconds=_mean([m.seconds for m in metrics if m.seconds is not None]),
        paper_rmse=PAPER_RMSE.get(name),
        robust=results[0].robust if results else "",
        nees_steps_inside=None if monte_carlo is None else monte_carlo[0],
        nees_step_bounds=None if monte_carlo is None else monte_carlo[1],
        online_nees=_mean(online),
        online_nees_bounds=nees_bounds(online_poses) if online else None,
        online_every=None if steps is None or len(steps) < 2 else int(steps[1] - steps[0]),
        nis=None if nis is None else nis[0],
        nis_bounds=None if nis is None else nis_bounds(nis[1]),
        rpe=rpe_summaries(metrics, evaluation.rpe_distances),
        association=mean_score([r.association for r in results if r.ok and r.association is not None]),
    )


def mean_score(scores: Sequence[dict]) -> dict[str, float | None] | None:
    """Association scores (`Scoring.summary`) averaged key by key over the seeds (None: none)."""
    if not scores:
        return None
    return {k: float(np.mean(v)) if (v := [s[k] for s in scores if s.get(k) is not None]) else None for k in scores[0]}


def section(title: str, reference: str, seeds: Sequence[int], specs: Sequence[EstimatorSpec],
            benchmarks: Sequence[Benchmark], evaluation: Evaluation = Evaluation()) -> Section:
    """The rows of `specs` over `benchmarks` (one per seed), measured under `evaluation`."""
    pairs = list(zip(seeds, benchmarks))
    rows = tuple(summarise(spec_name(n), pairs, evaluation) for n in specs)
    return Section(title, tuple(b.stream_hash for b in benchmarks), reference, tuple(seeds), rows,
                   against_paper=against(PAPER_ESTIMATOR, rows))


def simulated_title(scenario: Scenario, seeds: int) -> str:
    return (f"simulated DLR-like building, light {scenario.light:g}, filter "
            f"{'on' if scenario.use_filter else 'off'}, {seeds} Monte Carlo seeds")


@dataclass(frozen=True, eq=False)
class Table2Result:
    """Table 2 and what it was computed from: the scenario, each seed's benchmark on the
    building (in seed order; seed 0's feeds the figures and the recording) and each real data
    set's (by loader spec; {} when skipped)."""

    table: Table2
    scenario: Scenario
    seeds: tuple[tuple[int, Benchmark], ...]
    real: dict[str, Benchmark]

    def nees_curves(self) -> tuple[NeesCurve, ...]:
        """The building's NEES over time of every row that has one (the figure's lines)."""
        return nees_curves(self.table.simulated.rows, self.seeds)

    @property
    def failures(self) -> list[tuple[str, str]]:
        """(estimator, reasons) of every row that failed, every section."""
        sections = [self.table.simulated, *self.table.real.values()]
        return [(r.name, "; ".join(r.failures)) for sec in sections for r in sec.rows if not r.ok]


def run_table2(names: list[EstimatorSpec], seeds: int = DEFAULT_SEEDS, scenario: Scenario | None = None,
               real: bool = True, workers: int | None = None, cache: RunCache | None = None,
               timeout: float | None = None, robust: Robust = DEFAULT,
               evaluation: Evaluation = Evaluation(), association: str = GIVEN) -> Table2Result:
    """Table 2 and the benchmarks behind it, every registry estimator under the outlier policy
    `robust`, every row measured under `evaluation`; the real data sets (REAL) unless `real` is
    False; with an `association` other than GIVEN every estimator is fed through that associator
    (`bench.core.association.fed_through`; the building's clutter included). Every run of every section is one job of one pool (the real data sets' first: Victoria
    Park's iSAM2 runs are long), each limited to `timeout` seconds (None: no limit)."""
    scenario = scenario or Scenario()
    stream = scenario.stream()
    seed_list = list(range(seeds))
    if association != GIVEN:  # every row fed through the stage, the building's clutter with it
        names = fed_through(names, association, robust)
    specs = list(REAL) if real else []
    sources = [SpecSource(spec) for spec in specs] + scenario.sources(stream, seed_list, clutter=association != GIVEN)
    labels = specs + [f"seed {s}" for s in seed_list]
    outcome = run_all(sources, names, cache=cache, workers=workers, timeout=timeout, label="table2", names=labels,
                      robust=robust)
    real_benches = dict(zip(specs, outcome.benchmarks))
    sim_benches = outcome.benchmarks[len(specs):]
    sim = section(simulated_title(scenario, seeds), "ground truth", seed_list, names, sim_benches, evaluation)
    sections = {spec: section(REAL[spec], bench.reference_text, [0], names, [bench], evaluation)
                for spec, bench in real_benches.items()}
    table = Table2(sim, sections, stream.config_hash[:16], stream.totals(), scenario.light, scenario.use_filter,
                   str(robust), outcome.computed, outcome.cached, outcome.cache_notes, compare(sim.rows), evaluation,
                   association)
    return Table2Result(table, scenario, tuple(zip(seed_list, sim_benches)), real_benches)
