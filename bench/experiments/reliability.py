"""Reliability (issue 11, "nothing lost, nothing wrong"): every bad input of the corpus and every
fault the issue names, each met as a user meets it (the command in a fresh process), with what it
did and whether that is what was promised.

- Bad input: every case of the corpus (tests/data/bad_inputs: MANIFEST.csv, its files, and the
  large cases its script make_corpus.py builds at run time) given to `vslam-bench run --dataset
  FORMAT:FILE`. Promised: exit 2 and one line on stderr naming the file and the line (where there
  is one) and saying what is wrong (the manifest's fragment), short, without a traceback, nothing
  on stdout, nothing written. TUM files have no command: their cases go through
  `bench.data.tum.read_tum`, whose DataError the command line prints as that one line
  (`ERROR` + its message). tests/test_bad_inputs.py runs the same cases in-process through the
  same judge (`bad_input_problems`).
- Faults (FAULTS), on tiny workloads (table2 of the building's first STEPS steps, a DLR file of
  DLR_STEPS steps): damaged run-cache and stream-cache entries, a hung estimator under
  --timeout, SIGINT and SIGTERM during table2, two writers and a reader of one cache key, a
  plug-in calling sys.exit. The misbehaving estimators are plug-ins this module installs for the
  commands it runs (`Hangs`, `Exits`, through an entry-point file in a temporary folder).

The promises are the README's (its exit codes and cache rules), stated here as the oracle rather
than read from the code that keeps them. `run_reliability` returns a `ReliabilityResult`;
`bench.reports.reliability` writes results/reliability.md (`vslam-bench reliability`).
"""

from __future__ import annotations

import contextlib
import csv
import importlib.util
import json
import multiprocessing
import os
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Collection, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from types import ModuleType

import numpy as np

import estimators
from bench.core.entries import CHECKSUM, read_entry, write_entry
from bench.core.errors import BenchError
from bench.core.run_cache import RunCache
from bench.core.runner import RunResult
from bench.data.dlr import write_dlr
from bench.data.tum import read_tum
from bench.experiments.perf_memory import long_run
from bench.frontend.pipeline import FEATURES
from bench.frontend.scenario import Scenario
from bench.frontend.stream import CODE_VERSION
from bench.frontend.stream_cache import load_stream, save_stream
from estimators import Observation
from estimators.robust import DEFAULT, Robust

# -- the promises (README: "Exit codes", the caches) ---------------------------------------------
PROG = "vslam-bench"
OK, FAILED, BAD_INPUT, SIGNALLED = 0, 1, 2, 128
ERROR = f"{PROG}: error: "  # how the command line begins the one line of bad input
MAX_MESSAGE = 300  # characters of that line, with a path of PATH_ALLOWANCE characters
PATH_ALLOWANCE = 100
CORPUS = Path(__file__).resolve().parents[2] / "tests" / "data" / "bad_inputs"  # in a checkout

# -- the tiny workloads of the faults -------------------------------------------------------------
STEPS = 30  # of the simulated building, for table2
SEEDS = 2
DLR_STEPS = 40  # of the DLR file `run` reads
LIMIT = 2.0  # --timeout of the hung estimator
SLACK = 20.0  # seconds a timed-out command may take beyond LIMIT (workers start, the table is written)
COMMAND_LIMIT = 180.0  # seconds any command may take before it is killed and counted broken
WAIT = 60.0  # seconds to wait for a command to reach the state a signal is sent in
GRACE = 5.0  # seconds a process of a command's group may outlive it (multiprocessing's resource tracker)
ROUNDS = 150  # writes of each writer of one cache key; the reader reads twice as often
TABLE2 = ("table2", "--steps", str(STEPS), "--seeds", str(SEEDS), "--estimator", "ekf", "--no-victoria", "--no-rerun")
HANGS, EXITS = "reliability-hangs", "reliability-exits"


