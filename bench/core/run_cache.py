"""A cache of estimator runs. A run is a pure function of what the estimator sees (the data set's
stream hash) and of the code that runs it, so a second `table2` or `sweep` reads the runs it has
already made instead of repeating minutes of identical arithmetic; `--recompute` runs them again.

Key: SHA-256 of the stream hash, the estimator's registry name, the outlier policy it ran under
(`bench.core.runner.policy_of`: "ignored" for one that ignores policies, so one run serves them
all) and its code fingerprint: every source file of the package that defines it (a plug-in's
own package), of `estimators/` and of the runner and the feeding loop (`FEEDING_MODULES`, found
by module), and the versions of Python, numpy and gtsam and the machine type. A registry
estimator fed through the association stage with a registry associator
(`bench.core.association.Fed`, name ESTIMATOR+ASSOCIATOR) adds the associator's package, the
`associators/` library and the stage (`ASSOCIATING_MODULES`) to its fingerprint, and its entry
holds the run's association score and pairs. Any edit to that code, another stream, another
version: another key. Only registry names are cached (a factory handed in from Python has no
fingerprint) and only successful runs (a failure is run again, so a transient error cannot
stick).

Entries are .npz files read without pickle that describe themselves: the key, the stream hash,
the code fingerprint, the estimator's name, its policy and a SHA-256 of every array. A read verifies all of
them and passes the run through the runner's own output check (`output_problem`), so a damaged
entry (truncated, empty, a flipped bit, a NaN) or a wrong one (another key's or another seed's,
copied here) is never a hit: it is reported (`RunCache.unreadable`), removed, and the run made
again replaces it. An entry is written to a temporary file of its own beside it and renamed into
place (`os.replace`), so readers and concurrent writers of one key only ever see whole entries.
`bench.core.entries` is that machinery, shared with the observation-stream cache.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import platform
import sys
from dataclasses import dataclass
from functools import lru_cache
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np

from bench.core.entries import Arrays, expect, read_entry, shaped, write_entry
from bench.core.runner import RunResult, output_problem
from associators.registry import target as associator_target
from estimators.registry import target

DEFAULT_RUN_CACHE = Path(".cache") / "runs"
FORMAT = "runs-5"  # bump when the entry layout changes
SOURCE_SUFFIXES = (".py", ".so", ".pyd")
# The harness's modules that feed a data set to an estimator and record what it returns: the
# runner and the data set's feeding loop (found by module, wherever the files lie).
FEEDING_MODULES = ("bench.core.runner", "bench.core.dataset")
# ... and for an estimator fed through the association stage, the stage itself
ASSOCIATING_MODULES = ("bench.core.association",)


def _package_files(module: str) -> list[Path]:
    """The source files of the top-level package holding `module` (or the module's own file)."""
    spec = importlib.util.find_spec(module.split(".")[0])
    if spec is None:
        raise ImportError(f"no module {module!r}")
    if spec.submodule_search_locations:
        return sorted(p for root in spec.submodule_search_locations for p in Path(root).rglob("*")
                      if p.suffix in SOURCE_SUFFIXES and "__pycache__" not in p.parts)
    return [Path(spec.origin)] if spec.origin else []


def _module_file(module: str) -> list[Path]:
    """The source file of `module` itself."""
    spec = importlib.util.find_spec(module)
    if spec is None or spec.origin is None:
        raise ImportError(f"no source for module {module!r}")
    return [Path(spec.origin)]


def _version(distribution: str) -> str:
    try:
        return version(distribution)
    except PackageNotFoundError:
        return "absent"


@lru_cache(maxsize=None)
def code_fingerprint(name: str, associator: str | None = None) -> str:
    """The fingerprint of the code that runs registry estimator `name`, fed through the
    association stage with registry associator `associator` if one is given (see the module
    docstring)."""
    h = hashlib.sha256(FORMAT.encode())
    targets = [target(name)]
    files = _package_files(targets[0].partition(":")[0]) + _package_files("estimators")
    files += [p for m in FEEDING_MODULES for p in _module_file(m)]
    if associator is not None:
        targets.append(associator_target(associator))
        files += _package_files(targets[1].partition(":")[0]) + _package_files("associators")
        files += [p for m in ASSOCIATING_MODULES for p in _module_file(m)]
    for path in dict.fromkeys(files):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    for item in (*targets, sys.version, platform.machine(), np.__version__, _version("gtsam")):
        h.update(item.encode())
    return h.hexdigest()


@dataclass(frozen=True)
class Identity:
    """What a run-cache entry holds the run of: the estimator, the stream it saw, the outlier
    policy it ran under and the fingerprint of its code; `key` is their digest (the entry's file
    name)."""

    name: str
    stream_hash: str
    robust: str
    fingerprint: str

    @property
    def key(self) -> str:
        parts = (self.stream_hash, self.name, self.robust, self.fingerprint)
        return hashlib.sha256("\0".join(parts).encode()).hexdigest()[:32]


class RunCache:
    """Successful runs on disk under `directory` (None: a cache that never hits nor stores);
    read False stores runs but never reads them (a forced re-run that refreshes the entries).
    `unreadable` lists the entries found damaged or wrong (each removed and run again). Keys
    come from `key`, which remembers what each was made of, so an entry can be checked against
    it (get) and describe itself (put)."""

    def __init__(self, directory: Path | str | None = DEFAULT_RUN_CACHE, read: bool = True) -> None:
        self.directory = None if directory is None else Path(directory)
        self.read = read
        self.unreadable: list[str] = []
        self._asked: dict[str, Identity] = {}

    def key(self, name: str, stream_hash: str, robust: str, estimator: str | None = None,
            associator: str | None = None) -> str | None:
        """The entry's key for `name`'s run on `stream_hash` under the policy spelled `robust`,
        or None where the run cannot be cached; `name` is registry estimator `estimator` fed
        through the association stage with registry associator `associator` when those are
        given (`bench.core.association.Fed`)."""
        if self.directory is None:
            return None
        try:
            identity = Identity(name, stream_hash, robust, code_fingerprint(estimator or name, associator))
        except (ImportError, KeyError, OSError):  # not a registry name, or no readable source
            return None
        self._asked[identity.key] = identity
        return identity.key

    def _path(self, key: str) -> Path:
        assert self.directory is not None
        return self.directory / f"{key}.npz"

    def get(self, key: str | None, name: str) -> RunResult | None:
        """The stored run of `name` under `key`, or None: absent, or damaged or not the run the
        key was made for (then recorded in `unreadable` and removed)."""
        if key is None or not self.read:
            return None
        identity = self._asked[key]
        return read_entry(self._path(key), lambda arrays: _run_of(arrays, identity, name), self.unreadable)

    def put(self, key: str | None, result: RunResult) -> None:
        """Store a successful run under `key`, with what it is the run of (see the module docstring)."""
        if key is None or not result.ok:
            return
        identity = self._asked[key]
        try:
            score = json.dumps(result.association or {}, default=_plain_number)  # in its order
        except (TypeError, ValueError):  # a score an entry cannot hold: the run is not kept
            return
        ids = sorted(result.landmarks)
        recorded = result.pose_means is not None
        write_entry(self._path(key), {
            "format": np.array(FORMAT),
            "key": np.array(key),
            "name": np.array(identity.name),
            "stream_hash": np.array(identity.stream_hash),
            "robust": np.array(identity.robust),
            "fingerprint": np.array(identity.fingerprint),
            "seconds": np.array(result.seconds),
            "n_steps": np.array(result.n_steps),
            "trajectory": result.trajectory,
            "landmark_ids": np.array(ids, dtype=np.int64),
            "landmark_means": np.array([result.landmarks[i][0] for i in ids], float).reshape(-1, 2),
            "landmark_covs": np.array([result.landmarks[i][1] for i in ids], float).reshape(-1, 2, 2),
            "recorded": np.array(recorded),
            "pose_steps": result.recorded_steps if recorded else np.zeros(0, np.int64),
            "pose_means": result.pose_means if recorded else np.zeros((0, 3)),
            "pose_covariances": result.pose_covariances if recorded else np.zeros((0, 3, 3)),
            **_optional("final_covariances", result.final_covariances, (0, 3, 3)),
            **_optional("nis", result.nis, (0, 2)),
            **_optional("association_links", result.association_links, (0, 6)),
            "has_association": np.array(result.association is not None),
            "association": np.array(score),
        })


def _plain_number(value):
    """A numpy number as the Python number JSON writes (json.dumps' `default`)."""
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not a number")


def _optional(field: str, value: np.ndarray | None, empty: tuple[int, ...]) -> dict[str, np.ndarray]:
    """An optional array of a run and whether it is there (`has_<field>`)."""
    return {f"has_{field}": np.array(value is not None), field: np.zeros(empty) if value is None else value}


def _read_optional(z: Arrays, field: str, shape: tuple[int, ...]) -> np.ndarray | None:
    return shaped(z, field, shape) if bool(shaped(z, f"has_{field}", ())) else None


def _association_of(z: Arrays) -> dict[str, float | int | None] | None:
    """The stored association score (`Scoring.summary`), or None for a run not fed through the
    association stage (else ValueError saying what is wrong)."""
    if not bool(shaped(z, "has_association", ())):
        return None
    try:
        score = json.loads(str(shaped(z, "association", ())))
    except json.JSONDecodeError as exc:
        raise ValueError(f"association is not JSON ({exc})") from None
    if not isinstance(score, dict) or not all(
            isinstance(k, str) and (v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)))
            for k, v in score.items()):
        raise ValueError("association is not a score (names to numbers)")
    return score


