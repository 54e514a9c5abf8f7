"""``forceskills bench``: the 1 kHz loop (idle and under a CPU burner) and the memory of a long run.

* ``loop_1khz``: the dual-arm controller (``ts`` = 1 ms) on the kinematic plant, run for
  ``seconds`` at 1 kHz on :class:`~forceskills.runtime.realtime.PeriodicClock` inside a
  :class:`~forceskills.runtime.realtime.RealtimeSection` (the collector frozen and off, idle
  collections between cycles). A cycle's time is from its period's start to the command written
  (the wake-up's lateness plus the cell's read, the controller step and the write); a cycle
  longer than the period, or a period the loop missed, is an overrun. ``idle`` is the loop
  alone; ``loaded`` the same with a CPU-burning process that the bench starts and stops.
* ``memory``: the resident set size before and after ``cycles`` cycles of the single-arm
  force-bound run on the kinematic plant (its cell, controller and timing buffer included).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from typing import Any

from forceskills.runtime.realtime import CpuTaken, PeriodicClock, RealtimeOptions, RealtimeSection

#: the burner: one process spinning on the CPU until it is killed
_BURNER = "while True:\n    pass\n"


def rss_mb() -> float:
    """This process's resident set size (MB), from /proc (nan where there is none)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return float(line.split()[1]) / 1024.0
    except OSError:  # pragma: no cover - not Linux
        pass
    return math.nan


def _dual_arm_cell(ts: float) -> tuple[Any, Any, Any]:
    from forceskills.analysis.bench import dual_arm_setup
    from forceskills.control import AxisCommand, Mode

    _, ctrl, cell = dual_arm_setup(ts)
    x0 = ctrl.x.copy()
    cmds = [[AxisCommand(Mode.P, float(x0[i] + s * (0.03 if i < 3 else 0.1))) for i in range(6)] for s in (1.0, -1.0)]

    def retarget(k: int, period: int) -> None:
        if k % period == 0:  # a new relative target every 2 s, as the dual_arm benchmark
            for i, c in enumerate(cmds[(k // period) % 2]):
                ctrl.set_command(i, c)

    return cell, ctrl, retarget


def run_loop(seconds: float, options: RealtimeOptions | None = None, period_s: float = 1e-3) -> dict[str, Any]:
    """The 1 kHz loop for ``seconds``: cycle-time figures (µs) and the overrun fraction."""
    from forceskills.runtime.timing import CycleTimes

    cell, ctrl, retarget = _dual_arm_cell(period_s)
    n = int(round(seconds / period_s))
    every = int(round(2.0 / period_s))
    for k in range(200):  # warm-up: kernels compiled, caches filled
        retarget(k, every)
        q, v, mu = cell.read()
        res = ctrl.step(q, v, mu)
        cell.write(res.q_next, res.v_next)
    times = CycleTimes(capacity=n, budget_s=period_s)
    fails = 0
    opts = options or RealtimeOptions()
    taken0 = CpuTaken.now(opts.cpu)
    with RealtimeSection(opts) as rt:
        clock = PeriodicClock(period_s)
        for k in range(n):
            clock.wait()
            start = clock.next - period_s  # this period's start
            retarget(200 + k, every)
            q, v, mu = cell.read()
            res = ctrl.step(q, v, mu)
            fails += not res.ok
            cell.write(res.q_next, res.v_next)
            times.add(time.perf_counter() - start)
            rt.idle()
    taken = CpuTaken.now(opts.cpu).since(taken0)
    st = times.stats_us()
    cycles = times.count + clock.missed
    return {"median_us": st["median"], "p99_us": st["p99"], "p999_us": st["p999"], "max_us": st["max"],
            "overrun_fraction": (times.overruns + clock.missed) / max(cycles, 1), "cycles": times.count,
            "missed_periods": clock.missed, "late_cycles": times.overruns, "qp_failures": fails,
            "realtime": dict(rt.applied), "idle_collections_freed": rt.idle_freed,
            # what took the CPU from the loop: the hypervisor (steal, of the loop's core when it has one; in
            # the kernel's clock ticks, 10 ms each on most systems) and this guest's scheduler
            **taken}


def _cpus(pid: int = 0) -> list[int] | None:
    """The cores ``pid`` (0: this process) may run on, where the OS says."""
    try:
        return sorted(os.sched_getaffinity(pid))
    except (AttributeError, OSError):
        return None


def bench_loop_1khz(seconds: float = 20.0, options: RealtimeOptions | None = None) -> dict[str, Any]:
    """``loop_1khz``: ``idle`` and ``loaded`` (one CPU burner, started and stopped here).

    With a core for the loop (``options.cpu``) the burner runs on that same core: the worst case, the
    loop's priority against a process that never sleeps. Unpinned, the scheduler mostly put it on the
    other core of this 2-vCPU host, and under ``taskset -c 0`` it shared the loop's core at the normal
    priority (40 % overruns): the same command measured different loads (an audit at issue 15's stop
    30). Each entry says where its loop and the burner could run (``process_cpus``, ``burner_cpus``)."""
    opts = options or RealtimeOptions()
    out: dict[str, Any] = {"seconds": seconds, "idle": run_loop(seconds, opts)}
    out["idle"]["process_cpus"] = _cpus()
    burner = subprocess.Popen([sys.executable, "-c", _BURNER], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        if opts.cpu is not None:
            try:
                os.sched_setaffinity(burner.pid, {opts.cpu})
            except (AttributeError, OSError):
                pass  # reported below: the burner's cores as the OS has them
        burner_cpus = _cpus(burner.pid)
        time.sleep(0.2)  # the burner spinning before the loop starts
        out["loaded"] = run_loop(seconds, opts)
    finally:
        burner.kill()
        burner.wait(timeout=10)
    out["loaded"]["burners"] = 1
    out["loaded"]["burner_cpus"] = burner_cpus
    out["loaded"]["process_cpus"] = _cpus()
    return out


def bench_memory(cycles: int = 200_000) -> dict[str, Any]:
    """``memory``: RSS before and after ``cycles`` cycles of the single-arm force-bound kinematic run."""
    from forceskills.analysis.bench import single_arm_setup
    from forceskills.runtime.timing import CycleTimes

    _, ctrl, cell = single_arm_setup()
    times = CycleTimes()
    for _ in range(500):  # warm-up
        q, v, mu = cell.read()
        res = ctrl.step(q, v, mu)
        cell.write(res.q_next, res.v_next)
    start = rss_mb()
    for _ in range(cycles):
        q, v, mu = cell.read()
        t0 = time.perf_counter()
        res = ctrl.step(q, v, mu)
        times.add(time.perf_counter() - t0)
        cell.write(res.q_next, res.v_next)
    end = rss_mb()
    return {"cycles": cycles, "rss_start_mb": start, "rss_end_mb": end, "rss_growth_mb": end - start}