# -- the misbehaving plug-ins ---------------------------------------------------------------------
class Misbehaving:
    """The EKF until its update of step 3, where `misbehave` runs: the plug-ins the fault cases
    install, as a user might write them badly."""

    cheap_pose_covariance = True

    def __init__(self, robust: Robust = DEFAULT) -> None:
        self._ekf = estimators.create("ekf", robust=robust)
        self._updates = 0

    def misbehave(self) -> None:
        raise NotImplementedError

    def reset(self, pose: np.ndarray, cov: np.ndarray) -> None:
        self._updates = 0
        self._ekf.reset(pose, cov)

    def predict(self, odometry) -> None:
        self._ekf.predict(odometry)

    def update(self, observations) -> None:
        if self._updates == 3:  # the initial observations' update is step 0's
            self.misbehave()
        self._updates += 1
        self._ekf.update(observations)

    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self._ekf.pose()

    def landmarks(self) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        return self._ekf.landmarks()

    def trajectory(self) -> np.ndarray:
        return self._ekf.trajectory()


class Hangs(Misbehaving):
    def misbehave(self) -> None:
        while True:
            time.sleep(3600)


class Exits(Misbehaving):
    def misbehave(self) -> None:
        sys.exit(3)


def install_plugins(site: Path) -> dict[str, str]:
    """Make `Hangs` and `Exits` the plug-ins HANGS and EXITS for whoever has `site` on its path
    (an entry-point file, as pip would write it); the environment of such a command."""
    info = site / "vsb_reliability-0.dist-info"
    info.mkdir(parents=True, exist_ok=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: vsb-reliability\nVersion: 0\n")
    (info / "entry_points.txt").write_text(
        f"[{estimators.ENTRY_POINT_GROUP}]\n{HANGS} = {__name__}:Hangs\n{EXITS} = {__name__}:Exits\n")
    return dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(site), os.environ.get("PYTHONPATH")])))


# -- what a case did ------------------------------------------------------------------------------
@dataclass(frozen=True)
class CaseResult:
    """One case: its group ("bad input" or "fault"), name, what it is, the command (paths as
    CORPUS/ and TMP/), the exit codes (one per process; None: no process, or killed past its
    time), the stderr line that says what happened, the promise in words, and how the outcome
    differs from it (`problems`, empty: kept)."""

    group: str
    name: str
    what: str
    command: str
    exit_codes: tuple[int | None, ...]
    line: str
    promise: str
    problems: tuple[str, ...]
    seconds: float

    @property
    def kept(self) -> bool:
        return not self.problems


@dataclass(frozen=True)
class ReliabilityResult:
    """Every case run, bad inputs first; the corpus they came from (relative to the current
    folder when inside it); the whole run's seconds."""

    corpus: str
    cases: tuple[CaseResult, ...]
    seconds: float

    def group(self, name: str) -> tuple[CaseResult, ...]:
        return tuple(c for c in self.cases if c.group == name)

    @property
    def broken(self) -> tuple[CaseResult, ...]:
        return tuple(c for c in self.cases if not c.kept)


@dataclass(frozen=True)
class Ran:
    """What one command did: exit code (None: killed past COMMAND_LIMIT), stdout, stderr, wall
    seconds, and how many processes of its group outlived it by GRACE s."""

    exit_code: int | None
    stdout: str
    stderr: str
    seconds: float
    left: int


def launch(args: list[str], env: Mapping[str, str] | None = None) -> tuple[subprocess.Popen, float]:
    """`python -m bench *args` started in a process group of its own; the process, its start."""
    process = subprocess.Popen([sys.executable, "-m", "bench", *args], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, encoding="utf-8", errors="replace", env=env,
                               start_new_session=True)
    return process, time.monotonic()


def finish(process: subprocess.Popen, started: float, limit: float = COMMAND_LIMIT) -> Ran:
    """Wait for a launched command (killing its group past `limit`); what it did. Any process of
    its group still alive GRACE s after it ended is counted, then killed."""
    try:
        out, err = process.communicate(timeout=max(0.0, limit - (time.monotonic() - started)))
        code: int | None = process.returncode
    except subprocess.TimeoutExpired:
        _kill_group(process.pid)
        out, err = process.communicate()
        code = None
    seconds = time.monotonic() - started
    deadline = time.monotonic() + GRACE
    while (left := _alive_in_group(process.pid)) and time.monotonic() < deadline:
        time.sleep(0.1)
    if left:
        _kill_group(process.pid)
    return Ran(code, out, err, seconds, len(left))


def _kill_group(pgid: int) -> None:
    with contextlib.suppress(ProcessLookupError):  # ended meanwhile
        os.killpg(pgid, signal.SIGKILL)


