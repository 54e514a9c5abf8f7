"""Real-time discipline of a loop (runtime/realtime.py) and the bench's loop and memory runs (behaviour)."""

from __future__ import annotations

import gc
import math
import os

import pytest

from forceskills.errors import ConfigError
from forceskills.runtime.realtime import PeriodicClock, RealtimeOptions, RealtimeSection


@pytest.mark.parametrize("bad", [{"gc": "sometimes"}, {"cpu": -1}, {"priority": 0}, {"priority": 100}])
def test_bad_options_are_refused(bad: dict) -> None:
    with pytest.raises(ConfigError):
        RealtimeOptions(**bad)


def test_the_collector_is_held_off_and_restored() -> None:
    assert gc.isenabled()
    with RealtimeSection(RealtimeOptions(gc="freeze")) as rt:
        assert not gc.isenabled() and gc.get_freeze_count() > 0
        garbage = []
        garbage.append(garbage)  # a reference cycle: only the collector frees it
        del garbage
        rt.idle()
        assert rt.idle_collections == 1 and rt.idle_freed >= 1
    assert gc.isenabled() and gc.get_freeze_count() == 0
    with RealtimeSection(RealtimeOptions(gc="normal")):
        assert gc.isenabled()


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="Linux only")
def test_pinning_is_applied_and_restored() -> None:
    before = os.sched_getaffinity(0)
    cpu = min(before)
    with RealtimeSection(RealtimeOptions(cpu=cpu)) as rt:
        assert os.sched_getaffinity(0) == {cpu} and rt.applied["cpu"] == f"core {cpu}"
    assert os.sched_getaffinity(0) == before


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="Linux only")
def test_a_core_this_process_cannot_run_on_is_refused_by_name_and_nothing_changes() -> None:
    before = os.sched_getaffinity(0)
    cpu = max(before) + 1
    with RealtimeSection(RealtimeOptions(cpu=cpu)) as rt:
        assert rt.applied["cpu"] == (f"refused: core {cpu} is not one of this process's cores "
                                     f"({', '.join(str(c) for c in sorted(before))})")
        assert os.sched_getaffinity(0) == before
    assert os.sched_getaffinity(0) == before


def test_a_refused_priority_is_reported_not_raised(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*a: object) -> None:
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse, raising=False)
    monkeypatch.setattr(os, "sched_getscheduler", lambda pid: 0, raising=False)
    monkeypatch.setattr(os, "sched_getparam", lambda pid: None, raising=False)
    with RealtimeSection(RealtimeOptions(priority=50)) as rt:
        assert rt.applied["priority"].startswith("refused")


class _FakeTime:
    """perf_counter and sleep on a simulated clock: the clock's logic without the scheduler's noise."""

    def __init__(self) -> None:
        self.now = 100.0
        self.slept: list[float] = []

    def perf_counter(self) -> float:
        self.now += 1e-6  # every reading costs a microsecond
        return self.now

    def sleep(self, dt: float) -> None:
        self.slept.append(dt)
        self.now += dt + 5e-5  # a sleep wakes up 50 µs late, as on a stock kernel


def test_the_clock_keeps_its_period_and_counts_missed_ones(monkeypatch: pytest.MonkeyPatch) -> None:
    import forceskills.runtime.realtime as rt_mod

    fake = _FakeTime()
    monkeypatch.setattr(rt_mod.time, "perf_counter", fake.perf_counter)
    monkeypatch.setattr(rt_mod.time, "sleep", fake.sleep)
    clock = PeriodicClock(0.002, spin_s=2e-4)
    start = clock.next - 0.002
    for k in range(5):
        late = clock.wait()
        # the period's start reached within the spin's resolution, on the grid start + k·period
        assert 0.0 <= late < 1e-5
        assert clock.next == pytest.approx(start + (k + 2) * 0.002)
    # the sleeps end before the period's start: the last 0.2 ms are spun
    assert all(dt < 0.002 - 2e-4 + 1e-9 for dt in fake.slept)
    assert clock.missed == 0
    fake.now += 0.0075  # a cycle that overran: the starts at 6, 7 and 8 periods passed during it
    late = clock.wait()
    assert clock.missed == 3 and 0.0 <= late < 1e-5  # the periods it took are skipped, not queued
    assert clock.next == pytest.approx(start + 10 * 0.002)  # it waited for the start at 9 periods
    with pytest.raises(ConfigError):
        PeriodicClock(0.0)


