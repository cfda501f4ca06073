"""The one-line description of the machine that every results file carries."""

from __future__ import annotations

import os
import platform
from collections.abc import Sequence
from importlib.metadata import PackageNotFoundError, version

import numpy as np


def package(name: str, label: str | None = None) -> str:
    """`label version` of the installed distribution `name` (label: the name), or `label not installed`."""
    label = label or name
    try:
        return f"{label} {version(name)}"
    except PackageNotFoundError:
        return f"{label} not installed"


def usable_cpus() -> str:
    """How many CPUs this process may run on (fewer than the machine's under an affinity mask)."""
    return f"{len(os.sched_getaffinity(0))} CPUs usable by this process"


def machine_line(extra: Sequence[str] = ()) -> str:
    """Platform, processor, CPU count and the versions that move numbers, then any `extra` facts
    (e.g. `package("rerun-sdk")`, `usable_cpus()`) a results file needs beside them."""
    facts = [
        platform.platform(),
        platform.processor() or platform.machine(),
        f"{os.cpu_count()} CPUs (shared)",
        f"Python {platform.python_version()}",
        f"numpy {np.__version__}",
        package("gtsam"),
        package("opencv-python-headless", "opencv"),
        *extra,
    ]
    return ", ".join(facts)
