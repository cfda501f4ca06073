"""The one-line description of the machine that every results file carries."""

from __future__ import annotations

import os
import platform
from importlib.metadata import PackageNotFoundError, version

import numpy as np


def _version(package: str) -> str:
    try:
        return version(package)
    except PackageNotFoundError:
        return "not installed"


def machine_line() -> str:
    """Platform, processor, CPU count and the versions that move numbers."""
    return (
        f"{platform.platform()}, {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs "
        f"(shared), Python {platform.python_version()}, numpy {np.__version__}, gtsam {_version('gtsam')}, "
        f"opencv {_version('opencv-python-headless')}"
    )
