"""Shared test fixtures: where the read-only shared data lives (../shared beside the repo) and the
installed test plug-in."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from plugin_support import REPO, install_plugin

from bench.frontend.scenario import Scenario

SHARED = REPO.parent / "shared"

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("RERUN_ANALYTICS", "0")


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """../shared/data, as laid beside the checkout for the developers and for CI."""
    path = SHARED / "data"
    if not path.is_dir():
        pytest.fail(f"shared data not found at {path}: the repository must sit beside shared/")
    return path


@pytest.fixture(scope="session")
def plugin_site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A directory holding the installed plug-in package (put it on PYTHONPATH)."""
    return install_plugin(tmp_path_factory.mktemp("plugin"))


def stream_cache(directory: Path, steps: int) -> Path:
    """`directory` made a --cache holding the simulated building's first `steps` steps as observation
    streams, filter on and off, so that table2 and sweep on `--steps steps` start from them."""
    for use_filter in (True, False):
        Scenario(max_steps=steps, use_filter=use_filter, cache_dir=directory / "streams").stream(quiet=True)
    return directory


@pytest.fixture(scope="session")
def sim_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small simulated DLR file with its truth (`test_runner.simulated`, 40 steps), read-only."""
    from bench.data.dlr import write_dlr
    from test_runner import simulated

    path = tmp_path_factory.mktemp("sim") / "sim.txt"
    write_dlr(simulated(n_steps=40), path)
    return path
