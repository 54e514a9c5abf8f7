"""The 1 kHz loop of a Franka session, in its own process (the robot's clock drives it).

Why a process: pylibfranka's ``readOnce`` blocks until the robot's next state
without releasing Python's GIL, so a 1 kHz thread would stall the controller
(and a lost link would freeze it for libfranka's 1 s UDP timeout). Here the
loop runs alone: ``readOnce`` → the period's state to the driver (every N
ticks) → the newest reference from the driver → the next sample of the
:class:`~forceskills.drivers.franka.interpolation.QuinticStream` → checked
against the joint limits → ``writeOnce``.

Schedule (fixed: it never slips). The driver's reference for period k
(computed from the state at tick kN) is due at command k·N + L + offset
(``latency_ticks`` L: the controller has L ms to deliver it) and
ends a segment of N ticks at its knot. A due reference always takes over
from the stream's present sample (C2 whatever the stream was doing). Without
a reference due when a segment ends, the stream coasts at constant velocity
(the controller's own path, extended). A reference that comes late
(``late``; after its knot: ``overdue``) is followed along its
constant-velocity extension to one period past its knot (at least N ticks
ahead), never squeezed into the ticks left; the next one takes over on time.
More than ``max_overdue_ticks`` late is fault ``timing``. The offset is the
first reference's lateness (the controller's first step is slow: lazy
set-up) plus the robot ticks this loop missed (the robot held the last
command for them; the stream goes on from it, one sample per answered
state); it is worked off one tick per period while the stream hardly
accelerates and the controller is ahead (at 1 kHz: two references merged
into one tick while the arm is slow). After
``max_coast_s`` without any reference the stream brakes (fault ``timing``).

Start. The controller's first step integrates from the measured q, the
stream from the robot's commanded q_d; the two differ by the servo's
tracking error (a fraction of a mrad). The difference δ₀ is added to the
references and faded out over ``blend_s`` (a smoothstep: velocity and
acceleration stay continuous); a δ₀ over ``start_tolerance`` rad is a fault.

Last stage: a :class:`~forceskills.drivers.franka.interpolation.RateLimiter`
keeps the velocity, acceleration and jerk the robot sees within its limits
(an admittance's acceleration steps are spread over a few ticks; otherwise
it sends the stream exactly); falling more than ``track_tolerance`` rad behind
the stream is fault ``reference``.

Faults end the motion smoothly: a sample outside the position or velocity
limits is never sent (the stream brakes from the last sample sent, fault
``reference``); a
control command success rate (the robot's, or the loop's own share of
answered states over the last 100) under ``min_success_rate`` brakes with
fault ``communication``; a libfranka exception ends the session with the
reflexes it names. The loop never prints.
"""

from __future__ import annotations

import importlib
import json
import math
import os
import re
import time
from typing import Any

import numpy as np

from forceskills.drivers.franka import wire
from forceskills.drivers.franka.interpolation import QuinticStream, RateLimiter
from forceskills.drivers.franka.limits import LIMITS, ReferenceCheck
from forceskills.drivers.franka.timing import WorkHistogram
from forceskills.runtime.realtime import RealtimeOptions, RealtimeSection

_REFLEX = re.compile(r'"([a-z0-9_]+)"')
RUN, BRAKE, HOLD = 0, 1, 2


def fault_name(exc: BaseException) -> str:
    """The reflex a libfranka exception names (the first of its list), else its kind."""
    names = _REFLEX.findall(str(exc))
    if names:
        return names[0]
    kind = type(exc).__name__
    if kind == "NetworkException":
        return "communication"
    if kind == "ControlException":
        return "control_exception"
    return "driver_error"


def _backend(cfg: dict[str, Any]) -> Any:
    """pylibfranka, or the module named by ``cfg["backend"]`` (tests: a fake robot)."""
    return importlib.import_module(cfg.get("backend") or "pylibfranka")