def _run_of(z: Arrays, identity: Identity, name: str) -> RunResult:
    """The run in a verified entry, checked to be `name`'s run under `identity` and to pass the
    runner's output check (else ValueError saying what is wrong)."""
    for field, wanted in (("format", FORMAT), ("key", identity.key), ("name", name),
                          ("stream_hash", identity.stream_hash), ("robust", identity.robust),
                          ("fingerprint", identity.fingerprint)):
        expect(z, field, wanted)
    n_steps = int(shaped(z, "n_steps", ()))
    ids = shaped(z, "landmark_ids", (-1,))
    means, covs = shaped(z, "landmark_means", (len(ids), 2)), shaped(z, "landmark_covs", (len(ids), 2, 2))
    landmarks = {int(i): (m, c) for i, m, c in zip(ids, means, covs)}
    if len(landmarks) != len(ids):
        raise ValueError("landmark_ids repeat an id")
    recorded = bool(shaped(z, "recorded", ()))
    steps = shaped(z, "pose_steps", (-1,)).astype(np.int64)
    if recorded and (steps.size == 0 or np.any(np.diff(steps) <= 0) or steps[0] < 0 or steps[-1] > n_steps):
        raise ValueError(f"pose_steps are not increasing steps of 0..{n_steps}")
    n_recorded = steps.size if recorded else 0
    pose_means, pose_covariances = shaped(z, "pose_means", (n_recorded, 3)), shaped(z, "pose_covariances", (n_recorded, 3, 3))
    every_step = n_recorded == n_steps + 1
    result = RunResult(name, None, z["trajectory"], landmarks, pose_means if recorded else None,
                       pose_covariances if recorded else None, float(shaped(z, "seconds", ())), n_steps,
                       identity.robust, None if every_step or not recorded else steps,
                       _read_optional(z, "final_covariances", (n_steps + 1, 3, 3)),
                       _read_optional(z, "nis", (n_steps + 1, 2)), _association_of(z),
                       _read_optional(z, "association_links", (-1, 6)))
    problem = output_problem(result)
    if problem is not None:
        raise ValueError(f"the stored run fails the runner's check: {problem}")
    return result