def command(args: list[str], env: Mapping[str, str] | None = None) -> Ran:
    return finish(*launch(args, env))


def _alive_in_group(pgid: int) -> list[int]:
    """The processes of group `pgid` that have not ended (a zombie has ended)."""
    import psutil  # rerun-sdk's dependency

    alive = []
    for p in psutil.process_iter():
        try:
            if os.getpgid(p.pid) == pgid and p.status() != psutil.STATUS_ZOMBIE:
                alive.append(p.pid)
        except (psutil.Error, ProcessLookupError):
            pass
    return alive


def _relabel(text: str, places: Mapping[Path, str]) -> str:
    """`text` with each of `places` (longest first) written as its label: a report that does not
    depend on where the temporary folders were."""
    for place, label in sorted(places.items(), key=lambda item: -len(str(item[0]))):
        text = text.replace(str(place), label)
    return text


def _shown(args: list[str], places: Mapping[Path, str]) -> str:
    """The command as a user types it, its places relabelled."""
    return _relabel(shlex.join([PROG, *args]), places)


def _line(stderr: str, *needles: str) -> str:
    """The first stderr line holding the first of `needles` any line holds, else the last line."""
    lines = stderr.splitlines() or [""]
    return next((line for needle in needles for line in lines if needle in line), lines[-1])


def _common_problems(ran: Ran, exit_code: int) -> list[str]:
    problems = [] if ran.exit_code == exit_code else [
        "killed: still running after its time" if ran.exit_code is None else f"exit {ran.exit_code}, not {exit_code}"]
    if "Traceback" in ran.stderr:
        problems.append("a traceback on stderr")
    if ran.left:
        problems.append(f"{ran.left} process(es) of the command outlived it")
    return problems


# -- bad input ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CorpusCase:
    """A row of MANIFEST.csv (make_corpus.py's docstring says what each column means)."""

    case: str
    format: str
    names: str
    line: str
    fragment: str
    what: str

    @property
    def generated(self) -> bool:
        """A large case, built at run time by make_corpus.build."""
        return self.case.startswith("generated:")

    @property
    def file(self) -> str:
        return self.case.removeprefix("generated:")

    def paths(self, directory: Path) -> tuple[Path, Path]:
        """The file given to the loader in `directory`, and the file its error must name."""
        path = directory / self.file
        return path, directory / (self.names or path.name)

    def where(self, named: Path) -> str:
        """How the error must begin after ERROR: `file:line: ` or, about the whole file, `file: `."""
        return f"{named}:{self.line}: " if self.line else f"{named}: "


