"""The one exception root of the harness. Every message says where (file, line, field, step)
and what to do; the command line prints it without a traceback and exits with 2. Apart from it,
`Interrupted`: the user's signal, which is not an error (the command line exits 130 or 143)."""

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


class Interrupted(BaseException):
    """The user stopped the command with a signal (SIGINT, SIGTERM: `signum`); `kept` says what
    of the work done is kept, for the one line the command ends with. A BaseException, so that
    no `except Exception` (an estimator's, or ours that turns failures into rows) takes it for
    a failure."""

    def __init__(self, signum: int, kept: str = "") -> None:
        super().__init__(signum, kept)
        self.signum = signum
        self.kept = kept
