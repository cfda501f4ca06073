"""What the command says of itself (issue 11): every command's --help lists the options it really
takes (none hands its argv on to another parser behind a "rest" argument, so `filters`, `perf`
and `planning` show theirs), and `vslam-bench --version` prints the installed package's version."""

from __future__ import annotations

import argparse
import subprocess
import sys
from importlib.metadata import version

import pytest

from bench.cli.main import COMMANDS, build_parser, main


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    (sub,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(sub.choices)


@pytest.mark.parametrize("command", list(COMMANDS))
def test_help_lists_every_option_the_command_takes(command, capsys):
    parser = _subparsers()[command]
    assert not [a.dest for a in parser._actions if a.nargs in (argparse.REMAINDER, argparse.PARSER)], \
        f"{command} hands its arguments on unparsed: its --help cannot show them"
    with pytest.raises(SystemExit) as done:
        main([command, "--help"])
    assert done.value.code == 0
    text = capsys.readouterr().out
    assert text.startswith(f"usage: vslam-bench {command}")
    for action in parser._actions:
        for option in action.option_strings:
            assert option in text, f"{command} --help does not show {option}"


@pytest.mark.parametrize("command, options", [
    ("filters", ("--out", "--workers")),
    ("perf", ("--repeats", "--out", "--timeout", "--estimators", "--scaling-only")),
    ("planning", ("--pairs", "--random-grids", "--seed", "--out")),
])
def test_the_evaluation_commands_take_their_real_options(command, options):
    assert set(options) <= {o for a in _subparsers()[command]._actions for o in a.option_strings}


def test_version_prints_the_installed_version_and_exits_0():
    done = subprocess.run([sys.executable, "-m", "bench", "--version"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout == f"vslam-bench {version('vslam-bench')}\n"


def test_version_is_in_the_top_level_help(capsys):
    with pytest.raises(SystemExit) as done:
        main(["--help"])
    assert done.value.code == 0 and "--version" in capsys.readouterr().out
