"""The README describes the tree and the commands that exist: every floor of bench/ and every
module in it is named in "What is inside", and every command is in the commands table (and
every `vslam-bench X` the README names exists)."""

from __future__ import annotations

import re
from pathlib import Path

from bench.cli.main import COMMANDS

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _tree() -> dict[str, str]:
    """The "What is inside" block: each bench/ folder and the text that describes it."""
    block = README.split("## What is inside", 1)[1].split("```", 2)[1]
    folders: dict[str, str] = {}
    current = None
    for line in block.splitlines():
        m = re.match(r"^  (\w+)/\s", line)
        if m:
            current = m.group(1)
            folders[current] = ""
        elif re.match(r"^\S", line):
            current = None
        if current is not None:
            folders[current] += " " + line
    return folders


def test_every_floor_and_module_of_bench_is_in_the_tree():
    folders = _tree()
    real = sorted(p.name for p in (ROOT / "bench").iterdir() if p.is_dir() and (p / "__init__.py").is_file())
    assert sorted(folders) == real
    for folder in real:
        words = set(re.findall(r"\w+", folders[folder]))
        modules = sorted(p.stem for p in (ROOT / "bench" / folder).glob("*.py") if p.stem != "__init__")
        missing = [m for m in modules if m not in words]
        assert not missing, f"bench/{folder}/: {missing} not named in the README's tree"


def test_the_commands_table_lists_every_command_and_only_real_ones():
    named = set(re.findall(r"`vslam-bench ([a-z0-9-]+)", README))
    real = set(COMMANDS)
    assert real <= named, f"commands missing from the README: {sorted(real - named)}"
    assert named <= real, f"the README names commands that do not exist: {sorted(named - real)}"
    assert "python -m bench." not in README
