"""A fake YuMi controller: the EGM client side of both arms, a robot-side law, and a plant behind it.

Per tick k (the robot's cycle, ``period``):

1. the plant's state q_k (and torques) is read;
2. each arm sends an ``EgmRobot`` (feedback q_k in degrees, time stamp,
   motor/MCI/RAPID states) from its own socket to the PC's port of that arm,
   and a torque datagram to the torque port;
3. replies are collected: in *realtime* mode until the next tick's wall-clock
   time, in *lockstep* mode until each arm that sent a valid datagram has had
   its reply (no wall clock: the next tick follows the reply);
4. each arm uses at most the newest ``EgmSensor`` that arrived during the
   tick, else keeps its last reference, and the robot-side law moves the plant
   to q_{k+1}.

Robot-side law (``mode = "law"``, position guidance): per joint
speed = k·(q_ref − q) + q̇_ref, with the correction k·(q_ref − q) clamped to
``max_speed_deviation`` (RAPID's ``\\MaxSpeedDeviation``), the reference
taken ``lag_ticks`` ticks late, and a first-order low-pass at ``lowpass_hz``;
speeds clamped to the joint limits. ``mode = "transparent"``: the plant gets
the newest reference itself (no law, no lag).

Session traps, as EGM has them: the session ends (MCI state STOPPED, the
datagrams keep coming) when every joint stays within ``convergence_deg`` of
its reference for ``cond_time_s`` (``EGMRunJoint ... \\CondTime``), or when no
reply came for ``comm_timeout_s`` after the first one (``\\CommTimeout``).
"""

from __future__ import annotations

import json
import math
import os
import select
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from forceskills.drivers.abb_egm import proto
from forceskills.drivers.abb_egm import torque_stream as tq
from forceskills.drivers.abb_egm.codec import ARMS, BadDatagram, SensorReference, decode_sensor, encode_robot
from forceskills.drivers.abb_egm.config import DEFAULT_PORTS, ROBOT_PERIOD
from forceskills.drivers.abb_egm.fake.faults import FaultPlan
from forceskills.drivers.abb_egm.side_channel import MAX_BYTES, CommandOrder, handle
from forceskills.errors import ConfigError

#: a fixed epoch for the feedback clock (µs since 1970), so lockstep runs repeat exactly
EPOCH_US = 1_700_000_000_000_000
#: lockstep: how long a datagram that gets no reply is given to reach the PC before the next tick (s)
LOCKSTEP_SETTLE_S = 0.010
#: ticks a restarting robot reports motors off and RAPID stopped before it goes silent
RESTART_NOTICE_TICKS = 3


