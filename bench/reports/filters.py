"""`python -m bench.reports.filters` writes results/filters.md: the light filter on the
highlight test images (bench.experiments.light_filter, if present) and on rendered frames, and circle
detection, with the machine and the command that produced it."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from bench.reports.files import write_report

COMMAND = "python -m bench.reports.filters"


def highlight_section() -> str:
    """The light filter on the shared highlight images, or a note that it is not there."""
    try:
        from bench.experiments.light_filter import highlight_section as section
    except ImportError as exc:
        return f"## Light filter on the highlight images\n\nnot available ({exc})\n"
    return section()


def report() -> str:
    from bench.experiments.frontend_eval import rendered_section

    return "\n".join([
        "# Light filter and circle detection",
        "",
        f"Produced by `{COMMAND}` (all seeds fixed).",
        "",
        highlight_section(),
        "",
        rendered_section(),
    ])


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=COMMAND, description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("results") / "filters.md")
    args = parser.parse_args(argv)
    text = report()
    write_report(args.out, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
