"""Progress display: one line on a terminal, nothing with ``--quiet`` or when stderr is not a TTY."""

from __future__ import annotations

import sys
import time
from typing import TextIO


def _duration(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}h{s // 60 % 60:02d}m" if s >= 3600 else (f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s")


class ProgressBar:
    """``label [#####.....] done/total unit`` redrawn in place on stderr; with ``eta`` the
    estimated time left (elapsed time per step done × steps left) follows."""

    def __init__(self, label: str, total: int = 0, unit: str = "", *, quiet: bool = False,
                 stream: TextIO | None = None, width: int = 30, eta: bool = False,
                 clock=time.monotonic):
        self.stream = stream or sys.stderr
        self.enabled = not quiet and self.stream.isatty()
        self.label, self.total, self.unit, self.width, self.done = label, total, unit, width, 0
        self.eta, self._clock = eta, clock
        self._t0 = clock()
        self._drawn = False

    def update(self, done: int, total: int | None = None, label: str | None = None) -> None:
        """Show ``done`` of ``total`` (optionally under a new label)."""
        self.done = done
        self.total = self.total if total is None else total
        self.label = self.label if label is None else label
        if self.enabled:
            fill = self.width * min(done, self.total) // max(self.total, 1)
            left = ""
            if self.eta and 0 < done < self.total:
                left = f", ETA {_duration((self._clock() - self._t0) / done * (self.total - done))}"
            self.stream.write((f"\r\033[K{self.label} [{'#' * fill}{'.' * (self.width - fill)}] "
                               f"{done}/{self.total} {self.unit}").rstrip() + left)
            self.stream.flush()
            self._drawn = True

    def tick(self, *_args) -> None:
        """One more step done (usable as a callback: extra arguments are ignored)."""
        self.update(self.done + 1)

    def message(self, text: str) -> None:
        """Replace the bar with a short status text."""
        if self.enabled:
            self.stream.write(f"\r\033[K{text}")
            self.stream.flush()
            self._drawn = True

    def close(self) -> None:
        """Erase the line."""
        if self.enabled and self._drawn:
            self.stream.write("\r\033[K")
            self.stream.flush()
        self._drawn = False
