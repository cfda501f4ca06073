"""A cache of estimator runs. A run is a pure function of what the estimator sees (the data set's
stream hash) and of the code that runs it, so a second `table2` or `sweep` reads the runs it has
already made instead of repeating minutes of identical arithmetic; `--recompute` runs them again.

Key: SHA-256 of the stream hash, the estimator's registry name and its code fingerprint: every
source file of the package that defines it (a plug-in's own package), of `estimators/` and of
the runner and the feeding loop (`FEEDING_MODULES`, found by module), and the versions of Python, numpy and gtsam and the machine type. Any edit to that
code, another stream, another version: another key. Only registry names are cached (a factory
handed in from Python has no fingerprint) and only successful runs (a failure is run again, so
a transient error cannot stick). Entries are .npz files read without pickle; an unreadable one
is a miss, reported, and rewritten by the run that replaces it.
"""

from __future__ import annotations

import hashlib
import importlib.util
import platform
import sys
from functools import lru_cache
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np

from bench.core.runner import RunResult
from estimators.registry import target

DEFAULT_RUN_CACHE = Path(".cache") / "runs"
FORMAT = "runs-1"  # bump when the entry layout changes
SOURCE_SUFFIXES = (".py", ".so", ".pyd")
# The harness's modules that feed a data set to an estimator and record what it returns: the
# runner and the data set's feeding loop (found by module, wherever the files lie).
FEEDING_MODULES = ("bench.core.runner", "bench.core.dataset")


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
def code_fingerprint(name: str) -> str:
    """The fingerprint of the code that runs registry estimator `name` (see the module docstring)."""
    h = hashlib.sha256(FORMAT.encode())
    module = target(name).partition(":")[0]
    files = dict.fromkeys(_package_files(module) + _package_files("estimators")
                          + [p for m in FEEDING_MODULES for p in _module_file(m)])
    for path in files:
        h.update(path.name.encode())
        h.update(path.read_bytes())
    for item in (target(name), sys.version, platform.machine(), np.__version__, _version("gtsam")):
        h.update(item.encode())
    return h.hexdigest()


class RunCache:
    """Successful runs on disk under `directory` (None: a cache that never hits nor stores);
    read False stores runs but never reads them (a forced re-run that refreshes the entries)."""

    def __init__(self, directory: Path | str | None = DEFAULT_RUN_CACHE, read: bool = True) -> None:
        self.directory = None if directory is None else Path(directory)
        self.read = read
        self.unreadable: list[str] = []

    def key(self, name: str, stream_hash: str) -> str | None:
        """The entry's key, or None where the run cannot be cached."""
        if self.directory is None:
            return None
        try:
            fingerprint = code_fingerprint(name)
        except (ImportError, KeyError, OSError):  # not a registry name, or no readable source
            return None
        return hashlib.sha256(f"{stream_hash}\0{name}\0{fingerprint}".encode()).hexdigest()[:32]

    def _path(self, key: str) -> Path:
        assert self.directory is not None
        return self.directory / f"{key}.npz"

    def get(self, key: str | None, name: str) -> RunResult | None:
        """The stored run, or None (absent, or unreadable: recorded in `unreadable`)."""
        if key is None or not self.read or not self._path(key).is_file():
            return None
        try:
            return _read(self._path(key), name)
        except (OSError, KeyError, ValueError) as exc:
            self.unreadable.append(f"{self._path(key)}: {exc}")
            return None

    def put(self, key: str | None, result: RunResult) -> None:
        if key is None or not result.ok:
            return
        path = self._path(key)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.stem + ".tmp.npz")
        ids = sorted(result.landmarks)
        recorded = result.pose_means is not None
        with open(tmp, "wb") as f:
            np.savez(
                f,
                name=np.array(result.name),
                seconds=np.array(result.seconds),
                n_steps=np.array(result.n_steps),
                trajectory=result.trajectory,
                landmark_ids=np.array(ids, dtype=np.int64),
                landmark_means=np.array([result.landmarks[i][0] for i in ids], float).reshape(-1, 2),
                landmark_covs=np.array([result.landmarks[i][1] for i in ids], float).reshape(-1, 2, 2),
                recorded=np.array(recorded),
                pose_means=result.pose_means if recorded else np.zeros((0, 3)),
                pose_covariances=result.pose_covariances if recorded else np.zeros((0, 3, 3)),
            )
        tmp.replace(path)


def _read(path: Path, name: str) -> RunResult:
    with np.load(path, allow_pickle=False) as z:
        stored = str(z["name"])
        if stored != name:
            raise ValueError(f"entry is {stored!r}'s run, not {name!r}'s")
        n_steps = int(z["n_steps"])
        trajectory = z["trajectory"]
        if trajectory.shape != (n_steps + 1, 3):
            raise ValueError(f"trajectory has shape {trajectory.shape}, expected ({n_steps + 1}, 3)")
        landmarks = {int(i): (m, c) for i, m, c in zip(z["landmark_ids"], z["landmark_means"], z["landmark_covs"])}
        recorded = bool(z["recorded"])
        return RunResult(name, None, trajectory, landmarks, z["pose_means"] if recorded else None,
                         z["pose_covariances"] if recorded else None, float(z["seconds"]), n_steps)
