"""Real-time discipline for a control loop (``docs/realtime.md``).

A cycle that overruns is a missed packet on a robot. What a Python loop can do about it:

* **No garbage-collector pause inside the loop.** :class:`RealtimeSection` collects once after
  the set-up, moves every object alive then out of the collector's reach (``gc.freeze()``) and
  disables automatic collection for the run; :meth:`RealtimeSection.idle` runs a young-generation
  collection between cycles when the cycle has slack (the loop's own allocations are not
  reference cycles, so this rarely finds anything). ``gc="normal"`` leaves the collector alone.
* **A core and a priority of its own** (optional, never required): ``cpu`` pins the process to one
  core, ``priority`` asks for ``SCHED_FIFO`` at that priority (Linux, root or CAP_SYS_NICE). What
  the OS refused is reported, not raised.
* **Its own timing**: :class:`PeriodicClock` waits for the next period (sleep, then a short spin
  for the last ``spin_s``) and counts the periods the loop missed; the cycle durations go into a
  bounded :class:`~forceskills.runtime.timing.CycleTimes`.
* **What took the CPU from it**: :class:`CpuTaken` reads the hypervisor's steal and this
  process's involuntary context switches before and after a run, so that a late loop says
  whether the machine, not the code, was the cause.
"""

from __future__ import annotations

import gc
import math
import os
import time
from dataclasses import dataclass, field
from typing import Any, Literal

from forceskills.errors import ConfigError

try:
    import resource
except ImportError:  # pragma: no cover - not a Unix: no involuntary-switch count
    resource = None  # type: ignore[assignment]

GcMode = Literal["freeze", "off", "normal"]


def steal_s(cpu: int | None = None) -> float:
    """Time the hypervisor ran something else while this guest's CPU (``cpu``, or all of them) wanted
    to run, s so far (/proc/stat's steal column, in the kernel's clock ticks: 10 ms on most systems;
    nan where there is none)."""
    label = "cpu" if cpu is None else f"cpu{cpu}"
    try:
        with open("/proc/stat") as f:
            for line in f:
                fields = line.split()
                if fields and fields[0] == label and len(fields) > 8:
                    return int(fields[8]) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError):  # pragma: no cover - not Linux
        pass
    return math.nan


@dataclass(frozen=True)
class CpuTaken:
    """A reading of what had taken the CPU from this process so far: the hypervisor's steal (of
    ``cpu``, or of all this guest's CPUs) and the process's involuntary context switches (its
    threads preempted by this guest's scheduler). :meth:`since` gives the figures of an interval."""

    cpu: int | None
    steal_s: float
    involuntary_switches: int

    @classmethod
    def now(cls, cpu: int | None = None) -> "CpuTaken":
        switches = resource.getrusage(resource.RUSAGE_SELF).ru_nivcsw if resource is not None else 0
        return cls(cpu, steal_s(cpu), switches)

    def since(self, start: "CpuTaken") -> dict[str, float | int]:
        """``host_steal_ms`` and ``involuntary_switches`` from ``start`` to this reading."""
        return {"host_steal_ms": round(1e3 * (self.steal_s - start.steal_s), 6),  # whole ticks, not 9.99999...
                "involuntary_switches": self.involuntary_switches - start.involuntary_switches}


@dataclass
class RealtimeOptions:
    """How a loop runs: the collector's mode, an optional core and an optional FIFO priority."""

    gc: GcMode = "freeze"
    cpu: int | None = None
    priority: int | None = None

    def __post_init__(self) -> None:
        if self.gc not in ("freeze", "off", "normal"):
            raise ConfigError(f"gc must be 'freeze', 'off' or 'normal', got {self.gc!r}")
        if self.cpu is not None and (not isinstance(self.cpu, int) or self.cpu < 0):
            raise ConfigError(f"cpu must be a core number >= 0, got {self.cpu!r}")
        if self.priority is not None and (not isinstance(self.priority, int) or not 1 <= self.priority <= 99):
            raise ConfigError(f"priority must be a SCHED_FIFO priority from 1 to 99, got {self.priority!r}")