@dataclass
class FakeConfig:
    host: str = "127.0.0.1"
    #: the PC's ports (left, right), the torque port (None: no torque stream), the side-channel port the
    #: fake listens on (None: none; 0: any free port)
    pc_ports: tuple[int, int] = DEFAULT_PORTS
    torque_port: int | None = None
    side_port: int | None = None
    period: float = ROBOT_PERIOD
    mode: str = "law"  # or "transparent"
    clock: str = "realtime"  # or "lockstep"
    #: robot-side law: position gain (1/s), speed-correction clamp (deg/s), lag (ticks), low-pass (Hz)
    gain: float = 25.0
    max_speed_deviation: float = 60.0
    lag_ticks: int = 3
    lowpass_hz: float = 20.0
    #: session traps
    convergence_deg: float = 0.5
    cond_time_s: float = 1.0e6
    comm_timeout_s: float = 1.0
    #: stop after this many ticks (None: until stop())
    ticks: int | None = None
    #: lockstep: give up waiting for a reply after this long (s; a safety net, counted)
    lockstep_timeout_s: float = 2.0
    #: the torque stream's stamps: feedback time + this offset (µs); 0 = stamped with the EGM clock
    torque_clock_offset_us: int = 0
    epoch_us: int = EPOCH_US
    faults: FaultPlan = field(default_factory=FaultPlan)
    #: keep q of every tick (for tests)
    record: bool = False
    #: stop when this process (the launcher) is gone (checked twice a second)
    parent_pid: int | None = None

    def __post_init__(self) -> None:
        if self.mode not in ("law", "transparent"):
            raise ConfigError(f"egm-fake mode must be 'law' or 'transparent', got '{self.mode}'")
        if self.clock not in ("realtime", "lockstep"):
            raise ConfigError(f"egm-fake clock must be 'realtime' or 'lockstep', got '{self.clock}'")
        for name in ("period", "gain", "max_speed_deviation", "lowpass_hz", "convergence_deg", "cond_time_s",
                     "comm_timeout_s", "lockstep_timeout_s"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"egm-fake {name} must be positive, got {v}")
        if self.lag_ticks < 0:
            raise ConfigError("egm-fake lag_ticks must be >= 0")
        if self.ticks is not None and self.ticks < 1:
            raise ConfigError(f"egm-fake ticks must be at least 1, got {self.ticks}")
        named = [("the left arm's port", self.pc_ports[0], 1), ("the right arm's port", self.pc_ports[1], 1),
                 ("the torque port", self.torque_port, 1), ("the side-channel port", self.side_port, 0)]
        for what, port, lo in named:
            if port is not None and not lo <= int(port) <= 65535:
                raise ConfigError(f"egm-fake: {what} must be in [{lo}, 65535], got {port}")
        taken = [(w, p) for w, p, _ in named[:3] if p is not None]
        for i, (what, port) in enumerate(taken):
            for other, port2 in taken[:i]:
                if port == port2:
                    raise ConfigError(f"egm-fake: {what} and {other} are both {port}: each stream needs its own")
        try:
            socket.getaddrinfo(self.host, None, socket.AF_INET, socket.SOCK_DGRAM)
        except (socket.gaierror, UnicodeError) as exc:
            raise ConfigError(f"egm-fake: cannot use the host '{self.host}': {exc}") from None


@dataclass
class _ArmState:
    name: str
    index: slice
    pc_addr: tuple[str, int]
    sock: socket.socket
    seqno: int = 0
    ref: SensorReference = field(default_factory=SensorReference)
    has_ref: bool = False
    #: the newest valid reference that arrived during this tick
    inbox_q: np.ndarray = field(default_factory=lambda: np.zeros(7))
    inbox_v: np.ndarray = field(default_factory=lambda: np.zeros(7))
    inbox: bool = False
    last_ref_tick: int | None = None
    lag: deque = field(default_factory=deque)
    speed: np.ndarray = field(default_factory=lambda: np.zeros(7))
    conv_ticks: int = 0
    motors_on: bool = True
    mci: int = proto.MCI_RUNNING
    rapid: int = proto.RAPID_RUNNING
    convergence_met: bool = False
    down_until: int = -1
    notice_until: int = -1
    expect: bool = False
    unanswerable: bool = False
    got: bool = False
    held: bytes | None = None
    pipeline: deque = field(default_factory=deque)
    # counters
    sent: int = 0
    replies: int = 0
    replies_bad: int = 0
    replies_dropped: int = 0
    nonfinite_received: int = 0
    sessions: int = 1
    ended_by: str = ""


def _op(request: bytes) -> object:
    """The ``op`` of a side-channel request (None if it is not a JSON object)."""
    try:
        req = json.loads(request.decode("utf-8"))
    except ValueError:
        return None
    return req.get("op") if isinstance(req, dict) else None


