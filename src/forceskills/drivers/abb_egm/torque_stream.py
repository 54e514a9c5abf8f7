"""The joint-torque stream: EGM carries no torques, so a RAPID background task sends them on a port of their own.

Datagram (48 bytes, network byte order, what RAPID's ``PackRawBytes ...
\\Network`` writes)::

    offset  size  type        field
    0       4     char[4]     magic "FSTQ"
    4       1     uint8       version (1)
    5       1     uint8       arm: 1 = left (ROB_L), 2 = right (ROB_R)
    6       2     uint16      number of torques (7)
    8       4     uint32      sequence number (+1 per datagram of that arm)
    12      4     uint32      sample time, µs on the sender's clock (wraps after 71.6 min)
    16      28    float32[7]  torques, N·m, ABB axis order 1..7 (test signal 4002)
    44      4     uint32      reserved (0)

The sender's clock is the RAPID task's, not EGM's: :class:`TorqueAligner`
maps it onto the EGM feedback clock by the smallest arrival-minus-stamp
offset of each stream over a sliding window (the datagrams with the least
queueing delay), or, with ``clock = "egm"``, takes the stamps as EGM
feedback time (the fake controller stamps them so, a real controller
cannot). Torques are then interpolated linearly at each EGM sample's time.
"""

from __future__ import annotations

import math
import struct

import numpy as np

from forceskills.drivers.abb_egm.codec import CHAIN_OF_AXIS

MAGIC = b"FSTQ"
VERSION = 1
ARM_CODES = {"left": 1, "right": 2}
FORMAT = struct.Struct("!4sBBHII7fI")
SIZE = FORMAT.size  # 48
_MOD = 1 << 32
_HALF = 1 << 31


def encode(arm: str, seq: int, time_us: int, tau_chain: np.ndarray) -> bytes:
    """One torque datagram: ``tau_chain`` in the project's chain order, sent in ABB axis order."""
    axes = [float(tau_chain[CHAIN_OF_AXIS[a]]) for a in range(7)]
    return FORMAT.pack(MAGIC, VERSION, ARM_CODES[arm], 7, seq & 0xFFFFFFFF, time_us & 0xFFFFFFFF, *axes, 0)


def decode(data) -> tuple[int, int, int, tuple[float, ...]] | None:
    """(arm code, seq, time µs mod 2^32, 7 torques in ABB axis order), or None for a bad datagram."""
    if len(data) != SIZE:
        return None
    magic, version, arm, n, seq, t, *rest = FORMAT.unpack(data)
    if magic != MAGIC or version != VERSION or arm not in (1, 2) or n != 7:
        return None
    tau = tuple(rest[:7])
    if not all(math.isfinite(x) for x in tau):
        return None
    return arm, seq, t, tau


def _signed(d: int) -> int:
    d %= _MOD
    return d - _MOD if d >= _HALF else d


class _MinWindow:
    """The minimum of the last ``n`` values (a ring; min over the ring on demand)."""

    def __init__(self, n: int) -> None:
        self.v = np.full(n, np.inf)
        self.i = 0
        self.count = 0

    def push(self, x: float) -> None:
        self.v[self.i] = x
        self.i = (self.i + 1) % self.v.size
        self.count += 1

    def min(self) -> float:
        return float(self.v.min())

    def clear(self) -> None:
        self.v[:] = np.inf
        self.count = 0


#: a stamp this far (µs) past the last one is not taken at once: a corrupted datagram would make every
#: genuine one after it look reordered (the torques frozen for seconds). It is taken when the next
#: datagram continues from it (a real gap: the program faulted on the link meanwhile anyway)
MAX_STAMP_JUMP_US = 200_000


