"""A Franka arm (FR3 or Panda) as a :class:`~forceskills.hal.RobotInterface`, over pylibfranka.

The session runs in a child process (:mod:`~forceskills.drivers.franka.io_loop`)
that talks to the robot at its 1 kHz; this object talks to that process
through two pipes with fixed-size records:

* :meth:`FrankaRobot.read` blocks until the state at the start of the next
  control period (every ``1000/rate_hz`` robot ticks) and returns it as a
  :class:`~forceskills.hal.Measurement`: ``q``, ``v`` (``dq``), ``tau`` the
  mean of the measured link-side joint torques ``tau_J`` over the period,
  ``tau_ext`` the robot's ``tau_ext_hat_filtered``, ``time`` the robot's time
  stamp. No state within ``link_timeout_s``: ``Health.fault =
  "communication"`` (the link is lost; ``read`` returns the last state at
  once from then on).
* :meth:`FrankaRobot.write` checks the reference (finite, inside the joint
  position and velocity limits) and sends it; a refused one is never sent:
  the arm brakes to rest and holds, ``Health.fault = "reference"``.
* :meth:`FrankaRobot.close` brakes, finishes the motion and ends the process.

``read``/``write`` never raise after set-up. Set-up failures (nothing at the
address, a refused connection, libfranka refusing real-time scheduling) raise
:class:`~forceskills.hal.LinkFailure` with one line.
"""

from __future__ import annotations

import array
import fcntl
import json
import math
import os
import subprocess
import sys
import termios
import time
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from forceskills.drivers.franka import wire
from forceskills.drivers.franka.limits import LIMITS, ReferenceCheck
from forceskills.drivers.franka.timing import WorkHistogram
from forceskills.errors import ConfigError
from forceskills.hal import Health, LinkFailure, Measurement
from forceskills.validation import check_number

#: libfranka's RobotMode values (franka/robot_state.h)
_MODE_USER_STOPPED = 5
_MODE_REFLEX = 4


@dataclass(frozen=True)
class FrankaConfig:
    """Session parameters (defaults suit a real arm; ``docs/franka.md``).

    ``rate_hz``: the controller's rate, a divisor of 1000 (1000 or 250 typical).
    ``latency_ticks``: ms the controller has to deliver each reference (1 ≤ L ≤
    max(1000/rate_hz, 20); default: the whole period, at least 3 ms). ``realtime``: ``"enforce"``
    (libfranka's default: SCHED_FIFO or fail) or ``"ignore"``.
    ``min_success_rate``: abort threshold on the control command success rate.
    ``link_timeout_s``: no state for this long is a lost link.
    ``joint_impedance``: stiffness of the robot's joint impedance controller
    (N·m/rad) set before control starts, None to leave it.
    """

    rate_hz: float = 250.0
    latency_ticks: int | None = None
    limits: str = "fr3"
    realtime: str = "enforce"
    min_success_rate: float = 0.9
    link_timeout_s: float = 0.1
    connect_timeout_s: float = 10.0
    max_coast_s: float = 0.02
    #: how far (s) the controller may fall behind the robot before old states are dropped (fault ``timing``)
    max_backlog_s: float = 0.02
    #: for this long after the first write the controller may fall further behind (up to 100
    #: periods) without a fault: its first steps are slow (lazy set-up of its solvers)
    warmup_s: float = 0.5
    q_margin: float = 0.0
    joint_impedance: tuple[float, ...] | None = None
    collision_thresholds: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    #: the module standing in for pylibfranka (tests only)
    backend: str | None = None

    def check(self) -> tuple[int, int]:
        """Every field within its range (ConfigError naming it): (ticks per period N, latency ticks L).
        Nothing reaches libfranka that it would refuse mid-run or send as a NaN."""
        N = self.ticks_per_period()
        lat = self.latency_ticks
        if lat is not None and (isinstance(lat, bool) or not isinstance(lat, (int, np.integer))):
            raise ConfigError(f"latency_ticks must be a whole number of ticks, got {lat!r}")
        L = max(N, 3) if lat is None else int(lat)
        if not 1 <= L <= max(N, 20):
            raise ConfigError(f"latency_ticks must be within 1..{max(N, 20)}, got {lat}")
        if self.limits not in LIMITS:
            raise ConfigError(f"unknown joint limits '{self.limits}' (valid: {', '.join(LIMITS)})")
        if self.realtime not in ("enforce", "ignore"):
            raise ConfigError(f"realtime must be 'enforce' or 'ignore', got '{self.realtime}'")
        for name, lo, hi, lo_open in (("min_success_rate", 0.0, 1.0, False), ("link_timeout_s", 0.0, 10.0, True),
                                      ("connect_timeout_s", 0.0, 600.0, True), ("max_coast_s", 0.0, 1.0, True),
                                      ("max_backlog_s", 0.0, 1.0, True), ("warmup_s", 0.0, 60.0, False),
                                      ("q_margin", 0.0, 0.5, False)):
            check_number(name, getattr(self, name), lo=lo, lo_open=lo_open, hi=hi)
        if self.joint_impedance is not None:
            check_vector("joint_impedance (N·m/rad)", self.joint_impedance, 7, positive=True)
        if self.collision_thresholds is not None:
            ct = self.collision_thresholds
            if not (isinstance(ct, (tuple, list)) and len(ct) == 2):
                raise ConfigError("collision_thresholds must be (7 joint torques, 6 wrench components)")
            check_vector("collision_thresholds' torques (N·m)", ct[0], 7, positive=True)
            check_vector("collision_thresholds' forces (N, N·m)", ct[1], 6, positive=True)
        return N, L

    def ticks_per_period(self) -> int:
        r = float(self.rate_hz)
        n = 1000.0 / r if r > 0 else float("nan")
        if not (r > 0 and abs(n - round(n)) < 1e-9 and 1 <= round(n) <= 100):
            raise ConfigError(f"rate_hz must divide the robot's 1000 Hz, got {self.rate_hz}")
        return int(round(n))


