"""Both on-disk caches verify themselves (issue 11, "nothing lost, nothing wrong"): an entry holds
its key, stream hash, code fingerprint and a checksum; a damaged or wrong one (empty, truncated,
a flipped bit, a NaN, another key's or seed's) is reported, removed and made again, never a
traceback nor a wrong "ok"; writers of one key never disturb a reader; and a place a command
cannot write is one line before anything is computed."""

from __future__ import annotations

import multiprocessing
import os
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bench.cli.main import main
from bench.cli.options import writable
from bench.core import entries
from bench.core.jobs import run_all
from bench.core.entries import read_entry, write_entry
from bench.core.run_cache import FORMAT, RunCache, code_fingerprint
from bench.core.runner import RunResult
from bench.data.dlr import write_dlr
from bench.frontend.pipeline import FEATURES
from bench.frontend.scenario import Scenario, true_odometry
from bench.frontend.stream import CODE_VERSION, build_stream
from bench.frontend.stream_cache import load_stream, save_stream
from estimators import Observation
from estimators.robust import DEFAULT
from test_runner import assert_same_run, simulated

NAME = "ekf"
STREAM = "a" * 16


def run_result(n_steps: int = 6, seconds: float = 1.5, recorded: bool = True, every: int = 1,
               associated: bool = False) -> RunResult:
    """A successful run as the runner returns it (no estimator needed): pose() recorded every
    `every` steps (or not at all), with final covariances and NIS where recorded; `associated`:
    a run fed through the association stage, with its score and pairs."""
    rng = np.random.default_rng(n_steps)
    landmarks = {i: (rng.normal(size=2), np.eye(2) * (i + 1)) for i in (3, 7, 11)}
    steps = np.arange(0, n_steps + 1, every)
    means = rng.normal(size=(len(steps), 3)) if recorded else None
    covs = np.tile(np.eye(3), (len(steps), 1, 1)) if recorded else None
    final = np.tile(2 * np.eye(3), (n_steps + 1, 1, 1)) if recorded else None
    nis = np.column_stack([rng.uniform(0, 5, n_steps + 1), np.full(n_steps + 1, 4.0)]) if recorded else None
    score = {"precision": 0.75, "recall": None, "paired": np.int64(8), "median_ms": np.float64(1.25)}
    links = np.column_stack([np.arange(4), rng.normal(size=(4, 4)), [1, 0, 1, 1]])
    return RunResult(NAME, None, rng.normal(size=(n_steps + 1, 3)), landmarks, means, covs, seconds, n_steps,
                     str(DEFAULT), None if every == 1 else steps, final, nis,
                     score if associated else None, links if associated else None)


def assert_same(a: RunResult, b: RunResult) -> None:
    """The same run, its seconds and steps too (what the cache stores)."""
    assert_same_run(a, b)
    assert (a.seconds, a.n_steps) == (b.seconds, b.n_steps)


def stored(cache: RunCache, stream_hash: str = STREAM, result: RunResult | None = None) -> tuple[str, Path]:
    """Put `result` (default `run_result()`) into `cache` for `stream_hash`: its key and file."""
    key = cache.key(NAME, stream_hash, str(DEFAULT))
    cache.put(key, result or run_result())
    return key, cache.directory / f"{key}.npz"