def corpus_script(directory: Path = CORPUS) -> ModuleType:
    """The corpus's make_corpus.py, imported from its path (it is no package)."""
    spec = importlib.util.spec_from_file_location("make_corpus", directory / "make_corpus.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def corpus_cases(directory: Path = CORPUS) -> list[CorpusCase]:
    """The cases of the corpus in `directory`, in MANIFEST.csv's order."""
    rows = csv.DictReader((directory / "MANIFEST.csv").read_text(encoding="utf-8").splitlines())
    return [CorpusCase(**row) for row in rows]


def bad_input_problems(case: CorpusCase, named: Path, stderr: str, *, exit_code: int | None = BAD_INPUT,
                       stdout: str = "", wrote: bool = False) -> tuple[str, ...]:
    """How the answer to a bad input differs from the promise (empty: kept): the command's exit
    code (None where no command ran: a TUM file), stdout and stderr, whether it wrote its output."""
    problems = [] if exit_code in (None, BAD_INPUT) else [f"exit {exit_code}, not {BAD_INPUT}"]
    if stdout:
        problems.append("wrote to stdout")
    if wrote:
        problems.append("wrote its output folder")
    if stderr.count("\n") != 1 or not stderr.endswith("\n"):
        problems.append(f"{stderr.count(chr(10))} lines on stderr, not one")
    if "Traceback" in stderr:
        problems.append("a traceback")
    if not stderr.startswith(ERROR + case.where(named)):
        problems.append("does not name the file and line" if case.line else "does not name the file")
    if case.fragment not in stderr:
        problems.append(f"does not say {case.fragment!r}")
    if len(stderr) - len(str(named)) + PATH_ALLOWANCE >= MAX_MESSAGE:
        problems.append(f"{len(stderr)} characters, too long")
    return tuple(problems)


BAD_INPUT_PROMISE = "exit 2, one short line naming the file and line, what is wrong, no traceback, nothing written"


def _tum_stderr(path: Path) -> str:
    """What the command line would print for read_tum on `path` (no command reads TUM)."""
    try:
        read_tum(path)
    except BenchError as exc:  # the project's own error: the boundary's one line
        return f"{ERROR}{exc}\n"
    except Exception as exc:  # not the project's: a bug, with its traceback
        return f"Traceback (a bug): {type(exc).__name__}: {exc}\n"
    return ""


def run_bad_input(case: CorpusCase, corpus: Path, scratch: Path, script: ModuleType | None = None) -> CaseResult:
    """One corpus case; a large one is first built in `scratch` by `script` (make_corpus)."""
    directory = scratch if case.generated else corpus
    if case.generated:
        script.build(case.file, scratch)
    path, named = case.paths(directory)
    out = scratch / f"out-{case.file}"
    places = {out: "TMP/out", scratch: "TMP", corpus: "CORPUS"}
    if case.format == "tum":  # no command reads TUM
        started = time.monotonic()
        err = _tum_stderr(path)
        shown, ran = f"bench.data.tum.read_tum({_relabel(str(path), places)!r}) (no command reads TUM)", None
        problems = bad_input_problems(case, named, err, exit_code=None) if err else ("no error",)
        seconds = time.monotonic() - started
    else:
        args = ["run", "--dataset", f"{case.format}:{path}", "--estimator", "ekf", "--no-rerun", "--progress",
                "never", "--out", str(out)]
        ran = command(args)
        err, shown, seconds = ran.stderr, _shown(args, places), ran.seconds
        problems = bad_input_problems(case, named, err, exit_code=ran.exit_code, stdout=ran.stdout, wrote=out.exists())
        problems += (f"{ran.left} process(es) outlived it",) if ran.left else ()
    return CaseResult("bad input", case.case, case.what, shown, (None if ran is None else ran.exit_code,),
                      _relabel(_line(err), places), BAD_INPUT_PROMISE, problems, seconds)


# -- the faults' shared workspace -----------------------------------------------------------------
def _table2_numbers(out: Path) -> dict:
    """What the table2 written to `out` measured: its rows without their seconds (a run read from
    the cache keeps those measured then), and the stream hashes."""
    written = json.loads((out / "table2.json").read_text())
    rows = [{k: v for k, v in row.items() if k != "seconds"} for row in written["simulated"]["rows"]]
    return {"rows": rows, "stream_hashes": written["simulated"]["stream_hashes"]}


@dataclass(frozen=True)
class CleanRun:
    """table2 of the tiny scenario on an undamaged --cache: that cache (the stream and ekf's run of
    every seed) and its numbers (`_table2_numbers`)."""

    cache: Path
    numbers: dict


class Workspace:
    """What the fault cases share, made when first asked for under `root`: the tiny scenario's
    stream, a clean table2 of it, the plug-ins, a small DLR file."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self._made = 0

    def fresh(self, label: str) -> Path:
        """A new folder for one case."""
        self._made += 1
        path = self.root / f"{self._made:02d}-{label}"
        path.mkdir()
        return path

    @cached_property
    def scenario(self) -> Scenario:
        """The building's first STEPS steps, its stream built into root/clean/streams."""
        scenario = Scenario(max_steps=STEPS, cache_dir=self.root / "clean" / "streams")
        scenario.stream(quiet=True)
        return scenario

    @cached_property
    def clean(self) -> CleanRun:
        cache, out = self.scenario.cache_dir.parent, self.root / "clean-out"
        ran = command([*TABLE2, "--workers", "1", "--cache", str(cache), "--out", str(out)])
        if ran.exit_code != OK:
            raise RuntimeError(f"the clean table2 exited {ran.exit_code}:\n{ran.stderr[-2000:]}")
        return CleanRun(cache, _table2_numbers(out))

    @cached_property
    def stream_hashes(self) -> list[str]:
        stream = self.scenario.stream(quiet=True)
        return [source.dataset().stream_hash() for source in self.scenario.sources(stream, range(SEEDS))]

    def entry(self, cache: Path, seed: int) -> Path:
        """The run-cache file of ekf's run on `seed` under the --cache `cache`."""
        return cache / "runs" / f"{RunCache(cache / 'runs').key('ekf', self.stream_hashes[seed], str(DEFAULT))}.npz"

    def whole(self, cache: Path, seeds: range = range(SEEDS)) -> bool:
        """Whether ekf's entries of `seeds` under `cache` read back whole."""
        runs = RunCache(cache / "runs")
        found = [runs.get(runs.key("ekf", self.stream_hashes[s], str(DEFAULT)), "ekf") for s in seeds]
        return all(r is not None for r in found) and not runs.unreadable

    def cache_copy(self, label: str, runs: bool = True) -> Path:
        """A copy of the clean cache as a new --cache: its stream, and ekf's runs if `runs`."""
        cache = self.fresh(label) / "cache"
        shutil.copytree(self.scenario.cache_dir, cache / "streams")
        if runs:
            shutil.copytree(self.clean.cache / "runs", cache / "runs")
        return cache

    @cached_property
    def plugin_env(self) -> dict[str, str]:
        return install_plugins(self.root / "site")

    @cached_property
    def dlr(self) -> Path:
        path = self.root / "sim.txt"
        write_dlr(long_run(DLR_STEPS), path)
        return path


# -- the faults -----------------------------------------------------------------------------------
def _flip_a_bit(path: Path) -> None:
    data = path.read_bytes()
    with np.load(path) as z:
        at = data.index(z["trajectory"].tobytes()) + 5  # a bit of the run's trajectory
    path.write_bytes(data[:at] + bytes([data[at] ^ 0x10]) + data[at + 1:])


def _rewritten(path: Path, field: str, at: tuple[int, int]) -> None:
    """The entry with a NaN at `at` of its array `field`, its checksum recomputed (consistent, wrong)."""
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files if k != CHECKSUM}
    arrays[field] = arrays[field].copy()
    arrays[field][at] = np.nan
    write_entry(path, arrays)