def check_vector(name: str, values: Any, n: int, positive: bool = False, biggest: float = math.inf) -> None:
    """``values``: a list, tuple or 1-D array of ``n`` finite numbers (not bools; each > 0 if
    ``positive``; of magnitude at most ``biggest``), else a ConfigError naming ``name``."""

    def number(x: object) -> bool:
        if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, float, np.integer, np.floating)):
            return False
        v = float(x)
        return math.isfinite(v) and abs(v) <= biggest and (v > 0 or not positive)

    seq = isinstance(values, (list, tuple)) or (isinstance(values, np.ndarray) and values.ndim == 1)
    if not (seq and len(values) == n and all(number(x) for x in values)):
        most = f" of at most {biggest:g}" if math.isfinite(biggest) else ""
        raise ConfigError(f"{name} must be {n} finite numbers{' > 0' if positive else ''}{most}, got {values!r}")


@dataclass
class FrankaStats:
    """The session's figures (``FrankaRobot.stats()``)."""

    ticks: int = 0
    missed_ticks: int = 0
    late_periods: int = 0
    overdue: int = 0
    lowest_success_rate: float = 1.0
    max_jerk: float = 0.0
    tick_work: dict[str, float] = field(default_factory=dict)
    controller_work: dict[str, float] = field(default_factory=dict)
    periods_skipped: int = 0
    dropped_records: int = 0
    limiter_ticks: int = 0
    max_state_gap_ticks: int = 0
    #: how far past a position limit a brake had to end (rad; 0: every brake stopped inside)
    brake_overrun_rad: float = 0.0
    fault: str = ""
    detail: str = ""

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


#: how long close() waits for the session process's figures after a lost link (s)
LOST_LINK_CLOSE_S = 0.05


