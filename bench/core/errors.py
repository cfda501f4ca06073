"""The one exception root of the harness. Every message says where (file, line, field, step)
and what to do; the command line prints it without a traceback and exits with 2."""

from __future__ import annotations


class BenchError(Exception):
    """Root of every error the harness raises on purpose."""


class DataError(BenchError, ValueError):
    """Bad input data: names the file and line (or the step) and the field."""

    def __init__(self, message: str, *, path: str | None = None, line: int | None = None):
        where = ""
        if path is not None:
            where = f"{path}:{line}: " if line is not None else f"{path}: "
        super().__init__(where + message)
        self.path = path
        self.line = line


class ConfigError(BenchError, ValueError):
    """A bad command-line option or parameter."""