# name -> (what is done to the entry, how: given the entry and another key's entry)
RUN_DAMAGE: dict[str, tuple[str, Callable[[Path, Path], None]]] = {
    "empty": ("emptied", lambda path, other: path.write_bytes(b"")),
    "truncated": ("cut to half its length",
                  lambda path, other: path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])),
    "a flipped bit": ("with one bit of its trajectory flipped", lambda path, other: _flip_a_bit(path)),
    "a NaN inside (checksum consistent)": ("with a NaN written into its trajectory and its checksum recomputed",
                                           lambda path, other: _rewritten(path, "trajectory", (2, 1))),
    "another key's entry": ("replaced by seed 1's entry", lambda path, other: shutil.copyfile(other, path)),
}
STREAM_DAMAGE: dict[str, tuple[str, Callable[[Path], None]]] = {
    "truncated": ("with its last 40 bytes cut", lambda path: path.write_bytes(path.read_bytes()[:-40])),
    "a NaN inside (checksum consistent)": ("with a NaN written into its observations and its checksum recomputed",
                                           lambda path: _rewritten(path, "xy", (0, 0))),
}
CACHE_PROMISE = ("exit 0; the entry named on stderr, removed and made again; the same numbers as a clean "
                 "run; no traceback")


def _table2_again(ws: Workspace, damaged: Path, cache: Path) -> tuple[Ran, list[str], list[str]]:
    """table2 again on the --cache `cache` holding the `damaged` entry: what it did, its command,
    and how it broke the promise (CACHE_PROMISE)."""
    out = cache.parent / "out"
    args = [*TABLE2, "--workers", "1", "--cache", str(cache), "--out", str(out)]
    ran = command(args)
    problems = _common_problems(ran, OK)
    if ran.exit_code == OK and _table2_numbers(out) != ws.clean.numbers:
        problems.append("numbers differ from the clean run's")
    if not any(str(damaged) in line and "removed" in line for line in ran.stderr.splitlines()):
        table = out / "table2.md"
        said = table.exists() and str(damaged) in table.read_text()
        problems.append("the entry is not named on stderr" + (" (table2.md names it)" if said else ""))
    return ran, args, problems


