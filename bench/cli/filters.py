"""`vslam-bench filters`: the light filter and detector evaluation (results/filters.md)."""

from __future__ import annotations

import argparse
import sys

from bench.cli.options import out_of, report_option, workers_of, workers_option
from bench.experiments.frontend_eval import evaluate_rendered
from bench.experiments.light_filter import evaluate_highlights
from bench.reports.filters import write_filters


def configure(parser: argparse.ArgumentParser) -> None:
    report_option(parser, "filters.md", "; its figures go to figures/ beside it")
    workers_option(parser, "processes for the building's frames (default: CPU count)")


def run(args: argparse.Namespace) -> int:
    out = out_of(args)
    highlights = evaluate_highlights()
    rendered = evaluate_rendered(workers=workers_of(args))
    written = write_filters(highlights, rendered, out, args.command)
    print(f"wrote {len(written)} files: {out} and its figures in {out.parent / 'figures'}",
          file=sys.stderr)
    return 0
