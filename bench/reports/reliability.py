"""results/reliability.md: every bad input of the corpus and every fault of issue 11, with the
command, its exit code, the stderr line that says what happened (cut), and whether that is the
promised outcome. Presentation only: the cases come from `bench.experiments.reliability`."""

from __future__ import annotations

from bench.core.machine import machine_line
from bench.experiments.reliability import (BAD_INPUT_PROMISE, DLR_STEPS, SEEDS, STEPS, CaseResult,
                                          ReliabilityResult)

CUT = 150  # characters of a stderr line shown


def _code(text: str) -> str:
    """`text` as a code span inside a table cell (its pipes escaped)."""
    text = text.replace("|", "\\|")
    fence = "``" if "`" in text else "`"
    return f"{fence}{text}{fence}" if text else ""


def _cut(line: str) -> str:
    return line if len(line) <= CUT else f"{line[:CUT]}... ({len(line)} characters)"


def _exit(case: CaseResult) -> str:
    return ", ".join("n/a" if code is None else str(code) for code in case.exit_codes)


def _verdict(case: CaseResult) -> str:
    return "yes" if case.kept else "**no**: " + "; ".join(case.problems)


def _count(cases: tuple[CaseResult, ...]) -> str:
    return f"{sum(c.kept for c in cases)} of {len(cases)}"


def markdown(result: ReliabilityResult, command: str) -> str:
    bad, faults = result.group("bad input"), result.group("fault")
    lines = [
        "# Reliability: bad input and faults", "",
        f"Command: `{command}` ({result.seconds:.0f} s)  ",
        f"Machine: {machine_line()}", "",
        f"Kept their promise: {_count(bad)} bad inputs, {_count(faults)} faults. Each command ran in a fresh "
        "process, as a user meets it; CORPUS is the corpus folder, TMP a temporary folder of the run.",
    ]
    if bad:
        lines += [
            "", "## Bad input", "",
            f"The corpus `{result.corpus}` (MANIFEST.csv; its large cases built in TMP by make_corpus.py). "
            f"Promised: {BAD_INPUT_PROMISE}. TUM files have no command: they go through `read_tum`, and the line "
            "is the one the command line prints for its error.", "",
            "| case | what | command | exit | stderr (cut) | promised? |",
            "|---|---|---|---|---|---|",
        ]
        lines += [f"| {_code(c.name)} | {c.what} | {_code(c.command)} | {_exit(c)} | {_code(_cut(c.line))} | "
                  f"{_verdict(c)} |" for c in bad]
    if faults:
        lines += [
            "", "## Faults", "",
            f"Tiny workloads: table2 of the building's first {STEPS} steps, {SEEDS} seeds, ekf; `run` on a "
            f"simulated DLR file of {DLR_STEPS} steps with its truth. The misbehaving estimators are plug-ins the "
            "experiment installs (`bench.experiments.reliability.Hangs`, `Exits`).", "",
            "| fault | what | command | exit | stderr line (cut) | promise | kept? |",
            "|---|---|---|---|---|---|---|",
        ]
        lines += [f"| {c.name} | {c.what} | {_code(c.command)} | {_exit(c)} | {_code(_cut(c.line))} | {c.promise} | "
                  f"{_verdict(c)} |" for c in faults]
    return "\n".join(lines) + "\n"
