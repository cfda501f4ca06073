"""A progress bar on stderr, so that a long run shows it is alive: rich's, which draws it.

This module only decides when: mode "auto" draws on an interactive terminal only (rich's
judgement of the stream, which honours TTY_COMPATIBLE, TTY_INTERACTIVE and TERM=dumb),
"always" forces it, "never" never draws. A bar waits `delay` seconds before its first drawing,
so short runs stay silent, and redraws at most every `interval` seconds (rich's own refresh
thread is off: the clock is injectable, and a bar is tested without waiting).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn
from rich.progress import Progress as RichProgress

MODES = ("auto", "always", "never")


class Progress:
    """`advance()` once per unit of work, `close()` at the end (or use it as a context)."""

    def __init__(
        self,
        total: int,
        label: str,
        *,
        mode: str = "auto",
        stream: TextIO | None = None,
        delay: float = 0.5,
        interval: float = 0.1,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"progress mode {mode!r}: expected one of {', '.join(MODES)}")
        forced = True if mode == "always" else None
        console = Console(file=sys.stderr if stream is None else stream, force_terminal=forced,
                          force_interactive=forced)
        self.enabled = mode == "always" or (mode == "auto" and console.is_interactive)
        self.delay = 0.0 if mode == "always" else delay
        self.interval, self.clock = interval, clock
        self.start = clock()
        self.last_draw: float | None = None
        self._bar = RichProgress(
            TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
            console=console, auto_refresh=False, get_time=clock, redirect_stdout=False, redirect_stderr=False,
        )
        self.total = max(int(total), 0)
        self._task = self._bar.add_task(label, total=self.total)

    @property
    def done(self) -> int:
        """The units of work done so far (at most `total`)."""
        return int(self._bar.tasks[0].completed)

    def advance(self, n: int = 1) -> None:
        self._bar.update(self._task, completed=min(self.done + n, self.total))
        if not self.enabled:
            return
        now = self.clock()
        if now - self.start < self.delay:
            return
        if self.last_draw is None or now - self.last_draw >= self.interval or self.done == self.total:
            self._draw(now)

    def _draw(self, now: float) -> None:
        if self.last_draw is None:
            self._bar.start()  # the first drawing
        else:
            self._bar.refresh()
        self.last_draw = now

    def close(self) -> None:
        """Draw the bar a last time and end its line, if it was drawn at all (rich's stop would
        write an empty line off a terminal even then)."""
        if self.last_draw is not None:
            self._bar.stop()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