def arrays_of(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as z:
        return {k: z[k] for k in z.files if k != entries.CHECKSUM}


def assert_refused(cache: RunCache, key: str, path: Path, *words: str) -> None:
    """The entry is a miss, reported once (naming the file and the reason) and removed."""
    assert cache.get(key, NAME) is None
    (note,) = cache.unreadable
    assert str(path) in note and "removed" in note and all(w in note for w in words), note
    assert not path.exists()


# -- what an entry holds ------------------------------------------------------------------------
def test_a_run_cache_entry_describes_itself_and_reads_back_identical(tmp_path):
    cache = RunCache(tmp_path)
    result = run_result()
    key, path = stored(cache, result=result)
    with np.load(path, allow_pickle=False) as z:
        assert str(z["format"]) == FORMAT != "runs-1"
        assert str(z["key"]) == key == path.stem
        assert str(z["stream_hash"]) == STREAM and str(z["name"]) == NAME
        assert str(z["fingerprint"]) == code_fingerprint(NAME)
        assert len(str(z["checksum"])) == 64
    assert_same(cache.get(key, NAME), result)
    assert not cache.unreadable
    unrecorded = run_result(recorded=False)
    key, _ = stored(cache, "b" * 16, unrecorded)
    assert_same(cache.get(key, NAME), unrecorded)
    every_third = run_result(every=3)
    key, _ = stored(cache, "c" * 16, every_third)
    assert_same(cache.get(key, NAME), every_third)
    np.testing.assert_array_equal(cache.get(key, NAME).pose_steps, [0, 3, 6])
    associated = run_result(associated=True)  # its numpy numbers come back as the numbers they are
    key, _ = stored(cache, "d" * 16, associated)
    back = cache.get(key, NAME)
    assert_same(back, associated)
    assert back.association == {"precision": 0.75, "recall": None, "paired": 8, "median_ms": 1.25}
    assert type(back.association["paired"]) is int and back.association_links.shape == (4, 6)
    assert not cache.unreadable


def test_a_score_an_entry_cannot_hold_is_not_kept_and_a_forged_one_is_refused(tmp_path):
    cache = RunCache(tmp_path)
    odd = replace(run_result(associated=True), association={"precision": object()})
    key = cache.key(NAME, STREAM, str(DEFAULT))
    cache.put(key, odd)
    assert cache.get(key, NAME) is None and not list(tmp_path.glob("*.npz")) and not cache.unreadable
    for forged in ('["precision", 0.5]', '{"precision": "high"}', '{"precision": true}', "{not json"):
        cache.unreadable.clear()
        key, path = stored(cache, result=run_result(associated=True))
        _rewritten(path, association=np.array(forged))
        assert_refused(cache, key, path, "association")


# -- damaged entries ----------------------------------------------------------------------------
def _flip_in_trajectory(data: bytes, result: RunResult) -> bytes:
    at = data.index(result.trajectory.tobytes()) + 5
    return data[:at] + bytes([data[at] ^ 0x10]) + data[at + 1:]


DAMAGE = {
    "empty": lambda data, result: b"",
    "truncated": lambda data, result: data[: len(data) // 2],
    "one byte short": lambda data, result: data[:-1],
    "not an npz": lambda data, result: b"not an npz file at all",
    "a flipped bit in the trajectory": _flip_in_trajectory,
}


@pytest.mark.parametrize("damage", DAMAGE)
def test_a_damaged_run_entry_is_reported_removed_and_missed(tmp_path, damage):
    cache = RunCache(tmp_path)
    result = run_result()
    key, path = stored(cache, result=result)
    path.write_bytes(DAMAGE[damage](path.read_bytes(), result))
    assert_refused(cache, key, path)


def test_a_flipped_bit_anywhere_is_a_miss_or_the_same_run_never_a_traceback(tmp_path):
    cache = RunCache(tmp_path)
    result = run_result(n_steps=2)
    key, path = stored(cache, result=result)
    good = path.read_bytes()
    misses = 0
    for at in range(0, len(good), 5):  # every fifth byte, a different bit each time
        path.write_bytes(good[:at] + bytes([good[at] ^ (1 << at % 8)]) + good[at + 1:])
        hit = cache.get(key, NAME)
        if hit is None:
            misses += 1
            assert not path.exists()
        else:  # a bit of the archive's bookkeeping the data does not depend on
            assert_same(hit, result)
    assert misses == len(cache.unreadable) > len(good) // 10


def _rewritten(path: Path, **changes) -> None:
    """Rewrite the entry at `path` with `changes`, its checksum recomputed: a consistent entry
    that is still wrong."""
    write_entry(path, {**arrays_of(path), **changes})


def test_a_nan_inside_a_consistent_entry_fails_the_runners_own_check(tmp_path):
    cache = RunCache(tmp_path)
    result = run_result()
    key, path = stored(cache, result=result)
    trajectory = result.trajectory.copy()
    trajectory[2, 1] = np.nan
    _rewritten(path, trajectory=trajectory)
    assert_refused(cache, key, path, "trajectory() pose 2 is not finite")  # runner.run_one's words
    cache.unreadable.clear()
    key, path = stored(cache, result=result)
    means = result.pose_means.copy()
    means[4, 0] = np.inf
    _rewritten(path, pose_means=means)
    assert_refused(cache, key, path, "pose() mean is not finite")


def test_wrong_shapes_in_a_consistent_entry_are_refused(tmp_path):
    cache = RunCache(tmp_path)
    result = run_result()
    key, path = stored(cache, result=result)
    _rewritten(path, trajectory=result.trajectory[:-1])
    assert_refused(cache, key, path, "trajectory(): shape (6, 3), expected (7, 3)")
    cache.unreadable.clear()
    key, path = stored(cache, result=result)
    _rewritten(path, landmark_covs=np.zeros((3, 2)))
    assert_refused(cache, key, path, "landmark_covs has shape")
    for changes, words in (({"pose_steps": np.array([0, 3, 3])}, "pose_steps are not increasing"),
                           ({"final_covariances": np.zeros((6, 3, 3))}, "final_covariances has shape"),
                           ({"nis": np.full((7, 2), np.nan)}, "nis() is not finite")):
        cache.unreadable.clear()
        key, path = stored(cache, result=run_result(every=3))
        _rewritten(path, **changes)
        assert_refused(cache, key, path, words)


def test_another_seeds_or_estimators_entry_under_this_key_is_refused(tmp_path):
    cache = RunCache(tmp_path)
    key, path = stored(cache, STREAM, run_result(seconds=1.0))
    _, other_seed = stored(cache, "b" * 16, run_result(seconds=2.0))
    shutil.copy(other_seed, path)
    assert_refused(cache, key, path, "key is")
    # ... even with its key field forged to this one: its stream hash is not the one asked for;
    # nor is its estimator's name, its outlier policy, nor the code's fingerprint
    for field, value, said in (("stream_hash", "b" * 16, "stream_hash is 'bbbb"), ("name", "ckf", "name is 'ckf'"),
                               ("robust", "none", "robust is 'none'"), ("fingerprint", "0" * 64, "fingerprint is")):
        cache.unreadable.clear()
        key, path = stored(cache, STREAM)
        _rewritten(path, **{field: np.array(value)})
        assert_refused(cache, key, path, said)
    cache.unreadable.clear()
    key, path = stored(cache, STREAM)
    arrays = arrays_of(path)
    arrays["seconds"] = np.array(99.0)
    np.savez(path, **arrays, checksum=np.array("0" * 64))  # edited, checksum not updated
    assert_refused(cache, key, path, "checksum mismatch")


class Simulated:
    """A small data set as a `bench.core.jobs.Source` (no rendering)."""

    def dataset(self):
        return simulated(n_steps=20)


def test_run_all_recomputes_a_damaged_entry_and_rewrites_it(tmp_path):
    first = run_all([Simulated()], [NAME], cache=RunCache(tmp_path), workers=1)
    (path,) = tmp_path.glob("*.npz")
    path.write_bytes(path.read_bytes()[:-100])
    cache = RunCache(tmp_path)
    again = run_all([Simulated()], [NAME], cache=cache, workers=1)  # no traceback
    assert (again.computed, again.cached) == (1, 0)
    (note,) = again.cache_notes
    assert path.name in note and "BadZipFile" in note
    np.testing.assert_array_equal(again.benchmarks[0].results[0].trajectory, first.benchmarks[0].results[0].trajectory)
    third = run_all([Simulated()], [NAME], cache=RunCache(tmp_path), workers=1)
    assert (third.computed, third.cached, third.cache_notes) == (0, 1, ())


# -- the stream cache ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def route():
    scenario = Scenario(max_steps=6, cache_dir=None)
    truth = scenario.route.truth
    return scenario.world, truth, true_odometry(truth), scenario.stream_config


def _build(route, cache_dir: Path):
    return build_stream(*route, cache_dir=cache_dir, quiet=True, workers=1)


def _same_stream(a, b) -> None:
    assert a.config_hash == b.config_hash
    np.testing.assert_array_equal(a.counts, b.counts)
    assert a.observations == b.observations


def _nan_xy(path: Path) -> None:
    arrays = arrays_of(path)
    arrays["xy"] = arrays["xy"].copy()
    arrays["xy"][0, 0] = np.nan
    write_entry(path, arrays)


def _other_configuration(path: Path) -> None:
    write_entry(path, {**arrays_of(path), "config_hash": np.array("f" * 64)})


def _older_layout(path: Path) -> None:  # what frontend-10's cache wrote: no checksum, no key
    arrays = arrays_of(path)
    np.savez(path, **{k: arrays[k] for k in ("step", "landmark", "xy", "cov", "counts", "config_hash")})


STREAM_DAMAGE = {
    "empty": (lambda path: path.write_bytes(b""), "an empty file"),
    "truncated": (lambda path: path.write_bytes(path.read_bytes()[:-40]), "BadZipFile"),
    "a NaN (checksum consistent)": (_nan_xy, "non-finite"),
    "another configuration's": (_other_configuration, "config_hash is 'ffff"),
    "an older layout": (_older_layout, "no checksum"),
}


@pytest.mark.parametrize("damage", STREAM_DAMAGE)
def test_a_damaged_stream_entry_is_reported_removed_and_rebuilt(route, tmp_path, capsys, damage):
    fresh = _build(route, tmp_path)
    (path,) = tmp_path.glob("*.npz")
    spoil, words = STREAM_DAMAGE[damage]
    spoil(path)
    capsys.readouterr()
    rebuilt = _build(route, tmp_path)  # no DataError: healed
    err = capsys.readouterr().err
    assert not rebuilt.cached and str(path) in err and words in err and "removed" in err, err
    _same_stream(rebuilt, fresh)
    again = _build(route, tmp_path)
    assert again.cached
    _same_stream(again, fresh)
    assert capsys.readouterr().err == ""


def test_a_stream_entry_describes_itself(route, tmp_path):
    stream = _build(route, tmp_path)
    (path,) = tmp_path.glob("*.npz")
    with np.load(path, allow_pickle=False) as z:
        assert str(z["key"]) == path.stem == stream.config_hash[:32]
        assert str(z["config_hash"]) == stream.config_hash and str(z["code_version"]) == CODE_VERSION
        assert len(str(z["checksum"])) == 64


# -- concurrent writers and a reader ------------------------------------------------------------
ROUNDS = 150
OBSERVATIONS = tuple(tuple(Observation(10 * t + j, np.array([1.0 + j, -0.5 * t]), np.eye(2) * 0.01) for j in range(4))
                     for t in range(40))
COUNTS = np.array([[4, 4, 0, 0]] * 40, dtype=np.int64)
FEATURES_OF_OBSERVATIONS = np.zeros((4 * 40, len(FEATURES)))


def _run_writer(directory: Path, seconds: float, rounds: int = ROUNDS) -> int:
    cache = RunCache(directory)
    key = cache.key(NAME, STREAM, str(DEFAULT))
    result = run_result(n_steps=3000, seconds=seconds)
    for _ in range(rounds):
        cache.put(key, result)
    return 0


def _run_reader(directory: Path) -> int:
    cache = RunCache(directory)
    key = cache.key(NAME, STREAM, str(DEFAULT))
    failed = sum(cache.get(key, NAME) is None for _ in range(2 * ROUNDS))
    return failed + len(cache.unreadable)


def _stream_writer(directory: Path, seconds: float, rounds: int = ROUNDS) -> int:
    counts = COUNTS.copy()
    counts[:, 2] = int(seconds)  # the writers' entries differ (in their clutter counts)
    for _ in range(rounds):
        save_stream(directory / "stream.npz", OBSERVATIONS, counts, FEATURES_OF_OBSERVATIONS, "c" * 64, CODE_VERSION)
    return 0


def _stream_reader(directory: Path) -> int:
    notes: list[str] = []
    failed = sum(load_stream(directory / "stream.npz", "c" * 64, len(COUNTS), CODE_VERSION, notes) is None
                 for _ in range(2 * ROUNDS))
    return failed + len(notes)


def _exit_with(function, *args) -> None:
    """Run `function` in this child process and exit with what it returns (a count, capped)."""
    os._exit(min(function(*args), 255))


@pytest.mark.parametrize("writer, reader", [(_run_writer, _run_reader), (_stream_writer, _stream_reader)],
                         ids=["run cache", "stream cache"])
def test_two_writers_and_a_reader_of_one_key_never_fail_a_read(tmp_path, writer, reader):
    writer(tmp_path, 0.0, 1)  # the entry exists before the hammering starts
    context = multiprocessing.get_context("fork")
    processes = [context.Process(target=_exit_with, args=(writer, tmp_path, s)) for s in (1.0, 2.0)]
    processes.append(context.Process(target=_exit_with, args=(reader, tmp_path)))
    for p in processes:
        p.start()
    for p in processes:
        p.join(60)
    codes = [p.exitcode for p in processes]
    assert codes == [0, 0, 0], f"writers' and reader's exit codes (the reader's: its failed reads): {codes}"
    assert [p.name for p in tmp_path.iterdir()] == [next(tmp_path.glob("*.npz")).name]  # no temporary left


# -- writable places, checked before computing --------------------------------------------------
def _not_to_run(*args, **kwargs):
    raise AssertionError("computed before the output was checked")


@pytest.fixture
def blocker(tmp_path) -> Path:
    """A regular file: nothing can be written beneath it, not even by root."""
    path = tmp_path / "a-file"
    path.write_text("")
    return path


@pytest.fixture
def dlr_file(tmp_path) -> Path:
    path = tmp_path / "sim.txt"
    write_dlr(simulated(n_steps=5), path)
    return path


COMMANDS = {  # command line (OUT: the unwritable place, TMP: a writable one), the function that would compute
    "table2 --out": (["table2", "--out", "OUT", "--cache", "TMP"], "bench.cli.table2.run_table2"),
    "table2 --cache": (["table2", "--out", "TMP", "--cache", "OUT"], "bench.cli.table2.run_table2"),
    "sweep --out": (["sweep", "--out", "OUT", "--cache", "TMP"], "bench.cli.sweep.run_sweep"),
    "sweep --cache": (["sweep", "--out", "TMP", "--cache", "OUT"], "bench.cli.sweep.run_sweep"),
    "run --out": (["run", "--dataset", "DLR", "--estimator", "ekf", "--out", "OUT"], "bench.cli.run.run_estimators"),
    "export-dlr --out": (["export-dlr", "--out", "OUT", "--cache", "TMP"], "bench.frontend.scenario.Scenario.dataset"),
    "export-dlr --cache": (["export-dlr", "--out", "TMP", "--cache", "OUT"], "bench.frontend.scenario.Scenario.dataset"),
    "navigate --out": (["navigate", "--out", "OUT"], "bench.cli.navigate.navigate_all"),
    "calibrate --out": (["calibrate", "--out", "OUT"], "bench.cli.calibrate.calibrate"),
    "calibrate --cache": (["calibrate", "--out", "TMP", "--cache", "OUT"], "bench.cli.calibrate.calibrate"),
    "filters --out": (["filters", "--out", "OUT"], "bench.cli.filters.evaluate_highlights"),
    "perf --out": (["perf", "--out", "OUT"], "bench.cli.perf.run_perf"),
    "perf --scaling-only --out": (["perf", "--scaling-only", "--out", "OUT"], "bench.cli.perf.run_scaling"),
    "perf-recording --out": (["perf-recording", "--out", "OUT"], "bench.cli.perf_recording.measure_recording"),
    "perf-table2 --out": (["perf-table2", "--out", "OUT"], "bench.cli.perf_table2.run_perf_table2"),
    "planning --out": (["planning", "--out", "OUT"], "bench.cli.planning.run_planning"),
}


@pytest.mark.parametrize("case", COMMANDS)
def test_an_unwritable_place_is_one_line_before_anything_is_computed(monkeypatch, capsys, tmp_path, blocker, dlr_file,
                                                                     case):
    argv, compute = COMMANDS[case]
    monkeypatch.setattr(compute, _not_to_run)
    place = blocker / "sub"
    given = {"OUT": str(place), "TMP": str(tmp_path / "writable"), "DLR": f"dlr:{dlr_file}"}
    argv = [given.get(a, a) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    option = case.split()[-1]
    assert len(err.splitlines()) == 1 and str(place) in err and "cannot write" in err and option in err, err


def test_a_read_only_cache_directory_is_refused_before_computing(monkeypatch, capsys, tmp_path):
    """A directory the user may not write (root may write anywhere, so the refusal the file
    system would give is given by hand) is refused by --cache before anything runs."""
    import tempfile

    monkeypatch.setattr("bench.cli.table2.run_table2", _not_to_run)
    cache = tmp_path / "cache"
    (cache / "runs").mkdir(parents=True)
    real = tempfile.TemporaryFile

    def refused(*args, dir=None, **kwargs):
        if dir is not None and Path(dir).is_relative_to(cache):
            raise PermissionError(13, "Permission denied", str(dir))
        return real(*args, dir=dir, **kwargs)

    monkeypatch.setattr(tempfile, "TemporaryFile", refused)
    assert main(["table2", "--out", str(tmp_path / "out"), "--cache", str(cache)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--cache" in err and "Permission denied" in err, err


def test_writable_places_pass_and_leave_nothing_behind(tmp_path):
    existing = tmp_path / "report.md"
    existing.write_text("kept")
    for path in (tmp_path, tmp_path / "new" / "deeper", existing, tmp_path / "new.md"):
        assert writable(path, "--out") == path
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.md"] and existing.read_text() == "kept"


def test_read_entry_of_an_absent_file_is_a_silent_miss(tmp_path):
    notes: list[str] = []
    assert read_entry(tmp_path / "none.npz", lambda arrays: arrays, notes) is None and notes == []


def test_an_entry_is_readable_as_the_umask_allows(tmp_path):
    """mkstemp makes files 0600; an entry gets the mode open() would give it."""
    old = os.umask(0o022)
    try:
        write_entry(tmp_path / "e.npz", {"x": np.arange(3)})
    finally:
        os.umask(old)
    assert (tmp_path / "e.npz").stat().st_mode & 0o777 == 0o644


def test_table2_names_a_damaged_run_entry_on_stderr(tmp_path, capsys):
    """The command line says which entry it found damaged, removed and ran again (not only
    table2.md)."""
    argv = ["table2", "--steps", "5", "--seeds", "1", "--estimator", "ekf", "--no-victoria", "--no-rerun",
            "--workers", "1", "--cache", str(tmp_path / "cache"), "--out", str(tmp_path / "out")]
    assert main(argv) == 0
    (entry,) = (tmp_path / "cache" / "runs").glob("*.npz")
    entry.write_bytes(b"")
    capsys.readouterr()
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert f"run cache: {entry}: ValueError: an empty file; removed, it is made again" in err, err
