"""Experiments as grids in a file: `vslam-bench sweep --grid GRID.toml` runs every combination of
the axes the file names, so that a study is a file to keep and share rather than a command line.

    [grid]
    datasets = ["building", "victoria-park"]   # "building" (simulated) or a loader spec
    estimators = ["ekf", "isam2[relinearize_skip=1]"]   # names or configurations
    seeds = 3                                  # Monte Carlo seeds of the building
    lights = [0.5, 1.0]                        # the building's light levels
    filter = [true, false]                     # the light filter on, off
    robust = ["huber:3", "none"]               # outlier policies

Every key but `estimators` may be left out (datasets: the building; seeds 2; lights 1; filter
on; robust the default policy). The building's axes multiply; a data set read from a file runs
once per policy. `read_grid` checks everything before anything runs and names the file, the line
and the key of what is wrong (`GridError`); `bench.experiments.sweep.run_sweep` runs it.
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

from bench.core.errors import ConfigError
from bench.data import DATASETS
from bench.experiments.sweep import BUILDING
from estimators import registry
from estimators.configuration import ConfigurationError
from estimators.robust import DEFAULT, Robust

TABLE = "grid"
KEYS = ("datasets", "estimators", "seeds", "lights", "filter", "robust")


class GridError(ConfigError):
    """A grid file that cannot be run: the message names the file, the line and the key."""


@dataclass(frozen=True)
class Grid:
    """The axes of a grid (validated): the data sets, the estimators (as shown and stored), the
    building's seeds, lights and filter settings, and the outlier policies."""

    datasets: tuple[str, ...]
    estimators: tuple[str, ...]
    seeds: int
    lights: tuple[float, ...]
    filters: tuple[bool, ...]
    policies: tuple[Robust, ...]

    @property
    def files(self) -> tuple[str, ...]:
        """The data sets read from files (every one but the building)."""
        return tuple(d for d in self.datasets if d != BUILDING)

    @property
    def building_lights(self) -> tuple[float, ...]:
        """The building's light levels, none when the grid leaves the building out."""
        return self.lights if BUILDING in self.datasets else ()


def _line(text: str, key: str) -> int:
    """The line of `key = ...` in the file's text (1-based; 1 if it is not found)."""
    for number, line in enumerate(text.splitlines(), start=1):
        if re.match(rf"\s*{re.escape(key)}\s*=", line):
            return number
    return 1


def read_grid(path: Path) -> Grid:
    """The grid in the TOML file `path`, checked (else GridError naming the file, line and key)."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise GridError(f"{path}: cannot read the grid file: {exc.strerror or exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise GridError(f"{path}: not TOML: {exc}") from None

    def fail(key: str, why: str) -> GridError:
        return GridError(f"{path}, line {_line(text, key)}, key {key!r}: {why}")

    if set(data) != {TABLE} or not isinstance(data[TABLE], dict):
        raise GridError(f"{path}, line 1: expected one table [{TABLE}] holding the axes, found "
                        f"{', '.join(repr(k) for k in data) or 'nothing'}")
    grid = data[TABLE]
    unknown = [k for k in grid if k not in KEYS]
    if unknown:
        raise fail(unknown[0], f"not an axis; the axes are {', '.join(KEYS)}")

    def listed(key: str, kind: type | tuple[type, ...], default: list) -> list:
        value = grid.get(key, default)
        if not isinstance(value, list) or not value or not all(
                isinstance(v, kind) and not (kind is not bool and isinstance(v, bool)) for v in value):
            names = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
            raise fail(key, f"expected a non-empty list of {names}, got {value!r}")
        return value

    if "estimators" not in grid:
        raise GridError(f"{path}, line 1: the [{TABLE}] table needs `estimators = [...]`")
    estimators = []
    for name in listed("estimators", str, []):
        try:
            estimators.append(registry.configure(name))
        except (ConfigurationError, registry.UnknownEstimatorError, ImportError) as exc:
            raise fail("estimators", str(exc)) from None
    datasets = listed("datasets", str, [BUILDING])
    for d in datasets:
        kind, colon, file = d.partition(":")
        if d != BUILDING and kind + (":PATH" if colon else "") not in DATASETS:
            raise fail("datasets", f"{d!r} is neither {BUILDING!r} nor a data set ({', '.join(DATASETS)})")
        if colon and not Path(file).is_file():
            raise fail("datasets", f"{d!r}: no such file {file}")
    seeds = grid.get("seeds", 2)
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise fail("seeds", f"expected a positive integer, got {seeds!r}")
    lights = listed("lights", (int, float), [1.0])
    if any(v < 0 for v in lights):
        raise fail("lights", f"a light level is >= 0, got {lights!r}")
    filters = listed("filter", bool, [True])
    policies = []
    for spelling in listed("robust", str, [str(DEFAULT)]):
        try:
            policies.append(Robust.parse(spelling))
        except ValueError as exc:
            raise fail("robust", str(exc)) from None
    for key, values in (("estimators", estimators), ("datasets", datasets), ("lights", lights),
                        ("filter", filters), ("robust", [str(p) for p in policies])):
        if len(set(values)) != len(values):
            raise fail(key, f"a value is given twice: {values!r}")
    return Grid(tuple(datasets), tuple(estimators), seeds, tuple(float(v) for v in lights), tuple(filters),
                tuple(policies))
