"""Reading the loaders' text files exactly, and saying where they are wrong.

Every loader (dlr, victoria, tum) reads its file through `read_lines` and its fields through a
`Record`, so one grammar holds for all of them:
- a number is ASCII decimal, `[+-]?(D+(.D*)?|.D+)([eE][+-]?D+)?` with D = [0-9], and finite;
- an id is ASCII `[+-]?D+` within the range the code that stores it can hold (`IdRange`).
Python's float() and int() are laxer (underscores, any Unicode digit, 'nan', 'infinity',
surrounding white space: `0_5` reads as 5.0), so they only ever see text this grammar accepted.
Lines end at "\\n" (a "\\r" before it is dropped), fields are separated by spaces and tabs.
Every error is a DataError naming the file, the line and the field, and quotes at most
QUOTE_LIMIT characters of the offending text, so a 50 MB line makes a one-line message.
"""

from __future__ import annotations

import codecs
import math
import re
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

from bench.core.errors import DataError

T = TypeVar("T")

NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
INTEGER = re.compile(r"[+-]?[0-9]+")
NON_FINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)  # float()'s spellings
SEPARATOR = re.compile(r"[ \t]+")
QUOTE_LIMIT = 60  # characters of a token quoted in a message


@dataclass(frozen=True)
class IdRange:
    """The values an integer id may take, low..high (`high_text` spells high), and why: both
    are said in the error."""

    low: int
    high: int
    high_text: str
    why: str

    def __str__(self) -> str:
        return f"{self.low}..{self.high_text} ({self.why})"


# estimators/factors.landmark_key keys a landmark as gtsam.symbol('l', id): 8 bits of character,
# 56 of index, which must be >= 0. Every GTSAM estimator goes through it, and so does the batch
# optimum that a data set without truth is measured against. The bound also keeps ids inside the
# int64 of Dataset.stream_hash and of the run cache's arrays (2**63 overflowed the hash before).
LANDMARK_ID = IdRange(0, 2**56 - 1, "2**56 - 1", "a GTSAM key's 56-bit index")
# gtsam's own reader of the ODOMETRY / LANDMARK format takes pose ids as unsigned 64-bit keys.
POSE_ID = IdRange(0, 2**64 - 1, "2**64 - 1", "gtsam's unsigned 64-bit keys")


def quote(text: str) -> str:
    """`text` as an escaped ASCII literal, cut to QUOTE_LIMIT characters with its full length
    said, so that a message quoting a huge or invisible token stays short and exact."""
    shown = ascii(text[:QUOTE_LIMIT])
    if len(text) <= QUOTE_LIMIT and len(shown) <= QUOTE_LIMIT + 2:
        return shown
    return f"{shown[:QUOTE_LIMIT + 1]}{shown[0]}... ({len(text)} characters)"


def decode(line: bytes, path: str, lineno: int) -> str:
    """Line `lineno` of a file as UTF-8 text; its first byte that is not UTF-8 is a DataError at
    its line and column (counted in characters), not at a byte offset."""
    try:
        return line.decode("utf-8")
    except UnicodeDecodeError as exc:
        column = len(line[:exc.start].decode("utf-8")) + 1
        raise DataError(f"not UTF-8 text (byte 0x{line[exc.start]:02x} at column {column})",
                        path=path, line=lineno) from None


def read_lines(path: str | Path) -> Iterator[tuple[int, list[str]]]:
    """(line number, fields) of each line that is neither blank nor a `#` comment; a missing,
    unreadable, undecodable or empty file is a DataError naming it (a bad byte where its line
    is read). One line at a time: a file never lies in memory whole (a DLR file of 200,000
    steps, 65 MiB, took 245 MiB as text split into lines)."""
    p = Path(path)
    if not p.is_file():
        raise DataError("no such file", path=str(p))
    try:
        with p.open("rb") as f:
            blank = True  # only " \t\r\n" so far
            for lineno, raw in enumerate(f, start=1):
                if lineno == 1:
                    raw = raw.removeprefix(codecs.BOM_UTF8)
                text = decode(raw.removesuffix(b"\n"), str(p), lineno)
                blank = blank and not text.strip(" \t\r")
                line = text.removesuffix("\r").strip(" \t")
                if line and not line.startswith("#"):
                    yield lineno, SEPARATOR.split(line)
    except OSError as exc:
        raise DataError(f"cannot read: {exc.strerror or exc}", path=str(p)) from None
    if blank:
        raise DataError("the file is empty", path=str(p))