def _cache_case(name: str, what: str, damaged: Path, cache: Path, made_again: bool,
                done: tuple[Ran, list[str], list[str]]) -> CaseResult:
    ran, args, problems = done
    places = {cache.parent: "TMP"}
    return CaseResult("fault", name, what, _shown(args, places), (ran.exit_code,),
                      _relabel(_line(ran.stderr, damaged.name, "read from the run cache"), places), CACHE_PROMISE,
                      tuple(problems + ([] if made_again else ["the entry is not made again"])), ran.seconds)


def run_cache_fault(ws: Workspace, damage: str) -> CaseResult:
    how, spoil = RUN_DAMAGE[damage]
    cache = ws.cache_copy("run-cache")
    entry = ws.entry(cache, 0)
    spoil(entry, ws.entry(cache, 1))
    done = _table2_again(ws, entry, cache)
    return _cache_case(f"run cache: {damage}", f"table2 again, ekf's run-cache entry of seed 0 {how}", entry, cache,
                       ws.whole(cache), done)


def stream_cache_fault(ws: Workspace, damage: str) -> CaseResult:
    how, spoil = STREAM_DAMAGE[damage]
    cache = ws.cache_copy("stream-cache")
    (entry,) = (cache / "streams").glob("*.npz")
    spoil(entry)
    done = _table2_again(ws, entry, cache)
    return _cache_case(f"stream cache: {damage}", f"table2 again, the observation stream's entry {how}", entry, cache,
                       read_entry(entry, lambda arrays: True, []) is True, done)


def timeout_fault(ws: Workspace) -> CaseResult:
    folder = ws.fresh("timeout")
    out = folder / "out"
    args = ["run", "--dataset", f"dlr:{ws.dlr}", "--estimator", HANGS, "--estimator", "ekf", "--timeout",
            f"{LIMIT:g}", "--no-rerun", "--progress", "never", "--out", str(out)]
    ran = command(args, ws.plugin_env)
    said = f"{PROG}: {HANGS} failed: timed out after {LIMIT:g} s"
    problems = _common_problems(ran, FAILED)
    if said not in ran.stderr:
        problems.append(f"no line {said!r}")
    if ran.seconds > LIMIT + SLACK:
        problems.append(f"took {ran.seconds:.0f} s, over {LIMIT + SLACK:g}")
    metrics = out / "metrics.json"
    if not (metrics.exists() and json.loads(metrics.read_text())["ekf"]["rmse"] is not None):
        problems.append("the other estimator's row is missing")
    return CaseResult("fault", "hung estimator, --timeout", f"a plug-in that never returns from step 3, --timeout "
                      f"{LIMIT:g}, beside ekf", _shown(args, {folder: "TMP", ws.dlr: "TMP/sim.txt"}),
                      (ran.exit_code,), _line(ran.stderr, said), f"exit 1 within {LIMIT:g} + {SLACK:g} s; its row "
                      f"\"timed out after {LIMIT:g} s\", the other rows finish; no worker left; no traceback",
                      tuple(problems), ran.seconds)


def signal_fault(ws: Workspace, signum: int) -> CaseResult:
    """SIGINT to the command's group (a terminal's Ctrl-C), or SIGTERM to the command alone,
    while two workers hang on the plug-in's runs and ekf's two runs are in the run cache."""
    name = signal.Signals(signum).name
    cache = ws.cache_copy(name.lower(), runs=False)
    out = cache.parent / "out"
    args = [*TABLE2, "--estimator", HANGS, "--workers", "2", "--cache", str(cache), "--out", str(out)]
    process, started = launch(args, ws.plugin_env)
    deadline = time.monotonic() + WAIT
    while len(list((cache / "runs").glob("*.npz"))) < SEEDS and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.1)
    time.sleep(1.0)  # both workers on the plug-in's runs
    if process.poll() is None:
        (os.killpg if signum == signal.SIGINT else os.kill)(process.pid, signum)
    ran = finish(process, started)
    said = f"{PROG}: interrupted by {name}; {SEEDS} finished runs kept in the run cache {cache / 'runs'}"
    problems = _common_problems(ran, SIGNALLED + signum)
    if _line(ran.stderr) != said:
        problems.append(f"its last line is not {_relabel(said, {cache.parent: 'TMP'})!r}")
    if out.exists():
        problems.append("wrote a table of half the runs")
    if not ws.whole(cache):
        problems.append("the finished runs are not whole in the cache")
    target = "the command's process group" if signum == signal.SIGINT else "the command alone"
    return CaseResult("fault", f"{name} during table2", f"{name} to {target} while ekf's runs are done and two "
                      "workers hang on a plug-in's", _shown(args, {cache.parent: "TMP"}), (ran.exit_code,),
                      _relabel(_line(ran.stderr), {cache.parent: "TMP"}),
                      f"exit {SIGNALLED + signum}; one last line saying so and what was kept; the finished runs whole "
                      "in the cache; no table; no worker left; no traceback", tuple(problems), ran.seconds)