class FrankaRobot:
    """A Franka arm through libfranka's joint impedance position control (see the module doc)."""

    def __init__(self, host: str, joint_names: tuple[str, ...] | list[str], config: FrankaConfig | None = None) -> None:
        cfg = config or FrankaConfig()
        N, L = cfg.check()
        if len(joint_names) != 7:
            raise ConfigError(f"a Franka arm has 7 joints, got {len(joint_names)} names")
        self.host = str(host)
        self.config = cfg
        self.joint_names = tuple(joint_names)
        self.period = N * 1e-3
        self.ticks_per_period = N
        self.latency_ticks = L
        self._check = ReferenceCheck(LIMITS[cfg.limits], margin=cfg.q_margin)
        self._in = wire.Record(wire.STATE_DTYPE)
        self._cmd = wire.Record(wire.CMD_DTYPE)
        self.health = Health()
        self._q = np.zeros(7)
        self._v = np.zeros(7)
        self._tau = np.zeros(7)
        self._tau_ext = np.zeros(7)
        self.measurement = Measurement(q=self._q, v=self._v, tau=self._tau, time=0.0, health=self.health,
                                       tau_ext=self._tau_ext)
        self.seq = -1
        self.periods_skipped = 0
        self._work = WorkHistogram()
        self._t_read = 0.0
        self._closed = False
        self._lost = False
        self._lowest_rate = 1.0
        self._stop_sent = False
        self._streaming = False
        self._synced = False
        self._nread = array.array("i", [0])
        self._writes = 0
        self._max_backlog = max(1, int(math.ceil(cfg.max_backlog_s / (N * 1e-3))))
        self._warmup_writes = int(math.ceil(cfg.warmup_s / (N * 1e-3)))
        self._stats: dict[str, Any] | None = None
        io_cfg = {"ticks_per_period": N, "latency_ticks": L, "limits": cfg.limits, "realtime": cfg.realtime,
                  "min_success_rate": cfg.min_success_rate, "max_coast_s": cfg.max_coast_s, "q_margin": cfg.q_margin,
                  "joint_impedance": None if cfg.joint_impedance is None else [float(x) for x in cfg.joint_impedance],
                  "collision_thresholds": None if cfg.collision_thresholds is None else
                  [[float(x) for x in part] for part in cfg.collision_thresholds],
                  "backend": cfg.backend}
        # a plain child process (not multiprocessing's spawn, which re-imports the caller's __main__)
        cmd_r, cmd_w = os.pipe()
        out_r, out_w = os.pipe()
        os.set_blocking(cmd_w, False)  # a stuck session never blocks the controller
        self._cmd_w = Connection(cmd_w, readable=False)
        self._out_r = Connection(out_r, writable=False)
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "forceskills.drivers.franka.io_loop", self.host, json.dumps(io_cfg),
                 str(cmd_r), str(out_w)],
                pass_fds=(cmd_r, out_w), stdin=subprocess.DEVNULL, close_fds=True)
        finally:
            os.close(cmd_r)
            os.close(out_w)
        self._await_ready(cfg.connect_timeout_s)

    # ------------------------------------------------------------------ set-up
    def _await_ready(self, timeout: float) -> None:
        t_end = time.monotonic() + timeout
        while True:
            left = t_end - time.monotonic()
            try:
                got = self._out_r.poll(max(0.0, left))
            except (EOFError, OSError):
                got = False
            if not got:
                alive = self._proc.poll() is None
                self._kill()
                why = "no answer" if alive else "the session process ended"
                raise LinkFailure(f"cannot reach the Franka robot at {self.host}: {why} within {timeout:g} s")
            try:
                self._out_r.recv_bytes_into(self._in.buf)
            except (EOFError, OSError):
                self._kill()
                raise LinkFailure(f"cannot reach the Franka robot at {self.host}: the session process ended") from None
            kind = int(self._in["kind"])
            if kind == wire.LINK:
                detail = self._in.text("detail").rstrip("\x00")
                self._kill()
                raise LinkFailure(f"cannot reach the Franka robot at {self.host}: {detail}")
            if kind == wire.READY:
                self._take(self._in)
                return

    # ------------------------------------------------------------------ loop
    def _take(self, r: wire.Record) -> None:
        self._q[:] = r["q"]
        self._v[:] = r["dq"]
        self._tau[:] = r["tau"]
        self._tau_ext[:] = r["tau_ext"]
        self.measurement.time = float(r["time"])
        h = self.health
        h.command_success_rate = float(r["success_rate"])
        # the lowest the session saw, in every record: stats() has it even when the session's figures are lost
        low = float(r["min_success_rate"])
        if low < self._lowest_rate:
            self._lowest_rate = low
        h.packets_lost = int(r["missed"])
        h.late = int(r["late"]) + self.periods_skipped
        mode = int(r["robot_mode"])
        h.motors_on = mode != _MODE_USER_STOPPED
        self.seq = int(r["seq"])

    def _lose(self, detail: str) -> None:
        self._lost = True
        h = self.health
        h.connected = False
        if not h.fault:
            h.fault = "communication"
            h.detail = detail

    def _backlog(self) -> int:
        """Records waiting in the pipe."""
        buf = self._nread
        fcntl.ioctl(self._out_r.fileno(), termios.FIONREAD, buf)
        return buf[0] // (wire.STATE_DTYPE.itemsize + 4)

    def read(self) -> Measurement:
        """The state at the start of the next control period (blocks until the robot's tick).

        Once streaming, every period's state is returned in order, so the
        controller steps once per robot period: after a slow cycle it catches
        up on the states that queued meanwhile (their references come late,
        which the I/O loop absorbs). More than ``max_backlog_s`` behind, the
        old states are dropped and the fault is ``timing`` (for ``warmup_s``
        after the first write: 100 periods behind). The session publishes
        period states from the first read on; before the first write, the
        newest state wins."""
        if self._lost or self._closed:
            return self.measurement
        conn, rec, h = self._out_r, self._in, self.health
        timeout = self.config.link_timeout_s
        states = 0
        fresh = False
        deadline = time.monotonic() + timeout
        try:
            if not self._synced:
                self._synced = True
                c = self._cmd
                c["kind"] = wire.SYNC
                self._cmd_w.send_bytes(c.buf)
            if self._streaming:
                backlog = self._backlog()
                limit = 100 if self._writes <= self._warmup_writes else self._max_backlog
                if backlog > limit:
                    drop = backlog - 1
                    for _ in range(drop):
                        conn.recv_bytes_into(rec.buf)
                        self._handle(rec)
                    self.periods_skipped += drop
                    if not h.fault:
                        h.fault = "timing"
                        h.detail = f"the controller fell {backlog} periods behind the robot"
            while True:
                if not conn.poll(max(0.0, deadline - time.monotonic())):
                    if states == 0:
                        self._lose(f"no state from the robot at {self.host} for {timeout:g} s")
                    break
                conn.recv_bytes_into(rec.buf)
                kind = self._handle(rec)
                if kind == wire.STATE:
                    states += 1
                elif kind == wire.CLOSED:
                    self._lose("the session ended")
                    break
                if states and self._streaming:
                    break
                if states and not conn.poll(0):
                    # before streaming: the queue drained, the next state is fresh (the queue may
                    # hold old ones only: the session drops new states while nobody reads)
                    if fresh:
                        break
                    fresh = True
        except (EOFError, OSError):
            self._lose(f"the session process for {self.host} ended")
        self._t_read = time.perf_counter()
        return self.measurement

    def _handle(self, rec: wire.Record) -> int:
        kind = int(rec["kind"])
        h = self.health
        if kind == wire.STATE:
            self._take(rec)
        elif kind == wire.FAULT and not h.fault:
            h.fault = rec.text("fault").rstrip("\x00")
            h.detail = rec.text("detail").rstrip("\x00")
        return kind

    def write(self, q_ref: np.ndarray, v_ref: np.ndarray) -> None:
        """Send the references for the end of this period; a refused one brakes the arm (fault ``reference``)."""
        if self._t_read:
            self._work.add(time.perf_counter() - self._t_read)
            self._t_read = 0.0
        if self._lost or self._closed:
            return
        h = self.health
        c = self._cmd
        if h.fault:
            if not self._stop_sent:  # a fault this side found (timing): the I/O loop brakes now, not
                self._stop_sent = True  # after coasting max_coast_s without references
                c["kind"] = wire.STOP
                try:
                    self._cmd_w.send_bytes(c.buf)
                except (BlockingIOError, EOFError, OSError):
                    pass
            return
        if getattr(q_ref, "shape", None) != (7,) or getattr(v_ref, "shape", None) != (7,):
            why = (f"a reference of the wrong shape (q {getattr(q_ref, 'shape', None)}, "
                   f"v {getattr(v_ref, 'shape', None)}; 7 joints)")
        else:
            why = self._check.position_velocity(q_ref, v_ref)
        try:
            if why:
                h.fault, h.detail = "reference", f"refused reference: {why}"
                self._stop_sent = True
                c["kind"] = wire.STOP
                self._cmd_w.send_bytes(c.buf)
                return
            c["kind"] = wire.REF
            c["seq"] = self.seq
            c["q"][:] = q_ref
            c["v"][:] = v_ref
            c["q0"][:] = self._q
            self._cmd_w.send_bytes(c.buf)
            self._streaming = True
            self._writes += 1
        except BlockingIOError:
            self._lose(f"the session for {self.host} takes no more commands")
        except (EOFError, OSError):
            self._lose(f"the session process for {self.host} ended")

    # ------------------------------------------------------------------ end
    def close(self, timeout: float = 5.0) -> None:
        """Brake to rest, finish the motion, end the session process (safe to call twice). After a lost
        link the process is given only ``LOST_LINK_CLOSE_S`` for its figures: it may sit in libfranka's
        own receive timeout, and nothing it could still send would reach the robot."""
        if self._closed:
            return
        self._closed = True
        if self._lost:  # not any communication fault: a low success rate still has a link to brake on
            timeout = min(timeout, LOST_LINK_CLOSE_S)
        try:
            c = self._cmd
            c["kind"] = wire.CLOSE
            os.set_blocking(self._cmd_w.fileno(), True)
            self._cmd_w.send_bytes(c.buf)
        except (EOFError, OSError):
            pass
        t_end = time.monotonic() + timeout
        try:
            while time.monotonic() < t_end and self._out_r.poll(max(0.0, t_end - time.monotonic())):
                msg = self._out_r.recv_bytes()
                if len(msg) != wire.STATE_DTYPE.itemsize:
                    self._stats = json.loads(msg.decode())
                    break
        except (EOFError, OSError, ValueError):
            pass
        try:
            self._proc.wait(max(0.1, t_end - time.monotonic()))
        except subprocess.TimeoutExpired:
            pass
        self._kill()

    def _kill(self) -> None:
        for stop in (self._proc.terminate, self._proc.kill):
            if self._proc.poll() is not None:
                break
            stop()
            try:
                self._proc.wait(1.0)
            except subprocess.TimeoutExpired:
                pass
        for conn in (self._cmd_w, self._out_r):
            try:
                conn.close()
            except OSError:
                pass

    def stats(self) -> FrankaStats:
        """The session's figures: the I/O loop's (after :meth:`close`) and the controller side's."""
        s = FrankaStats(controller_work=self._work.summary(), periods_skipped=self.periods_skipped,
                        fault=self.health.fault, detail=self.health.detail,
                        missed_ticks=self.health.packets_lost, lowest_success_rate=self._lowest_rate)
        if self._stats:
            for k in ("ticks", "missed_ticks", "late_periods", "overdue", "lowest_success_rate", "max_jerk",
                      "tick_work", "dropped_records", "limiter_ticks", "max_state_gap_ticks", "brake_overrun_rad"):
                setattr(s, k, self._stats.get(k, getattr(s, k)))
            if not s.fault and self._stats.get("fault"):
                s.fault, s.detail = self._stats["fault"], self._stats.get("detail", "")
        return s

    def __enter__(self) -> "FrankaRobot":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
