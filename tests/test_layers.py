"""The layout's rules hold: the import contracts of pyproject.toml (bench/'s floors point down,
the four libraries never import bench nor each other, no cycles at any depth, imports inside
functions included), checked by import-linter as CI checks them."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def lint_imports(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("lint-imports")
    return subprocess.run([str(exe), *args], cwd=cwd, capture_output=True, text=True, timeout=300)


def test_every_import_contract_is_kept():
    done = lint_imports()
    assert done.returncode == 0, done.stdout + done.stderr
    assert "4 kept, 0 broken" in done.stdout, done.stdout


def test_an_import_up_a_floor_breaks_the_contract(tmp_path):
    """The same contracts on a copy of the tree with one upward import added: reported broken,
    naming the import (the check can fail)."""
    import shutil

    for name in ("associators", "bench", "estimators", "filters", "planners"):
        shutil.copytree(ROOT / name, tmp_path / name, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    runner = tmp_path / "bench" / "core" / "runner.py"
    runner.write_text(runner.read_text() + "\n\ndef _up():\n    from bench.cli import main  # noqa: F401\n")
    done = lint_imports(cwd=tmp_path)
    assert done.returncode != 0
    assert "bench.core.runner -> bench.cli.main" in done.stdout, done.stdout