class TorqueAligner:
    """One arm's torque samples, mapped onto the EGM clock and interpolated at EGM sample times."""

    def __init__(self, clock: str = "estimate", history: int = 64, window: int = 250) -> None:
        self.clock = clock
        n = history
        self.tau = np.zeros((n, 7))  # chain order
        self._raw = np.zeros(n, dtype=np.int64)  # sender clock, unwrapped µs, ascending in the ring
        self.n = 0
        self.head = -1
        self._last32: int | None = None
        self._unwrapped = 0
        self._tq_offset = _MinWindow(window)
        self._egm_offset = _MinWindow(window)
        self._egm_now: int | None = None
        self.received = 0
        self.reordered = 0
        #: stamps that jumped more than MAX_STAMP_JUMP_US ahead (held, then dropped or confirmed)
        self.jumps = 0
        self._cand32: int | None = None
        self._work = np.zeros(7)

    def reset(self) -> None:
        self.n = 0
        self.head = -1
        self._last32 = None
        self._cand32 = None
        self._tq_offset.clear()
        self._egm_offset.clear()
        self._egm_now = None

    # -------------------------------------------------------------- input
    def egm_sample(self, time_us: int, rx_ns: int) -> None:
        """An accepted EGM sample of this arm (feeds the clock offset estimate)."""
        self._egm_now = time_us
        if self.clock == "estimate":
            self._egm_offset.push(rx_ns / 1000.0 - time_us)

    def push(self, t32: int, tau_axes: tuple[float, ...], rx_ns: int) -> None:
        """A decoded torque datagram (stamp mod 2^32, ABB axis order)."""
        if self._last32 is None:
            self._unwrapped = t32
        else:
            d = _signed(t32 - self._last32)
            if d <= 0:  # a duplicate or a reordered datagram: the history stays ascending
                self.reordered += 1
                return
            if d > MAX_STAMP_JUMP_US:
                cand, self._cand32 = self._cand32, t32
                if cand is None or not 0 < _signed(t32 - cand) <= MAX_STAMP_JUMP_US:
                    self.jumps += 1  # held: the next datagram says whether it was a gap or garbage
                    return
            self._cand32 = None
            self._unwrapped += d
        self._last32 = t32
        self.received += 1
        self._tq_offset.push(rx_ns / 1000.0 - self._unwrapped)
        self.head = (self.head + 1) % self._raw.size
        self._raw[self.head] = self._unwrapped
        for a in range(7):
            self.tau[self.head, CHAIN_OF_AXIS[a]] = tau_axes[a]
        self.n = min(self.n + 1, self._raw.size)

    # -------------------------------------------------------------- output
    def _to_egm(self, raw_us: int) -> float | None:
        if self.clock == "egm":
            if self._egm_now is None:
                return None
            # the stamp is EGM feedback time mod 2^32: unwrap it next to the current EGM time
            return float(self._egm_now + _signed(raw_us - self._egm_now))
        if self._tq_offset.count == 0 or self._egm_offset.count == 0:
            return None
        return raw_us + self._tq_offset.min() - self._egm_offset.min()

    def mean_over(self, t0_us: float, t1_us: float, out: np.ndarray) -> int:
        """The mean of the samples whose EGM time lies in (t0, t1] into ``out`` (chain order); how many there
        were (``out`` untouched when none). The torques of an interval longer than a tick (a tick the driver
        did not see): the momentum observer integrates them over the whole interval."""
        if self.n == 0:
            return 0
        size = self._raw.size
        newest = self._to_egm(int(self._raw[self.head]))
        if newest is None:
            return 0
        shift = newest - float(self._raw[self.head])
        w = self._work
        w[:] = 0.0
        count = 0
        for k in range(self.n):
            i = (self.head - k) % size
            ti = float(self._raw[i]) + shift
            if ti <= t0_us:
                break
            if ti <= t1_us:
                w += self.tau[i]
                count += 1
        if count:
            np.multiply(w, 1.0 / count, out=out)
        return count

    def at(self, time_us: int, out: np.ndarray) -> float | None:
        """Torques at EGM time ``time_us`` into ``out`` (chain order); how far (µs) ``time_us`` lies past
        the newest sample (0 when it lies between two), or None when there is no sample."""
        if self.n == 0:
            return None
        size = self._raw.size
        newest = self._to_egm(int(self._raw[self.head]))
        if newest is None:
            return None
        if time_us >= newest or self.n == 1:
            out[:] = self.tau[self.head]
            return max(0.0, time_us - newest)
        shift = newest - float(self._raw[self.head])  # the map is a shift
        later_t, later = newest, self.head
        for k in range(1, self.n):
            i = (self.head - k) % size
            ti = float(self._raw[i]) + shift
            if ti <= time_us:
                w = (time_us - ti) / (later_t - ti) if later_t > ti else 1.0
                np.subtract(self.tau[later], self.tau[i], out=self._work)
                self._work *= w
                np.add(self.tau[i], self._work, out=out)
                return 0.0
            later_t, later = ti, i
        out[:] = self.tau[later]  # older than the whole history: the oldest sample
        return 0.0
