"""The one error boundary: the project's own errors are one line and exit 2, anything else is a
bug and keeps its traceback (exit 3); failed estimators exit 1."""

from __future__ import annotations

import subprocess
import sys

import pytest

from bench.cli import main as cli
from bench.cli import run as run_command
from bench.core.errors import BenchError, ConfigError, DataError
from estimators.registry import UnknownEstimatorError


def _raising(exc: BaseException):
    def handler(args):
        raise exc

    return handler


@pytest.mark.parametrize("exc", [ConfigError("--light: must be >= 0"), DataError("bad field", path="f.txt", line=3),
                                 BenchError("a project error"), UnknownEstimatorError("unknown estimator 'x'"),
                                 FileNotFoundError(2, "No such file or directory", "missing.txt")])
def test_the_projects_own_errors_are_one_line_and_exit_2(exc, monkeypatch, capsys):
    monkeypatch.setattr(run_command, "run", _raising(exc))
    assert cli.main(["run"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("vslam-bench: error: ") and "Traceback" not in err
    assert str(exc.filename if isinstance(exc, OSError) else exc) in err


@pytest.mark.parametrize("exc", [ValueError("an internal check"), KeyError("k"), ZeroDivisionError("x"),
                                 OSError("no file named")])
def test_any_other_exception_is_a_bug_with_its_traceback(exc, monkeypatch, capsys):
    monkeypatch.setattr(run_command, "run", _raising(exc))
    assert cli.main(["run"]) == 3
    err = capsys.readouterr().err
    assert "Traceback (most recent call last)" in err and type(exc).__name__ in err
    assert "internal error (a bug, not your input)" in err


def test_a_missing_data_file_is_bad_input_from_the_real_command(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "bench", "run", "--dataset", f"dlr:{tmp_path / 'nope.txt'}",
                           "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and "nope.txt" in proc.stderr and proc.stderr.count("\n") == 1


def test_missing_highlight_images_are_bad_input_not_a_bug(monkeypatch, tmp_path, capsys):
    from bench.experiments import light_filter

    monkeypatch.setattr(light_filter, "HIGHLIGHTS", tmp_path)
    assert cli.main(["filters", "--out", str(tmp_path / "filters.md")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "animals.png" in err and "shared/data/highlights" in err
