"""A small textual progress bar on stderr, so that a long run shows it is alive.

No dependency (no tqdm). It draws only on a terminal unless forced, waits `delay` seconds
before its first drawing (short runs stay silent) and redraws at most every `interval`
seconds; the clock is injectable so that it can be tested without waiting.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO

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
        width: int = 30,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"progress mode {mode!r}: expected one of {', '.join(MODES)}")
        self.stream = sys.stderr if stream is None else stream
        isatty = getattr(self.stream, "isatty", lambda: False)
        self.enabled = mode == "always" or (mode == "auto" and isatty())
        self.total, self.label, self.width = max(int(total), 0), label, width
        self.delay = 0.0 if mode == "always" else delay
        self.interval, self.clock = interval, clock
        self.done = 0
        self.start = clock()
        self.last_draw: float | None = None

    def advance(self, n: int = 1) -> None:
        self.done = min(self.done + n, self.total)
        if not self.enabled:
            return
        now = self.clock()
        if now - self.start < self.delay:
            return
        if self.last_draw is None or now - self.last_draw >= self.interval or self.done == self.total:
            self._draw(now)

    def _draw(self, now: float) -> None:
        self.last_draw = now
        fraction = self.done / self.total if self.total else 1.0
        filled = int(round(fraction * self.width))
        bar = "#" * filled + "-" * (self.width - filled)
        elapsed = now - self.start
        self.stream.write(f"\r{self.label} [{bar}] {self.done}/{self.total} {elapsed:.1f}s")
        self.stream.flush()

    def close(self) -> None:
        """End the line if anything was drawn."""
        if self.enabled and self.last_draw is not None:
            self._draw(self.clock())
            self.stream.write("\n")
            self.stream.flush()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
