"""`vslam-bench reliability`: the bad-input corpus and the faults of issue 11, each against its promise (results/reliability.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bench.cli.exits import FAILED, OK
from bench.cli.options import out_of, report_option, workers_of, workers_option
from bench.core.errors import ConfigError
from bench.experiments.reliability import CORPUS, CaseResult, run_reliability
from bench.reports.files import write_report
from bench.reports.reliability import markdown


def configure(parser: argparse.ArgumentParser) -> None:
    report_option(parser, "reliability.md")
    parser.add_argument("--corpus", type=Path, default=CORPUS,
                        help="the bad-input corpus: MANIFEST.csv, its files, make_corpus.py (default: the checkout's "
                             "tests/data/bad_inputs)")
    workers_option(parser, "bad-input commands run at once (default: CPU count)", cluster=False)


def _said(case: CaseResult) -> None:
    if case.group == "fault" or not case.kept:
        state = "kept" if case.kept else "BROKEN: " + "; ".join(case.problems)
        print(f"reliability: {case.name}: {state} ({case.seconds:.1f} s)", file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    out = out_of(args)
    if not (args.corpus / "MANIFEST.csv").is_file():
        raise ConfigError(f"--corpus {args.corpus}: no MANIFEST.csv there (the corpus is tests/data/bad_inputs "
                          "of the repository); give --corpus its folder")
    result = run_reliability(args.corpus, workers=workers_of(args), on_case=_said)
    write_report(out, markdown(result, args.command))
    broken = result.broken
    if broken:
        print(f"reliability: {len(broken)} of {len(result.cases)} cases broke their promise (see {out})",
              file=sys.stderr)
    return FAILED if broken else OK