@dataclass
class RealtimeSection:
    """A context for the loop: the collector held off, the core and the priority applied (and all
    restored on exit). ``applied`` says what took effect and what the OS refused."""

    options: RealtimeOptions = field(default_factory=RealtimeOptions)
    applied: dict[str, Any] = field(default_factory=dict)
    #: young-generation collections run by :meth:`idle`, and the objects they freed
    idle_collections: int = 0
    idle_freed: int = 0
    _gc_was: bool = True
    _affinity: set[int] | None = None
    _sched: tuple[int, Any] | None = None

    def __enter__(self) -> "RealtimeSection":
        opt = self.options
        self._gc_was = gc.isenabled()
        if opt.gc != "normal":
            gc.collect()
            if opt.gc == "freeze":
                gc.freeze()
            gc.disable()
        self.applied["gc"] = opt.gc
        if opt.cpu is not None:
            self.applied["cpu"] = self._pin(opt.cpu)
        if opt.priority is not None:
            self.applied["priority"] = self._fifo(opt.priority)
        return self

    def idle(self) -> None:
        """Between cycles, with slack: collect the youngest generation (a few µs when it is empty)."""
        if self.options.gc == "normal":
            return
        self.idle_freed += gc.collect(0)
        self.idle_collections += 1

    def __exit__(self, *exc: object) -> None:
        if self._sched is not None:
            try:
                os.sched_setscheduler(0, self._sched[0], self._sched[1])
            except OSError:  # pragma: no cover - restoring what was allowed to be set
                pass
        if self._affinity is not None:
            os.sched_setaffinity(0, self._affinity)
        if self.options.gc != "normal":
            if self.options.gc == "freeze":
                gc.unfreeze()
            if self._gc_was:
                gc.enable()

    def _pin(self, cpu: int) -> str:
        if not hasattr(os, "sched_setaffinity"):
            return "not supported on this OS"
        try:
            cores = set(os.sched_getaffinity(0))
            if cpu not in cores:  # the OS would only say 'Invalid argument'
                listed = ", ".join(str(c) for c in sorted(cores))
                return f"refused: core {cpu} is not one of this process's cores ({listed})"
            self._affinity = cores
            os.sched_setaffinity(0, {cpu})
        except OSError as exc:
            self._affinity = None
            return f"refused: {exc.strerror or exc}"
        return f"core {cpu}"

    def _fifo(self, priority: int) -> str:
        if not hasattr(os, "sched_setscheduler"):
            return "not supported on this OS"
        try:
            self._sched = (os.sched_getscheduler(0), os.sched_getparam(0))
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except OSError as exc:
            self._sched = None
            return f"refused: {exc.strerror or exc}"
        return f"SCHED_FIFO {priority}"


#: the last part of a wait spent spinning: on this 2-vCPU VM (1 kHz loop, one CPU burner, pinned,
#: SCHED_FIFO) 0.5 ms brought the wake-up's lateness p99 from 54 µs (0.2 ms) to 1-3 µs and the
#: cycle's p99.9 from 0.9-1.1 ms to 0.56-0.77 ms (docs/realtime.md)
SPIN_S = 5e-4


class PeriodicClock:
    """Periods of ``period_s`` on ``time.perf_counter``: :meth:`wait` sleeps to the next one (the
    last ``spin_s`` spinning, for a wake-up within microseconds) and returns how late the period
    starts; a period the loop has already passed is counted in ``missed`` and skipped, so a late
    cycle does not make the next ones late too."""

    def __init__(self, period_s: float, spin_s: float = SPIN_S) -> None:
        if not period_s > 0:
            raise ConfigError(f"period_s must be positive, got {period_s}")
        self.period = float(period_s)
        self.spin = float(spin_s)
        self.next = time.perf_counter() + self.period
        self.missed = 0

    def wait(self) -> float:
        """Wait for the next period's start; returns how late (s) it was reached."""
        now = time.perf_counter()
        if now > self.next:  # the cycle overran: skip the periods it took
            skipped = int((now - self.next) // self.period) + 1
            self.missed += skipped
            self.next += skipped * self.period
        rest = self.next - now - self.spin
        if rest > 0:
            time.sleep(rest)
        while True:
            now = time.perf_counter()
            if now >= self.next:
                break
        late = now - self.next
        self.next += self.period
        return late
