"""Install the throwaway plug-in package (tests/plugin_fixture) into a temporary directory and
run Python with it importable, as a user's environment would have it after `pip install`.

Reusable by any test module: `from plugin_support import run_with_plugin` and ask for the
`plugin_site` fixture (tests/conftest.py: the directory to put on PYTHONPATH).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

FIXTURE = Path(__file__).resolve().parent / "plugin_fixture"
REPO = Path(__file__).resolve().parents[1]
PLUGIN_NAME = "dead-reckoning"


def install_plugin(workdir: Path) -> Path:
    """pip-install a copy of the fixture package into workdir/site; return that directory."""
    source, site = workdir / "source", workdir / "site"
    shutil.copytree(FIXTURE, source, ignore=shutil.ignore_patterns("__pycache__"))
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