def plugin_exit_fault(ws: Workspace) -> CaseResult:
    folder = ws.fresh("sys-exit")
    out = folder / "out"
    args = ["run", "--dataset", f"dlr:{ws.dlr}", "--estimator", EXITS, "--estimator", "ekf", "--no-rerun",
            "--progress", "never", "--out", str(out)]
    ran = command(args, ws.plugin_env)
    said = f"{PROG}: {EXITS} failed: step 3: called sys.exit(3)"
    problems = _common_problems(ran, FAILED)
    if said not in ran.stderr:
        problems.append(f"no line {said!r}")
    if "| ekf | ok |" not in ran.stdout or not (out / "table.md").exists():
        problems.append("the table with the other rows is not written")
    return CaseResult("fault", "a plug-in calling sys.exit", "a plug-in that calls sys.exit(3) in step 3, beside ekf",
                      _shown(args, {folder: "TMP", ws.dlr: "TMP/sim.txt"}), (ran.exit_code,), _line(ran.stderr, said),
                      "exit 1; its row \"called sys.exit(3)\", the others finish and the table is written; "
                      "no traceback",
                      tuple(problems), ran.seconds)


# two writers and a reader of one key (forked processes; their exit code: the reader's failed reads)
def _fabricated_run(n_steps: int = 3000, seconds: float = 1.0) -> RunResult:
    rng = np.random.default_rng(n_steps)
    landmarks = {i: (rng.normal(size=2), np.eye(2) * (i + 1)) for i in (3, 7, 11)}
    return RunResult("ekf", None, rng.normal(size=(n_steps + 1, 3)), landmarks, rng.normal(size=(n_steps + 1, 3)),
                     np.tile(np.eye(3), (n_steps + 1, 1, 1)), seconds, n_steps)


STREAM_OBSERVATIONS = tuple(tuple(Observation(10 * t + j, np.array([1.0 + j, -0.5 * t]), np.eye(2) * 0.01)
                                  for j in range(4)) for t in range(40))
STREAM_FEATURES = np.zeros((4 * 40, len(FEATURES)))  # a score's input, not read here
STREAM_KEY = "c" * 64


def _run_cache_role(directory: Path, writer: float | None) -> int:
    """A writer (`writer`: its runs' seconds, so the writers' entries differ) or, None, the reader
    of one run-cache key; the failed reads."""
    cache = RunCache(directory)
    key = cache.key("ekf", "a" * 16, str(DEFAULT))
    if writer is not None:
        result = _fabricated_run(seconds=writer)
        for _ in range(ROUNDS):
            cache.put(key, result)
        return 0
    return sum(cache.get(key, "ekf") is None for _ in range(2 * ROUNDS)) + len(cache.unreadable)


def _stream_cache_role(directory: Path, writer: float | None) -> int:
    counts = np.array([[4, 4, int(writer or 0), 0]] * len(STREAM_OBSERVATIONS), dtype=np.int64)
    path = directory / "stream.npz"
    if writer is not None:
        for _ in range(ROUNDS):
            save_stream(path, STREAM_OBSERVATIONS, counts, STREAM_FEATURES, STREAM_KEY, CODE_VERSION)
        return 0
    notes: list[str] = []
    failed = sum(load_stream(path, STREAM_KEY, len(counts), CODE_VERSION, notes) is None for _ in range(2 * ROUNDS))
    return failed + len(notes)