class _Loop:
    def __init__(self, cfg: dict[str, Any], lib: Any, ctrl: Any, cmd_conn: Any, out_conn: Any) -> None:
        self.lib, self.ctrl, self.cmd_conn, self.out_conn = lib, ctrl, cmd_conn, out_conn
        self.N = int(cfg["ticks_per_period"])
        self.L = int(cfg["latency_ticks"])
        #: periods the stream coasts without a reference before it brakes (fault timing)
        self.max_coast = max(1, int(math.ceil(float(cfg.get("max_coast_s", 0.02)) / (self.N * 1e-3))))
        #: joint speed (rad/s) under which two references may be merged into one tick (1 kHz)
        self.merge_speed = float(cfg.get("merge_speed", 0.02))
        self.min_rate = float(cfg.get("min_success_rate", 0.9))
        lim = LIMITS[cfg.get("limits", "fr3")]
        self.check = ReferenceCheck(lim, margin=float(cfg.get("q_margin", 0.0)))
        self.a_lim = np.array(lim.a_max)
        self.a_brake = self.a_lim * 0.5
        self.stream = QuinticStream(7, 1e-3)
        scale = float(cfg.get("limit_scale", 0.95))
        self.limiter = RateLimiter(np.array(lim.v_max) * scale, np.array(lim.a_max) * scale,
                                   np.array(lim.j_max) * scale, 1e-3)
        self.track_tol = float(cfg.get("track_tolerance", 0.01))
        self.out = wire.Record(wire.STATE_DTYPE)
        self.cmd = wire.Record(wire.CMD_DTYPE)
        self.work = WorkHistogram()
        self.n = 0  # command index = robot ticks since control started
        self.mode = RUN
        self.closing = False
        self.streaming = False  # a reference has arrived
        # references by period (a ring: the controller may be a few periods ahead of the schedule)
        self.ring = 64
        self.r_seq = np.full(self.ring, -1, dtype=np.int64)
        self.r_q = np.zeros((self.ring, 7))
        self.r_v = np.zeros((self.ring, 7))
        self.next_seq = 0
        self.pend_seq = 0
        self.pend_q = np.zeros(7)
        self.pend_v = np.zeros(7)
        self.prev_v_ref = np.zeros(7)
        self.a1 = np.zeros(7)
        self.coast = 0
        self.missed = 0
        self.late = 0
        self.overdue = 0
        self.rate = 1.0
        self.min_seen_rate = 1.0
        self.window = np.zeros(100, dtype=np.int8)
        self.win_sum = 0
        self.win_i = 0
        self.tau_sum = np.zeros(7)
        self.tau_n = 0
        self.next_pub = 0
        #: period states go to the driver from its first read on (before, nobody reads them)
        self.publishing = False
        self.last_p = np.zeros(7)
        self.last_v = np.zeros(7)
        self.last_a = np.zeros(7)
        self.sent = np.zeros(7)
        #: the velocity and acceleration of the positions sent (finite differences at the tick)
        self.wire_v = np.zeros(7)
        self.wire_a = np.zeros(7)
        self.max_jerk = 0.0
        self.fault = ""
        self.detail = ""
        self.dropped = 0
        self.max_gap = 0
        self.offset = 0
        #: ticks past its knot after which a reference is refused (fault timing)
        self.max_overdue = int(cfg.get("max_overdue_ticks", 5 * self.N + 20))
        self.delta0 = np.zeros(7)
        self.tmp = np.zeros(7)
        self.blend_start = 0
        self.blend_ticks = max(1, int(round(float(cfg.get("blend_s", 0.5)) * 1000)))
        self.start_tolerance = float(cfg.get("start_tolerance", 0.01))
        #: how far past a position limit the brake ends when it cannot stop in time (rad; 0: it can)
        self.brake_overrun = 0.0

    # -------------------------------------------------------------- reporting
    def _fill(self, st: Any) -> None:
        o = self.out
        o["q"][:] = st.q
        o["dq"][:] = st.dq
        o["tau_ext"][:] = st.tau_ext_hat_filtered
        o["q_cmd"][:] = self.stream.p
        o["time"] = st.time.to_sec()
        o["tick"] = self.n
        o["success_rate"] = self.rate
        o["min_success_rate"] = self.min_seen_rate
        o["missed"] = self.missed
        o["late"] = self.late
        o["slips"] = self.overdue
        o["robot_mode"] = int(st.robot_mode.value) if hasattr(st.robot_mode, "value") else int(st.robot_mode)

    def _publish(self, st: Any, kind: int) -> None:
        o = self.out
        self._fill(st)
        if self.tau_n:
            np.divide(self.tau_sum, self.tau_n, out=o["tau"])
        else:
            o["tau"][:] = st.tau_J
        self.tau_sum[:] = 0.0
        self.tau_n = 0
        o["kind"] = kind
        o["seq"] = self.n // self.N
        self._send()

    def _send(self) -> None:
        """One record to the driver; never blocks (the pipe is non-blocking and a record is one atomic
        write): when the driver has not read for a while, the record is dropped (it reads the newest)."""
        try:
            self.out_conn.send_bytes(self.out.buf)
        except BlockingIOError:
            self.dropped += 1
        except OSError:
            self.closing = True
            self._brake()

    def _set_fault(self, name: str, detail: str) -> None:
        if self.fault:
            return
        self.fault, self.detail = name, wire.one_line(detail)
        self.out.set_text("fault", name)
        self.out.set_text("detail", self.detail)
        self.out["kind"] = wire.FAULT
        self._send()

    def _brake(self) -> None:
        """To rest within the position limits: a joint that would pass one stops alone at a higher
        deceleration (up to the tracker's limits, which then send the brake as planned); one that
        cannot stop in time even so brakes at the limits and is reported (``brake_overrun_rad``)."""
        if self.mode == RUN:
            self.mode = BRAKE
            s, lim = self.stream, self.limiter
            s.plan_brake(self.a_brake, q_min=self.check.q_lo, q_max=self.check.q_hi, a_limit=lim.a_max,
                         j_limit=lim.j_max)
            if s.brake_joint >= 0:
                self.brake_overrun = s.brake_overrun
                self._set_fault("reference", f"joint {s.brake_joint + 1} cannot stop before its position "
                                f"limit: the brake ends {s.brake_overrun:.4f} rad past it")

    # -------------------------------------------------------------- commands
    def _commands(self) -> None:
        conn, cmd = self.cmd_conn, self.cmd
        try:
            while conn.poll(0):
                conn.recv_bytes_into(cmd.buf)
                kind = int(cmd["kind"])
                if kind == wire.REF:
                    seq = int(cmd["seq"])
                    i = seq % self.ring
                    self.r_seq[i] = seq
                    self.r_q[i] = cmd["q"]
                    self.r_v[i] = cmd["v"]
                    if not self.streaming:
                        self.next_seq = seq
                        self._start_streaming(seq, cmd["q0"])
                elif kind == wire.STOP:
                    self._brake()
                elif kind == wire.SYNC:
                    self.publishing = True
                    self.next_pub = (self.n // self.N + 1) * self.N
                elif kind == wire.CLOSE:
                    self.closing = True
                    self._brake()
        except (EOFError, OSError):  # the driver is gone: end the motion
            self.closing = True
            self._brake()

    def _start_streaming(self, seq: int, q0: np.ndarray) -> None:
        self.streaming = True
        # the first reference is on time by definition: the schedule starts when it arrives
        self.offset = max(0, self.n - (seq * self.N + self.L))
        np.subtract(self.stream.p, q0, out=self.delta0)
        self.blend_start = seq * self.N + self.L + self.offset
        big = float(np.max(np.abs(self.delta0)))
        if not big <= self.start_tolerance:  # a NaN is never within it
            self._set_fault("reference", f"the controller starts {big:.4f} rad away from the robot's commanded "
                            f"position (tolerance {self.start_tolerance:g} rad)")
            self._brake()

    def _blend(self, knot: int) -> None:
        """pend_q, pend_v + the start offset δ₀ at command index ``knot`` (faded by a smoothstep)."""
        u = (knot - self.blend_start) / self.blend_ticks
        if u >= 1.0:
            return
        u = max(u, 0.0)
        f = 1.0 - u * u * (3.0 - 2.0 * u)
        df = -6.0 * u * (1.0 - u) / (self.blend_ticks * 1e-3)
        np.multiply(self.delta0, f, out=self.tmp)
        self.pend_q += self.tmp
        np.multiply(self.delta0, df, out=self.tmp)
        self.pend_v += self.tmp

    def _due(self) -> bool:
        """Load the next reference into pend_* when it is due now; True if so."""
        seq = self.next_seq
        if self.r_seq[seq % self.ring] != seq:
            newer = self.r_seq[self.r_seq > seq]
            if newer.size == 0:
                return False
            # the driver dropped states (a timing fault): the next reference follows on as if it
            # were the one missed (the stream stays on the controller's path)
            new = int(newer.min())
            self.offset -= (new - seq) * self.N
            seq = self.next_seq = new
        if seq * self.N + self.L + self.offset > self.n:
            return False
        i = seq % self.ring
        self.pend_seq = seq
        self.pend_q[:] = self.r_q[i]
        self.pend_v[:] = self.r_v[i]
        return True

    def _calm(self) -> bool:
        """The stream accelerates at under a quarter of the limit (a shorter segment is harmless)."""
        np.abs(self.stream.a, out=self.tmp)
        self.tmp -= 0.25 * self.a_lim
        return bool(self.tmp.max() < 0.0)

    def _schedule(self) -> None:
        if self.mode != RUN or not self.streaming:
            return
        N, n, s = self.N, self.n, self.stream
        if self._due():
            start = self.pend_seq * N + self.L + self.offset
            knot = start + N
            nxt = self.pend_seq + 1
            if n == start and self.offset > 0 and self.r_seq[nxt % self.ring] == nxt and self._calm():
                # ahead of a late-started schedule: one tick shorter (while the stream hardly
                # accelerates), until the latency is back to L; at one tick per period, while
                # the arm is slow, the next reference is taken at once instead
                if N >= 2:
                    self.offset -= 1
                    knot -= 1
                elif float(np.max(np.abs(self.pend_v))) < self.merge_speed:
                    self.offset -= 1
                    i = nxt % self.ring
                    self.pend_seq = nxt
                    self.pend_q[:] = self.r_q[i]
                    self.pend_v[:] = self.r_v[i]
            if n == start:  # on time: to the knot
                ticks = knot - n
                np.subtract(self.pend_v, self.prev_v_ref, out=self.a1)
                self.a1 /= N * 1e-3
                a1 = self.a1
            elif n - knot > self.max_overdue:
                self._set_fault("timing", f"a reference came {n - start} ms after it was due")
                self._brake()
                return
            else:
                # late: to its constant-velocity extension one period past its knot (or N ticks from
                # now when even that is near), never squeezed into the few ticks left; the next
                # reference, due at this one's knot, takes over from wherever the stream is then
                self.late += 1
                if n >= knot:
                    self.overdue += 1
                t_end = max(knot + N, n + N)
                ticks = t_end - n
                self.tmp[:] = self.pend_v
                self.tmp *= (t_end - knot) * 1e-3
                self.pend_q += self.tmp
                a1 = None
            self._blend(n + ticks)
            s.plan(self.pend_q, self.pend_v, a1, ticks)
            self.prev_v_ref[:] = self.pend_v
            self.next_seq = self.pend_seq + 1
            self.coast = 0
            return
        if s.done:
            self.coast += 1
            if self.coast > self.max_coast:
                self._set_fault("timing", f"no reference from the controller for {self.coast} periods")
                self._brake()
            else:
                s.plan_coast(N)

    # -------------------------------------------------------------- one tick
    def _tick(self, st: Any, ticks: int) -> Any:
        if ticks > self.max_gap:
            self.max_gap = ticks
        if ticks > 1:
            # states this loop did not answer: the robot kept the last command, so the stream (one
            # sample per answered state, continuous as the robot receives it) is that much behind the
            # schedule: re-base the schedule on it
            self.missed += ticks - 1
            if self.streaming:
                self.offset += ticks - 1
        for _ in range(min(max(ticks, 1), 100)):
            w = self.window
            miss = 1 if _ < ticks - 1 else 0
            self.win_sum += miss - int(w[self.win_i])
            w[self.win_i] = miss
            self.win_i = (self.win_i + 1) % 100
        self.n += max(ticks, 1)
        self.rate = min(float(st.control_command_success_rate), 1.0 - self.win_sum / 100.0)
        if self.rate < self.min_seen_rate:
            self.min_seen_rate = self.rate
        self.tau_sum += st.tau_J
        self.tau_n += 1
        if self.publishing and self.n >= self.next_pub:
            self._publish(st, wire.STATE)
            self.next_pub = (self.n // self.N + 1) * self.N
        self._commands()
        if self.mode == RUN and self.streaming and self.rate < self.min_rate:
            self._set_fault("communication", f"control command success rate {self.rate:.2f} "
                            f"under the threshold {self.min_rate:.2f}")
            self._brake()
        self._schedule()
        s, lim = self.stream, self.limiter
        self.last_p[:] = s.p
        self.last_v[:] = s.v
        self.last_a[:] = s.a
        s.step()
        if self.mode == RUN:
            why = self.check.position_velocity(s.p, s.v)
            if why:  # never sent: brake from the last sample that was
                s.p[:] = self.last_p
                s.v[:] = self.last_v
                s.a[:] = self.last_a
                self._set_fault("reference", f"refused reference sample: {why}")
                self._brake()
                s.step()
        elif self.mode == BRAKE and s.done:
            self.mode = HOLD
        lim.step(s.p)
        if lim.deviation > self.track_tol and self.mode == RUN:
            self._set_fault("reference", f"the references ask for more than the joint limits allow: "
                            f"{lim.deviation:.4f} rad behind them")
            self._brake()
        why = self.check.position_velocity(lim.p, lim.v)
        if why and self.mode != RUN and self.brake_overrun > 0.0 and np.all(np.isfinite(lim.p)):
            # a brake that cannot stop before a position limit: let it finish at the acceleration and
            # jerk limits (the arm's own limit reflex acts); freezing here is a velocity step
            why = ""
        if why:  # the tracker itself would leave the limits: hold where it is (and say why)
            lim.p[:] = self.sent
            lim.v[:] = 0.0
            lim.a[:] = 0.0
            self._set_fault("reference", f"refused command: {why}")
            self._brake()
        # the jerk of what goes on the wire (the robot's finite differences), the hold above included
        wv, wa, t = self.wire_v, self.wire_a, self.tmp
        np.subtract(lim.p, self.sent, out=t)
        t /= 1e-3
        np.subtract(t, wv, out=wv)  # Δv
        wv /= 1e-3  # a_new
        np.subtract(wv, wa, out=wa)  # Δa
        np.abs(wa, out=wa)
        j = float(wa.max()) / 1e-3
        if j > self.max_jerk and self.n > 2:  # the first ticks start from rest by definition
            self.max_jerk = j
        wa[:] = wv  # a_new
        wv[:] = t  # v_new
        self.sent[:] = lim.p
        cmd = self.lib.JointPositions(lim.p.tolist())
        if self.closing and self.mode == HOLD:
            cmd.motion_finished = True
        return cmd

    def run(self, st: Any) -> None:
        ctrl = self.ctrl
        self.stream.reset(np.asarray(st.q_d, dtype=float))
        self.limiter.reset(self.stream.p)
        self.sent[:] = self.stream.p
        self._publish(st, wire.READY)
        self.next_pub = self.N
        first = True
        # the 1 kHz loop's real-time discipline: the collector held off, young collections after each
        # tick's command is out (docs/realtime.md)
        rt = RealtimeSection(RealtimeOptions())
        rt.__enter__()
        try:
            while True:
                if first:
                    ticks, first = 1, False
                else:
                    st, dur = ctrl.readOnce()
                    ticks = int(round(dur.to_sec() * 1000.0))
                t0 = time.perf_counter()
                cmd = self._tick(st, ticks)
                ctrl.writeOnce(cmd)
                self.work.add(time.perf_counter() - t0)
                if cmd.motion_finished:
                    break
                rt.idle()
        except Exception as exc:  # libfranka: a reflex, a lost link
            self._fill_safe(st)
            self._set_fault(fault_name(exc), str(exc))
            self._wait_close()
        finally:
            rt.__exit__(None, None, None)

    def _fill_safe(self, st: Any) -> None:
        try:
            self._fill(st)
        except Exception:  # noqa: BLE001 - a state we cannot read is no reason to hide the fault
            pass

    def _wait_close(self, timeout: float = 30.0) -> None:
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            try:
                if self.cmd_conn.poll(0.05):
                    self.cmd_conn.recv_bytes_into(self.cmd.buf)
                    if int(self.cmd["kind"]) == wire.CLOSE:
                        return
            except (EOFError, OSError):
                return

    def stats(self) -> dict[str, Any]:
        return {"ticks": self.n, "missed_ticks": self.missed, "late_periods": self.late, "overdue": self.overdue,
                "lowest_success_rate": self.min_seen_rate, "max_jerk": self.max_jerk,
                "limiter_ticks": self.limiter.saturated, "dropped_records": self.dropped,
                "max_state_gap_ticks": self.max_gap, "tick_work": self.work.summary(),
                "brake_overrun_rad": self.brake_overrun, "fault": self.fault,
                "detail": self.detail}


def main(host: str, cfg: dict[str, Any], cmd_conn: Any, out_conn: Any) -> None:
    """The I/O process: connect, start joint impedance position control, run, report (never raises)."""
    out = wire.Record(wire.STATE_DTYPE)
    try:
        lib = _backend(cfg)
        rt = lib.RealtimeConfig.kEnforce if cfg.get("realtime", "ignore") == "enforce" else lib.RealtimeConfig.kIgnore
        robot = lib.Robot(host, rt)
        if cfg.get("collision_thresholds") is not None:
            tq, fc = cfg["collision_thresholds"]
            robot.set_collision_behavior(list(tq), list(tq), list(fc), list(fc))
        if cfg.get("joint_impedance") is not None:
            robot.set_joint_impedance(list(cfg["joint_impedance"]))
        ctrl = robot.start_joint_position_control(lib.ControllerMode.JointImpedance)
        st, _ = ctrl.readOnce()
        # the stream starts from q_d and holds there: a garbled first state would put its NaN on the
        # wire (nothing is written: libfranka's own timeout stops the arm, which has not moved yet)
        if not (np.all(np.isfinite(np.asarray(st.q_d, dtype=float)))
                and np.all(np.isfinite(np.asarray(st.q, dtype=float)))):
            raise ValueError("the robot's first state is not finite (q or q_d): no motion started")
    except Exception as exc:  # noqa: BLE001 - every set-up failure is one line to the driver
        out["kind"] = wire.LINK
        out.set_text("fault", "communication")
        out.set_text("detail", wire.one_line(f"{type(exc).__name__}: {exc}"))
        try:
            out_conn.send_bytes(out.buf)
        except OSError:
            pass
        return
    loop = _Loop(cfg, lib, ctrl, cmd_conn, out_conn)
    loop.run(st)
    stats = loop.stats()
    del ctrl
    try:
        os.set_blocking(out_conn.fileno(), True)
        loop.out["kind"] = wire.CLOSED
        out_conn.send_bytes(loop.out.buf)
        out_conn.send_bytes(json.dumps(stats).encode())
    except OSError:
        pass


if __name__ == "__main__":  # the driver starts this module as its I/O process
    import os
    import signal
    import sys
    from multiprocessing.connection import Connection

    # Ctrl-C reaches the whole process group: this loop brakes when the driver's pipe closes (the
    # driver's close(), or the controller's process ending), not in the middle of readOnce
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    _host, _cfg, _cmd_fd, _out_fd = sys.argv[1], json.loads(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
    os.set_blocking(_out_fd, False)
    main(_host, _cfg, Connection(_cmd_fd, writable=False), Connection(_out_fd, readable=False))