def test_the_bench_loop_and_memory_runs_report_their_keys() -> None:
    from forceskills.analysis.bench_loop import bench_memory, run_loop

    r = run_loop(0.3)
    assert set(r) >= {"median_us", "p99_us", "p999_us", "max_us", "overrun_fraction"}
    assert r["cycles"] + r["missed_periods"] >= 250 and 0.0 <= r["overrun_fraction"] <= 1.0
    assert r["qp_failures"] == 0 and r["realtime"] == {"gc": "freeze"}
    # what took the CPU from the loop, counted over the run (the host's steal where /proc/stat has it)
    assert r["involuntary_switches"] >= 0 and (math.isnan(r["host_steal_ms"]) or r["host_steal_ms"] >= 0.0)
    m = bench_memory(2000)
    assert m["cycles"] == 2000 and m["rss_end_mb"] > 0 and abs(m["rss_growth_mb"]) < 50


def test_the_bench_loop_counts_a_stall_against_its_deadlines(monkeypatch: pytest.MonkeyPatch) -> None:
    """One 5.5 ms stall in a 1 kHz loop: a late cycle and the periods it took are overruns, and the cycle
    shows in the max. (A loop timed from its wake-up that dropped missed periods, or one that slept 1 ms
    after each cycle and drifted, passed the key test above: an audit at issue 15's stop 30.)"""
    import time as _time

    import forceskills.analysis.bench_loop as bl

    make = bl._dual_arm_cell

    def stalling(ts: float):  # type: ignore[no-untyped-def]
        cell, ctrl, retarget = make(ts)

        def retarget_once(k: int, every: int) -> None:
            if k == 200 + 150:  # the 150th timed cycle
                _time.sleep(0.0055)
            retarget(k, every)

        return cell, ctrl, retarget_once

    monkeypatch.setattr(bl, "_dual_arm_cell", stalling)
    r = bl.run_loop(0.3)
    assert r["late_cycles"] >= 1 and r["missed_periods"] >= 4, r
    assert r["max_us"] >= 5500.0 and r["overrun_fraction"] >= 5 / 300
    assert r["cycles"] == 300 and r["missed_periods"] <= 7  # the stall's periods skipped, not queued


def test_the_loaded_loop_shares_its_core_with_the_burner() -> None:
    """With a core for the loop the burner runs on it (the worst case), and the report says where each
    ran; the burner is stopped (an unpinned burner mostly ran on the other core: an audit)."""
    import os

    from forceskills.analysis.bench_loop import bench_loop_1khz, rss_mb
    from forceskills.runtime.realtime import RealtimeOptions

    core = min(os.sched_getaffinity(0))
    r = bench_loop_1khz(0.2, RealtimeOptions(cpu=core))
    assert r["loaded"]["burner_cpus"] == [core] and r["loaded"]["burners"] == 1
    assert r["idle"]["realtime"]["cpu"] == f"core {core}"
    assert r["loaded"]["process_cpus"] == sorted(os.sched_getaffinity(0))  # restored after the loop
    # RSS in MB (a kB figure read as MB would be a thousand times this process's peak)
    import resource

    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    assert 1.0 < rss_mb() <= peak_mb * 1.01


def test_a_program_runs_inside_a_realtime_section() -> None:
    """The executor's loop with the discipline on: the collector is off while it runs (idle collections
    between cycles) and back on after; the program's outcome is the one without it."""
    import numpy as np

    from forceskills.control import ReactiveForceController
    from forceskills.scenarios.cells import make_kinematic_cell
    from forceskills.scenarios.controller_scenarios import _right_arm_start
    from forceskills.skills import Program, State, Success, Wait, bind
    from forceskills.skills.executor import Executor

    robot, task, q0 = _right_arm_start()
    seen: list[bool] = []
    outs = []
    for rt in (None, RealtimeOptions()):
        ctrl = ReactiveForceController(robot, [task])
        cell = make_kinematic_cell(ctrl, q0).cell
        bound = bind(Program("w", (State("w", Wait(0.1)), Success("done"))), ctrl)
        ex = Executor(bound, cell, on_cycle=lambda info: seen.append(gc.isenabled()), realtime=rt)
        res = ex.run(1.0)
        assert res.success
        outs.append(np.array(cell.read()[0]))
        if rt is not None:
            assert ex.realtime_applied == {"gc": "freeze"}
    assert gc.isenabled()
    n = len(seen) // 2
    assert all(seen[:n]) and not any(seen[n:])
    assert np.array_equal(outs[0], outs[1])


def test_cpu_taken_gives_an_intervals_steal_in_whole_ticks_and_its_switches() -> None:
    from forceskills.runtime.realtime import CpuTaken

    a, b = CpuTaken(None, 1.0, 3), CpuTaken(None, 1.01, 5)  # one 10 ms tick: 1.01 - 1.0 is 0.0100000000000009
    assert b.since(a) == {"host_steal_ms": 10.0, "involuntary_switches": 2}
    now = CpuTaken.now()
    if os.path.exists("/proc/stat"):
        assert now.steal_s >= 0.0 and now.involuntary_switches >= 0
        later = CpuTaken.now()
        assert later.since(now)["host_steal_ms"] >= 0.0 and later.since(now)["involuntary_switches"] >= 0
