"""The campaign's progress line on stderr: ``[ 37/120]  31%  ok 35 failed 2  elapsed 00:12  ETA 00:42``."""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any, TextIO

from forceskills.analysis.campaign.records import TrialFailure, failure_of


class Progress:
    """A plain-text progress bar on a stream.

    On a terminal it redraws one line; otherwise it prints a line at every
    10 % (and at the end). Failed trials that timed out are counted apart
    (``failed 3 (1 timeout)``). ``kept``: the trials a resumed campaign
    kept, counted in ok and failed like the new ones (the ETA is from the new
    ones alone).
    """

    def __init__(self, total: int, kept: Sequence[dict[str, Any]] = (), stream: TextIO | None = None,
                 label: str = ""):
        self.total = total
        self.start_done = len(kept)
        self.done = 0
        self.ok = 0
        self.failed = 0
        self.timeouts = 0
        for record in kept:
            self._count(record)
        self.label = label
        self.stream = stream
        self.t0 = time.monotonic()
        self.tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())
        self._last_decile = -1
        self._last_draw = 0.0

    def update(self, record: dict[str, Any]) -> None:
        self._count(record)
        self.draw()

    def _count(self, record: dict[str, Any]) -> None:
        self.done += 1
        if record.get("success"):
            self.ok += 1
        else:
            self.failed += 1
            if failure_of(record) is TrialFailure.TIMEOUT:
                self.timeouts += 1

    def line(self) -> str:
        w = len(str(self.total))
        pct = 100.0 * self.done / self.total if self.total else 100.0
        elapsed = time.monotonic() - self.t0
        new = self.done - self.start_done
        remaining = self.total - self.done
        eta = _hms(elapsed / new * remaining) if new > 0 else "--:--"
        timeouts = f" ({self.timeouts} timeout{'s' if self.timeouts != 1 else ''})" if self.timeouts else ""
        return (f"{self.label}[{self.done:>{w}}/{self.total}] {pct:3.0f}%  ok {self.ok} failed {self.failed}"
                f"{timeouts}  elapsed {_hms(elapsed)}  ETA {eta}")

    def draw(self, force: bool = False) -> None:
        if self.stream is None:
            return
        if self.tty:
            now = time.monotonic()
            if force or now - self._last_draw > 0.1 or self.done == self.total:
                self.stream.write("\r" + self.line() + "\033[K")
                self.stream.flush()
                self._last_draw = now
            return
        decile = int(10 * self.done / self.total) if self.total else 10
        if decile != self._last_decile or force:
            self._last_decile = decile
            self.stream.write(self.line() + "\n")
            self.stream.flush()

    def finish(self) -> None:
        if self.stream is not None and self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"
