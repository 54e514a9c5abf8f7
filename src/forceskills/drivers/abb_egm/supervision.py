"""Per-arm link supervision: sequence numbers, sessions and missed ticks.

Every robot tick (one ``seqno``) is either answered in time or *missed*:
never received, superseded in the queue by a newer datagram (both show up as
a gap in ``seqno``), or answered after the deadline. The supervisor keeps
the misses of the last 100 ticks and the current run of consecutive misses;
the driver turns too many of either into the fault ``"communication"``.

A datagram is classified against the last accepted one:

* newer ``seqno`` from the same source: accepted (a gap counts its misses);
* equal or slightly older (within :data:`REORDER_WINDOW`): a duplicate or a
  late reordered datagram, dropped;
* ``seqno`` 0, much older, or another source address: a new EGM session
  (the controller restarted its UdpUc session, e.g. after RAPID was stopped).
"""

from __future__ import annotations

from enum import Enum

import numpy as np

#: an older seqno within this many of the last one is a reordered or duplicated datagram
REORDER_WINDOW = 16
WINDOW = 100
_HALF = 1 << 31
_MOD = 1 << 32


class Verdict(str, Enum):
    ACCEPT = "accept"
    STALE = "stale"
    RESTART = "restart"


class LinkSupervisor:
    """Sequence and miss bookkeeping of one arm's EGM channel."""

    def __init__(self) -> None:
        self.last_seqno: int | None = None
        self.addr: tuple[str, int] | None = None
        self._ring = np.zeros(WINDOW, dtype=bool)
        self._pos = 0
        self.window_misses = 0
        self.consecutive = 0
        #: the longest run of consecutive misses over the driver's life (set-up included), and since
        #: the window was last reset (the first command, a cleared fault): the run the limit is held to
        self.max_consecutive = 0
        self.max_consecutive_since_reset = 0
        #: cumulative counters over the driver's life
        self.gaps = 0
        self.stale = 0
        self.late = 0
        self.restarts = 0
        self.answered = 0

    def classify(self, seqno: int, addr: tuple[str, int]) -> Verdict:
        """Judge one decoded datagram (does not change state; see :meth:`accept`)."""
        if self.last_seqno is None:
            return Verdict.ACCEPT
        if addr != self.addr:
            return Verdict.RESTART
        d = (seqno - self.last_seqno) % _MOD
        if 0 < d < _HALF:
            return Verdict.ACCEPT
        back = (_MOD - d) % _MOD
        if seqno == 0 and self.last_seqno != 0:
            return Verdict.RESTART
        if back <= REORDER_WINDOW:
            return Verdict.STALE
        return Verdict.RESTART

    def accept(self, seqno: int, addr: tuple[str, int]) -> int:
        """Record an accepted datagram; the number of ticks skipped since the last one."""
        gap = 0
        if self.last_seqno is not None and addr == self.addr:
            gap = ((seqno - self.last_seqno) % _MOD) - 1
            if gap > 0:
                self.gaps += gap
                for _ in range(min(gap, WINDOW)):
                    self._record(True)
        self.last_seqno = seqno
        self.addr = addr
        return gap

    def drop_stale(self) -> None:
        self.stale += 1

    def restart(self) -> None:
        """Forget the old session (the next datagram is the new session's first)."""
        self.restarts += 1
        self.last_seqno = None
        self.addr = None
        self.consecutive = 0

    def answered_tick(self, late: bool) -> None:
        """The accepted tick was answered, in time or late."""
        self.answered += 1
        if late:
            self.late += 1
        self._record(late)

    def unanswered_tick(self) -> None:
        """The accepted tick got no reply (the caller did not write before the next sample)."""
        self._record(True)

    def _record(self, miss: bool) -> None:
        old = bool(self._ring[self._pos])
        self._ring[self._pos] = miss
        self._pos = (self._pos + 1) % WINDOW
        self.window_misses += int(miss) - int(old)
        if miss:
            self.consecutive += 1
            self.max_consecutive = max(self.max_consecutive, self.consecutive)
            self.max_consecutive_since_reset = max(self.max_consecutive_since_reset, self.consecutive)
        else:
            self.consecutive = 0

    @property
    def success_rate(self) -> float:
        return 1.0 - self.window_misses / WINDOW

    def reset_window(self) -> None:
        self._ring[:] = False
        self.window_misses = 0
        self.consecutive = 0
        self.max_consecutive_since_reset = 0