class FakeYuMi:
    """The fake controller around a plant (a RobotInterface with 14 YuMi joints, left arm first)."""

    def __init__(self, plant, config: FakeConfig | None = None, robot_model=None) -> None:
        self.cfg = cfg = config or FakeConfig()
        self.plant = plant
        if len(plant.joint_names) != 14:
            raise ConfigError(f"the fake YuMi needs a 14-joint plant, got {len(plant.joint_names)}")
        if not math.isclose(float(plant.period), cfg.period, rel_tol=1e-12):
            raise ConfigError(f"the plant's period {plant.period} differs from the fake's {cfg.period}")
        if robot_model is None:
            robot_model = getattr(plant, "model", None)
        if robot_model is None:
            from forceskills.robots import load_robot

            robot_model = load_robot("yumi")
        self._v_max = np.asarray(robot_model.v_max, dtype=float)
        self.faults = cfg.faults
        self.arms = [self._new_arm(i, name) for i, name in enumerate(ARMS)]
        self._tsock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM) if cfg.torque_port is not None else None
        self.side = None
        if cfg.side_port is not None:
            self.side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.side.bind((cfg.host, int(cfg.side_port)))
            self.side.setblocking(False)
        self.side_port = None if self.side is None else self.side.getsockname()[1]
        self._msg_out = proto.EgmRobot()
        self._msg_in = proto.EgmSensor()
        self._scratch = SensorReference()
        self._deferred: list[tuple[_ArmState, bytes]] = []
        self._settle = False
        self._sent_now = False
        self._wrong = proto.EgmSensor()
        self._cmd_q = np.zeros(14)
        self._cmd_v = np.zeros(14)
        self._alpha = 1.0 - math.exp(-2.0 * math.pi * cfg.lowpass_hz * cfg.period)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.tick = 0
        self.lockstep_timeouts = 0
        self.side_requests = 0
        #: gripper commands applied in the client's order, a stale copy acknowledged and not applied
        self.side_order = CommandOrder()
        #: looks answered later (FaultPlan.look_delay_ticks): (due tick, reply, address)
        self._looks_due: list[tuple[int, bytes, object]] = []
        self.looks_delayed = 0
        self.late_ticks = 0
        self.torque_sent = 0
        self.q_log: list[np.ndarray] = []
        self.error: BaseException | None = None
        self._closed = False
        self._parent_checked = 0.0

    def _new_arm(self, i: int, name: str) -> _ArmState:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind((self.cfg.host, 0))
        s.setblocking(False)
        return _ArmState(name=name, index=slice(7 * i, 7 * i + 7),
                         pc_addr=(self.cfg.host, int(self.cfg.pc_ports[i])), sock=s)

    # ------------------------------------------------------------------ running
    def start(self) -> FakeYuMi:
        """Run in a background thread (tests); :meth:`stop` ends it."""
        self._thread = threading.Thread(target=self._run_guarded, name="egm-fake", daemon=True)
        self._thread.start()
        return self

    def _run_guarded(self) -> None:
        try:
            self.run()
        except BaseException as exc:  # reported by join()
            self.error = exc

    def stop(self) -> None:
        self._stop.set()

    def join(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)
            if self._thread.is_alive():
                raise RuntimeError("the fake EGM controller did not stop")
        if self.error is not None:
            raise self.error

    def close(self) -> None:
        """Stop, join and close every socket (safe to call twice)."""
        self.stop()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(5.0)
        if self._closed:
            return
        self._closed = True
        for a in self.arms:
            a.sock.close()
        if self._tsock is not None:
            self._tsock.close()
        if self.side is not None:
            self.side.close()

    def run(self) -> None:
        """Tick until ``ticks`` are done or :meth:`stop` is called."""
        cfg = self.cfg
        t0 = time.monotonic()
        while not self._stop.is_set() and (cfg.ticks is None or self.tick < cfg.ticks):
            if self._orphaned():
                break
            self._send_phase()
            if self._looks_due:
                self._answer_looks()
            if cfg.clock == "lockstep":
                self._wait_lockstep()
            else:
                target = t0 + (self.tick + 1) * cfg.period
                if time.monotonic() > target:
                    self.late_ticks += 1
                self._wait_until(target)
            self._robot_step()
            self.tick += 1

    def _orphaned(self) -> bool:
        """The launcher is gone (``parent_pid`` set): stop rather than stream to nobody."""
        if self.cfg.parent_pid is None:
            return False
        now = time.monotonic()
        if now - self._parent_checked < 0.5:
            return False
        self._parent_checked = now
        if os.getppid() != self.cfg.parent_pid:
            self._stop.set()
            return True
        return False

    # ------------------------------------------------------------------ output
    def _send_phase(self) -> None:
        cfg, f, k = self.cfg, self.faults, self.tick
        m = self.plant.read()
        if cfg.record:
            self.q_log.append(np.array(m.q))
        t_us = cfg.epoch_us + int(round(k * cfg.period * 1e6))
        restart = f.restart_at(k)
        for arm in self.arms:
            arm.expect = arm.got = False
            arm.inbox = False
            if restart is not None:
                arm.notice_until = k + RESTART_NOTICE_TICKS
                arm.down_until = k + RESTART_NOTICE_TICKS + restart[1]
            if k == arm.down_until:
                self._new_session(arm)
            if arm.notice_until > k:
                arm.motors_on, arm.rapid, arm.mci = False, proto.RAPID_STOPPED, proto.MCI_STOPPED
            elif arm.down_until > k:
                continue  # RAPID stopped: the UdpUc device sends nothing
            if arm.name == "left" and f._in(f.silent_left, k):
                continue  # this arm's device sends nothing this tick
            q = np.array(m.q[arm.index])
            if k in f.nan_feedback and arm.name == "left":
                q[0] = math.nan
            arm.seqno += 1
            payload = encode_robot(self._msg_out, arm.seqno - 1, t_us, q,
                                   planned=arm.ref.q if arm.has_ref else None, motors_on=arm.motors_on,
                                   mci_state=arm.mci, rapid_state=arm.rapid, convergence_met=arm.convergence_met)
            valid = not (k in f.nan_feedback and arm.name == "left")
            if k in f.garbage:
                payload = f.garbage_bytes() if arm.name == "left" else self._wrong_type()
                valid = False
            if self._tsock is not None and m.tau is not None and not f.drop_to_pc(k):
                stamp = t_us + cfg.torque_clock_offset_us
                self._tsock.sendto(tq.encode(arm.name, arm.seqno, stamp, m.tau[arm.index]),
                                   (cfg.host, int(cfg.torque_port)))  # type: ignore[arg-type]
                self.torque_sent += 1
            if f.delay_to_pc_ticks:
                arm.pipeline.append((payload, valid))
                if len(arm.pipeline) <= f.delay_to_pc_ticks:
                    continue
                payload, valid = arm.pipeline.popleft()
            self._emit(arm, payload, valid)

    def _wrong_type(self) -> bytes:
        w = self._wrong
        w.Clear()
        w.header.seqno = 1
        w.header.mtype = proto.MSGTYPE_CORRECTION
        w.planned.joints.joints.extend([0.0] * 6)
        w.planned.externalJoints.joints.append(0.0)
        return w.SerializeToString()

    def _emit(self, arm: _ArmState, payload: bytes, valid: bool) -> None:
        """Send one tick's datagram through the faults of the robot-to-PC direction."""
        f, k = self.faults, self.tick
        if arm.held is not None:  # a held-back datagram goes out after this one: reordered
            held, arm.held = arm.held, None
        else:
            held = None
        self._sent_now = False
        if f.drop_to_pc(k):
            valid = False
        elif valid and f.draw(f.reorder) and held is None:
            arm.held = payload
            valid = False
        else:
            self._sent_now = True
            if valid and f.draw(f.corrupt):
                payload = f.corrupted(payload)
                valid = False
            self._sendto(arm, payload)
            if f.draw(f.duplicate):
                self._sendto(arm, payload)
        arm.expect = valid
        arm.unanswerable = sent_bad = not valid and self._sent_now
        if sent_bad:
            self._settle = True
        if held is not None:
            self._deferred.append((arm, held))
            if self.cfg.clock == "realtime":
                self._flush_deferred()

    def _flush_deferred(self) -> None:
        for arm, payload in self._deferred:
            self._sendto(arm, payload)
        self._deferred.clear()

    def _sendto(self, arm: _ArmState, payload: bytes) -> None:
        try:
            arm.sock.sendto(payload, arm.pc_addr)
            arm.sent += 1
        except OSError:
            pass

    def _new_session(self, arm: _ArmState) -> None:
        """A new EGM session: another source port, seqno from 0, no reference yet."""
        arm.sock.close()
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind((self.cfg.host, 0))
        s.setblocking(False)
        arm.sock = s
        arm.seqno = 0
        arm.has_ref = False
        arm.last_ref_tick = None
        arm.lag.clear()
        arm.speed[:] = 0.0
        arm.conv_ticks = 0
        arm.motors_on, arm.rapid, arm.mci = True, proto.RAPID_RUNNING, proto.MCI_RUNNING
        arm.convergence_met = False
        arm.sessions += 1
        arm.ended_by = ""

    # ------------------------------------------------------------------ input
    def _sockets(self) -> list:
        socks = [a.sock for a in self.arms]
        if self.side is not None:
            socks.append(self.side)
        return socks

    def _serve(self, timeout: float) -> None:
        """Wait up to ``timeout`` (s) for datagrams and take everything queued."""
        try:
            ready, _, _ = select.select(self._sockets(), [], [], max(0.0, timeout))
        except (OSError, ValueError):
            return
        for s in ready:
            if s is self.side:
                self._serve_side()
                continue
            for arm in self.arms:
                if arm.sock is s:
                    self._take_replies(arm)

    def _serve_side(self) -> None:
        assert self.side is not None
        while True:
            try:
                data, addr = self.side.recvfrom(MAX_BYTES)
            except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                return
            self.side_requests += 1
            reply = handle(data, getattr(self.plant, "grippers", None), getattr(self.plant, "poses", None),
                           getattr(self.plant, "side_ops", None), self.side_order)
            if self.faults.look_delay_ticks and _op(data) == "named_pose":
                self._looks_due.append((self.tick + self.faults.look_delay_ticks, reply, addr))
                self.looks_delayed += 1
                continue
            self._side_send(reply, addr)

    def _side_send(self, reply: bytes, addr) -> None:
        assert self.side is not None
        try:
            self.side.sendto(reply, addr)
        except OSError:
            pass

    def _answer_looks(self) -> None:
        """Send the delayed looks that are due at this tick."""
        due = [x for x in self._looks_due if x[0] <= self.tick]
        if due:
            self._looks_due = [x for x in self._looks_due if x[0] > self.tick]
            for _, reply, addr in due:
                self._side_send(reply, addr)

    def _take_replies(self, arm: _ArmState) -> None:
        f, k = self.faults, self.tick
        while True:
            try:
                data = arm.sock.recv(65536)
            except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                return
            arm.got = True
            try:
                decode_sensor(self._msg_in, data, self._scratch)
            except BadDatagram:
                arm.replies_bad += 1
                continue
            arm.replies += 1
            if self._scratch.nonfinite:
                arm.nonfinite_received += 1
                continue
            if f.drop_to_robot(k):
                arm.replies_dropped += 1
                continue
            arm.inbox_q[:] = self._scratch.q
            arm.inbox_v[:] = self._scratch.v
            arm.inbox = True

    def _wait_lockstep(self) -> None:
        """Until every expected reply is in; after a datagram the PC will not answer (garbage, NaN), also a
        short settle, so that it reaches the PC alone rather than being superseded by the next tick's."""
        end = time.monotonic() + self.cfg.lockstep_timeout_s
        while any(a.expect and not a.got for a in self.arms) and not self._stop.is_set() and not self._orphaned():
            left = end - time.monotonic()
            if left <= 0:
                self.lockstep_timeouts += 1
                break
            self._serve(min(left, 0.05))  # stop() is seen within 50 ms
        if self._settle:
            self._settle = False
            settle = time.monotonic() + LOCKSTEP_SETTLE_S
            while time.monotonic() < settle:
                self._serve(settle - time.monotonic())
        self._serve(0.0)
        if self._deferred:
            self._flush_deferred()

    def _wait_until(self, target: float) -> None:
        while True:
            left = target - time.monotonic()
            if left <= 0:
                self._serve(0.0)
                return
            self._serve(left)

    # ------------------------------------------------------------------ the robot
    def _robot_step(self) -> None:
        cfg, k = self.cfg, self.tick
        m = self.plant.read()
        q_now = m.q
        for arm in self.arms:
            i = arm.index
            running = arm.motors_on and arm.mci == proto.MCI_RUNNING and arm.down_until <= k
            if arm.inbox and running:
                arm.ref.q[:] = arm.inbox_q
                arm.ref.v[:] = arm.inbox_v
                arm.has_ref = True
                arm.last_ref_tick = k
            if running and arm.last_ref_tick is not None and (k - arm.last_ref_tick) * cfg.period > cfg.comm_timeout_s:
                arm.mci, arm.ended_by = proto.MCI_STOPPED, "comm_timeout"
                running = False
            if not running or not arm.has_ref:
                self._cmd_q[i] = q_now[i]
                self._cmd_v[i] = 0.0
                arm.speed[:] = 0.0
                continue
            if cfg.mode == "transparent":
                self._cmd_q[i] = arm.ref.q
                self._cmd_v[i] = arm.ref.v
            else:
                self._law(arm, q_now[i])
            self._convergence(arm, q_now[i])
        if self.faults.jog_on_restart:
            for arm in self.arms:
                if arm.down_until == k + 1:
                    self._cmd_q[arm.index] += self.faults.jog_on_restart
        self.plant.write(self._cmd_q, self._cmd_v)

    def _law(self, arm: _ArmState, q: np.ndarray) -> None:
        cfg = self.cfg
        arm.lag.append((arm.ref.q.copy(), arm.ref.v.copy()))
        while len(arm.lag) > cfg.lag_ticks + 1:
            arm.lag.popleft()
        q_ref, v_ref = arm.lag[0]
        dev = math.radians(cfg.max_speed_deviation)
        u = np.clip(cfg.gain * (q_ref - q), -dev, dev) + v_ref
        arm.speed += self._alpha * (u - arm.speed)
        vmax = self._v_max[arm.index]
        np.clip(arm.speed, -vmax, vmax, out=arm.speed)
        self._cmd_q[arm.index] = q + arm.speed * cfg.period
        self._cmd_v[arm.index] = arm.speed

    def _convergence(self, arm: _ArmState, q: np.ndarray) -> None:
        cfg = self.cfg
        if np.all(np.abs(arm.ref.q - q) < math.radians(cfg.convergence_deg)):
            arm.conv_ticks += 1
            if arm.conv_ticks * cfg.period >= cfg.cond_time_s:
                arm.mci, arm.convergence_met, arm.ended_by = proto.MCI_STOPPED, True, "convergence"
        else:
            arm.conv_ticks = 0

    # ------------------------------------------------------------------ figures
    def stats(self) -> dict:
        out: dict = {"ticks": self.tick, "lockstep_timeouts": self.lockstep_timeouts, "late_ticks": self.late_ticks,
                     "side_requests": self.side_requests, "looks_delayed": self.looks_delayed,
                     "gripper_commands_stale": self.side_order.stale_count, "torque_sent": self.torque_sent}
        for a in self.arms:
            out[a.name] = {"sent": a.sent, "replies": a.replies, "replies_bad": a.replies_bad,
                           "replies_dropped": a.replies_dropped, "nonfinite_received": a.nonfinite_received,
                           "sessions": a.sessions, "mci": a.mci, "ended_by": a.ended_by,
                           # the speed of the reference the robot keeps now (the last reply's)
                           "last_ref_speed": float(np.abs(a.ref.v).max()) if a.has_ref else None}
        return out

    def __enter__(self) -> FakeYuMi:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