def _exit_with(role: Callable[[Path, float | None], int], directory: Path, writer: float | None) -> None:
    os._exit(min(role(directory, writer), 255))


def writers_fault(ws: Workspace, which: str) -> CaseResult:
    role = {"run cache": _run_cache_role, "stream cache": _stream_cache_role}[which]
    directory = ws.fresh("writers")
    started = time.monotonic()
    role(directory, 0.0)  # the entry exists before the writers start
    context = multiprocessing.get_context("fork")
    processes = [context.Process(target=_exit_with, args=(role, directory, w)) for w in (1.0, 2.0, None)]
    for p in processes:
        p.start()
    for p in processes:
        p.join(WAIT)
        if p.is_alive():
            p.kill()
            p.join()
    codes = tuple(None if p.exitcode is None or p.exitcode < 0 else p.exitcode for p in processes)
    problems = [] if codes[:2] == (0, 0) else [f"the writers exited {codes[0]} and {codes[1]}"]
    if codes[2] != 0:
        problems.append(f"the reader failed {codes[2]} of {2 * ROUNDS} reads")
    if len(list(directory.iterdir())) != 1:
        problems.append("a temporary file was left")
    line = f"writers exited {codes[0]} and {codes[1]}; the reader failed {codes[2]} of {2 * ROUNDS} reads"
    return CaseResult("fault", f"two writers and a reader: {which}", f"two processes writing one {which} key "
                      f"{ROUNDS} times each while a third reads it {2 * ROUNDS} times",
                      f"(in this process: {which} entries of one key, forked writers and reader)", codes, line,
                      "every read finds a whole entry; the writers succeed; no temporary file left",
                      tuple(problems), time.monotonic() - started)


FAULTS: dict[str, Callable[[Workspace], CaseResult]] = {
    **{f"run cache: {d}": (lambda ws, d=d: run_cache_fault(ws, d)) for d in RUN_DAMAGE},
    **{f"stream cache: {d}": (lambda ws, d=d: stream_cache_fault(ws, d)) for d in STREAM_DAMAGE},
    "hung estimator, --timeout": timeout_fault,
    "SIGINT during table2": lambda ws: signal_fault(ws, signal.SIGINT),
    "SIGTERM during table2": lambda ws: signal_fault(ws, signal.SIGTERM),
    "two writers and a reader: run cache": lambda ws: writers_fault(ws, "run cache"),
    "two writers and a reader: stream cache": lambda ws: writers_fault(ws, "stream cache"),
    "a plug-in calling sys.exit": plugin_exit_fault,
}


# -- the whole experiment -------------------------------------------------------------------------
def run_reliability(corpus: Path = CORPUS, *, cases: Collection[str] | None = None,
                    faults: Collection[str] | None = None, workers: int = 1,
                    on_case: Callable[[CaseResult], None] | None = None) -> ReliabilityResult:
    """The corpus's cases (`cases`: their MANIFEST names, default all) in `workers` commands at
    once, then the faults (`faults`: FAULTS names, default all) one at a time; `on_case` is told
    each result."""
    started = time.monotonic()
    chosen = [c for c in corpus_cases(corpus) if cases is None or c.case in cases]
    unknown = set(faults or ()) - set(FAULTS)
    if unknown:
        raise ValueError(f"unknown fault {sorted(unknown)[0]!r}; known: {', '.join(FAULTS)}")
    results: list[CaseResult] = []

    def told(result: CaseResult) -> CaseResult:
        if on_case is not None:
            on_case(result)
        return result

    script = corpus_script(corpus) if any(c.generated for c in chosen) else None
    with tempfile.TemporaryDirectory(prefix="vslam-bench-reliability-") as tmp:
        scratch = Path(tmp) / "corpus"
        scratch.mkdir()
        with ThreadPoolExecutor(max(1, workers)) as pool:
            results += [told(r) for r in pool.map(lambda c: run_bad_input(c, corpus, scratch, script), chosen)]
        ws = Workspace(Path(tmp) / "faults")
        ws.root.mkdir()
        results += [told(FAULTS[name](ws)) for name in FAULTS if faults is None or name in faults]
    shown = os.path.relpath(corpus) if corpus.resolve().is_relative_to(Path.cwd()) else str(corpus)
    return ReliabilityResult(shown, tuple(results), time.monotonic() - started)
