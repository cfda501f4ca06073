"""Install the throwaway plug-in package (tests/plugin_fixture) into a temporary directory and
run Python with it importable, as a user's environment would have it after `pip install`.

Reusable by any test module: `from plugin_support import run_with_plugin` and ask for the
`plugin_site` fixture (tests/conftest.py: the directory to put on PYTHONPATH).
`install_misbehaving(workdir)` installs, beside it, estimators that hang, exit or raise
KeyboardInterrupt, and `worker_processes` / `gone` follow the worker processes of a command
(the tests of time limits, signals and exits).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path

import pytest

FIXTURE = Path(__file__).resolve().parent / "plugin_fixture"
REPO = Path(__file__).resolve().parents[1]
PLUGIN_NAME = "dead-reckoning"
ENTRY_POINTS = '[project.entry-points."vslam_bench.estimators"]'

# A module of estimators that misbehave in their update of step 3 (dead reckoning until then),
# and one that is slow.
MISBEHAVING = {"vsb_misbehaving": '''
import sys
import time

from vsb_plugin_demo import DeadReckoning


class Misbehaving(DeadReckoning):
    def update(self, observations):
        if len(self._path) == 4:  # step 3
            self.misbehave()
        super().update(observations)


class Hangs(Misbehaving):
    def misbehave(self):
        while True:
            time.sleep(3600)


class Exits(Misbehaving):
    def misbehave(self):
        sys.exit(3)


class Interrupts(Misbehaving):
    def misbehave(self):
        raise KeyboardInterrupt


class Slow(DeadReckoning):
    """Dead reckoning at a twentieth of a second a step: runs long enough to be interrupted."""

    def update(self, observations):
        time.sleep(0.05)
        super().update(observations)
'''}
MISBEHAVING_ESTIMATORS = {"hangs": "vsb_misbehaving:Hangs", "exits": "vsb_misbehaving:Exits",
                          "interrupts": "vsb_misbehaving:Interrupts", "slow": "vsb_misbehaving:Slow"}


def install_plugin(workdir: Path, modules: Mapping[str, str] | None = None,
                   estimators: Mapping[str, str] | None = None) -> Path:
    """pip-install a copy of the fixture package into workdir/site, with `modules` (name ->
    source) added to it and `estimators` (entry-point name -> "module:attribute") to its entry
    points; return that directory."""
    source, site = workdir / "source", workdir / "site"
    shutil.copytree(FIXTURE, source, ignore=shutil.ignore_patterns("__pycache__"))
    for name, text in (modules or {}).items():
        (source / f"{name}.py").write_text(text)
    if estimators:
        pyproject = source / "pyproject.toml"
        text = pyproject.read_text()
        tables = [line for line in text.splitlines() if line.startswith("[")]
        assert tables[-1] == ENTRY_POINTS, f"{pyproject}: the entry points must stay its last table"
        pyproject.write_text(text + "".join(f'{name} = "{target}"\n' for name, target in estimators.items()))
    command = [sys.executable, "-m", "pip", "install", "--quiet", "--disable-pip-version-check",
               "--no-deps", "--no-build-isolation", "--no-index", "--target", str(site), str(source)]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        pytest.fail(f"installing the plug-in fixture failed:\n{' '.join(command)}\n{done.stdout}{done.stderr}")
    return site


def run_with_plugin(site: Path, *args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    """Run `python *args` from the repository root with the installed plug-in importable."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(site), env.get("PYTHONPATH")) if p)
    return subprocess.run([sys.executable, *args], cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout)


def install_misbehaving(workdir: Path) -> Path:
    """The fixture package with the misbehaving estimators (MISBEHAVING_ESTIMATORS) installed
    into workdir/site; return that directory."""
    return install_plugin(workdir, MISBEHAVING, MISBEHAVING_ESTIMATORS)


def worker_processes(pid: int) -> list:
    """The live worker processes (multiprocessing's spawned children, its resource tracker
    aside) under process `pid`, as psutil.Process objects."""
    import psutil  # rerun-sdk's dependency: imported here, for the tests that follow processes

    found = []
    for child in psutil.Process(pid).children(recursive=True):
        try:
            if "spawn_main" in " ".join(child.cmdline()) and not gone(child):
                found.append(child)
        except psutil.NoSuchProcess:
            pass
    return found


def gone(process) -> bool:
    """Whether the psutil.Process `process` has ended (a zombie has: it only awaits its reaping)."""
    import psutil

    try:
        return process.status() == psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return True
