"""Helpers shared by the text loaders: numbers and messages with file-and-line errors."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import TypeVar

from bench.core.errors import DataError

T = TypeVar("T")


def read_lines(path: str | Path) -> Iterator[tuple[int, list[str]]]:
    """(line number, tokens) of each non-blank, non-comment line; errors name the file."""
    p = Path(path)
    if not p.is_file():
        raise DataError("no such file", path=str(p))
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"cannot read: {exc}", path=str(p)) from None
    if not text.strip():
        raise DataError("the file is empty", path=str(p))
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if line and not line.startswith("#"):
            yield lineno, line.split()


def _require(tokens: Sequence[str], names: Sequence[str], *, path: str, line: int, tag: str) -> None:
    """A DataError for a line with fewer fields than `names` after its tag."""
    have = len(tokens) - 1
    if have < len(names):
        missing = ", ".join(names[have:])
        raise DataError(
            f"{tag}: truncated line, {have} of {len(names)} fields (missing: {missing})",
            path=path,
            line=line,
        )


def expect_fields(tokens: Sequence[str], names: Sequence[str], *, path: str, line: int, tag: str) -> None:
    """A DataError unless the line has exactly the fields `names` after its tag."""
    _require(tokens, names, path=path, line=line, tag=tag)
    extra = tokens[1 + len(names) :]
    if extra:
        raise DataError(
            f"{tag}: {len(extra)} field(s) too many after {names[-1]}: {' '.join(extra)!r}",
            path=path,
            line=line,
        )


def numbers(
    tokens: Sequence[str], names: Sequence[str], *, path: str, line: int, tag: str
) -> dict[str, float]:
    """The fields `names` after the tag, as finite floats; a short line or a bad number is a
    DataError naming the field."""
    _require(tokens, names, path=path, line=line, tag=tag)
    values = tokens[1 : 1 + len(names)]
    out = {}
    for name, token in zip(names, values):
        try:
            value = float(token)
        except ValueError:
            raise DataError(f"{tag}: field {name} is not a number: {token!r}", path=path, line=line) from None
        if not math.isfinite(value):
            raise DataError(f"{tag}: field {name} is not finite: {token!r}", path=path, line=line)
        out[name] = value
    return out


def integer(token: str, name: str, *, path: str, line: int, tag: str) -> int:
    try:
        return int(token)
    except ValueError:
        raise DataError(f"{tag}: field {name} is not an integer: {token!r}", path=path, line=line) from None


def message(build: Callable[[], T], *, path: str, line: int, tag: str) -> T:
    """Build an Odometry or Observation, turning its ValueError into a DataError at file:line."""
    try:
        return build()
    except ValueError as exc:
        raise DataError(f"{tag}: {exc}", path=path, line=line) from None