@dataclass(frozen=True)
class Record:
    """One line of a file: where it is, its tag and its fields by name, read by the one grammar."""

    path: str
    line: int
    tag: str
    fields: dict[str, str]

    def error(self, text: str) -> DataError:
        """A DataError at this line: `path:line: tag: text`."""
        return DataError(f"{self.tag}: {text}", path=self.path, line=self.line)

    def number(self, name: str) -> float:
        """Field `name` as a finite float of the exact grammar (module docstring)."""
        token = self.fields[name]
        if NUMBER.fullmatch(token):
            value = float(token)
            if math.isfinite(value):
                return value
            raise self.error(f"field {name} is {quote(token)}, beyond the range of a double")
        if NON_FINITE.fullmatch(token):
            raise self.error(f"field {name} is not finite: {quote(token)}")
        raise self.error(f"field {name} is not a number: {quote(token)} (expected ASCII decimal, e.g. -1.5e-3)")

    def numbers(self, names: Sequence[str]) -> dict[str, float]:
        """The fields `names` as finite floats."""
        return {name: self.number(name) for name in names}

    def identifier(self, name: str, ids: IdRange) -> int:
        """Field `name` as an ASCII integer within `ids`."""
        token = self.fields[name]
        if not INTEGER.fullmatch(token):
            raise self.error(f"field {name} is not an integer: {quote(token)}")
        # more digits than the bound has cannot fit (and int() refuses beyond 4300 digits)
        fits = len(token.lstrip("+-").lstrip("0")) <= len(str(max(-ids.low, ids.high)))
        if not (fits and ids.low <= int(token) <= ids.high):
            raise self.error(f"field {name} is {quote(token)}, outside {ids}")
        return int(token)

    def build(self, make: Callable[[], T], what: str = "") -> T:
        """make() (an Odometry or Observation), its ValueError a DataError at this line;
        `what` names the fields it was built from."""
        try:
            return make()
        except ValueError as exc:
            raise DataError(f"{self.tag}{' ' + what if what else ''}: {exc}", path=self.path,
                            line=self.line) from None


def record(tokens: Sequence[str], names: Sequence[str], *, path: str, line: int, tag: str | None = None) -> Record:
    """The line `tokens` as a Record of exactly the fields `names`: the first token is its tag
    unless `tag` is given (a format without tags); a short or long line is a DataError."""
    values = list(tokens) if tag is not None else list(tokens[1:])
    where = Record(path, line, tokens[0] if tag is None else tag, {})
    if len(values) < len(names):
        missing = ", ".join(names[len(values):])
        raise where.error(f"truncated line, {len(values)} of {len(names)} fields (missing: {missing})")
    extra = values[len(names):]
    if extra:
        raise where.error(f"{len(extra)} field(s) too many after {names[-1]}: {quote(' '.join(extra))}")
    return Record(path, line, where.tag, dict(zip(names, values)))


def decimals(values) -> str:
    """Each number as its shortest round-trip decimal (Python's repr), space-separated: what a
    writer writes so that this grammar reads the very same doubles back."""
    return " ".join(repr(float(v)) for v in values)


def unknown_tag(tag: str, known: Sequence[str], *, path: str, line: int) -> DataError:
    """The DataError of a line whose tag is none of `known`."""
    return DataError(f"unknown tag {quote(tag)} (expected one of {', '.join(known)})", path=path, line=line)
