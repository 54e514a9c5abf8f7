"""The dual-arm YuMi over ABB Externally Guided Motion: a :class:`~forceskills.hal.RobotInterface`.

Two EGM channels, one UDP port per arm (the controller's UdpUc devices are
the clients: the PC binds, waits, and answers each datagram's source; it
never sends first). One control period is one robot tick:

* :meth:`EgmYuMi.read` drains each arm's socket to its newest ``EgmRobot``,
  drops undecodable, wrong-type, duplicate and old datagrams (counted),
  pairs the two arms' samples by robot time, maps the 7 axes into the
  project's chain order in radians, estimates velocities from position
  differences over the robot's time stamps, and aligns the torque stream
  (``torque_stream.py``) to the sample time;
* :meth:`EgmYuMi.write` answers exactly the datagrams that :meth:`read`
  accepted, once each, with an ``EgmSensor`` (``mtype = CORRECTION``, own
  ``seqno`` +1 per message, ``tm`` in ms) carrying joint positions and
  speeds in degrees, clamped to the robot's limits.

Supervision (``supervision.py``): no datagram for ``timeout_s``, more than
``max_misses_per_100`` missed ticks in the last 100, or
``max_consecutive_misses`` in a row end motion with ``Health.fault =
"communication"``. Other faults: ``"motors_off"``, ``"rapid_stopped"``,
``"egm_stopped"`` (the robot ended its EGM session: convergence,
``\\CommTimeout`` or a supervision), ``"session_restart"`` (a new EGM session
while running), ``"nonfinite_reference"``, ``"torque_stream"``. A fault is
latched: from then on every datagram is answered with the position measured
when the fault arose and zero speed (a new session: its first measured
position), until :meth:`EgmYuMi.clear_fault`.
"""

from __future__ import annotations

import math
import select
import time
from dataclasses import dataclass, field

import numpy as np

from forceskills.drivers.abb_egm import proto
from forceskills.drivers.abb_egm import torque_stream as tq
from forceskills.drivers.abb_egm.channel import UdpChannel
from forceskills.drivers.abb_egm.codec import ARMS, BadDatagram, RobotSample, decode_robot, encode_sensor
from forceskills.drivers.abb_egm.config import ECHO_HISTORY, EgmConfig
from forceskills.drivers.abb_egm.supervision import LinkSupervisor, Verdict
from forceskills.drivers.abb_egm.velocity import VelocityFromPositions
from forceskills.hal import Health, LinkFailure, Measurement

#: reply latencies kept for the figures (a ring)
_LATENCY_RING = 1 << 17


@dataclass
class _Arm:
    """One arm's channel and state."""

    name: str
    index: slice
    channel: UdpChannel
    sup: LinkSupervisor = field(default_factory=LinkSupervisor)
    msg_in: object = field(default_factory=proto.EgmRobot)
    msg_out: object = field(default_factory=proto.EgmSensor)
    sample: RobotSample = field(default_factory=RobotSample)
    scratch: RobotSample = field(default_factory=RobotSample)
    vel: VelocityFromPositions | None = None
    torque: tq.TorqueAligner | None = None
    has_sample: bool = False
    #: an accepted datagram awaits its one reply
    pending: bool = False
    pending_addr: tuple[str, int] | None = None
    pending_rx_ns: int = 0
    #: a sample newer than the last read()
    fresh: bool = False
    last_rx_mono: float = 0.0
    seq_out: int = 0
    hold: np.ndarray = field(default_factory=lambda: np.zeros(7))
    torque_stale_since: float | None = None
    #: the EGM time of the last sample whose torques were aligned (µs)
    torque_prev_us: int | None = None
    #: a received tick just before the sample (superseded in the queue): its position and time
    inter: RobotSample = field(default_factory=RobotSample)
    inter_scratch: RobotSample = field(default_factory=RobotSample)
    has_inter: bool = False
    #: the last replies' positions (a ring indexed by seq_out) and the age of the one the robot echoes
    sent: np.ndarray = field(default_factory=lambda: np.zeros((ECHO_HISTORY, 7)))
    echo_age: int = 0
    max_echo_age: int = 0
    bad: dict = field(default_factory=lambda: {"undecodable": 0, "wrong type": 0, "no 7-axis feedback": 0,
                                               "non-finite feedback": 0, "implausible feedback": 0})

    def ready(self) -> bool:
        s = self.sample
        return (self.has_sample and s.motors_on and s.mci_state == proto.MCI_RUNNING
                and s.rapid_state in (proto.RAPID_RUNNING, proto.RAPID_UNDEFINED))


#: how long close() waits for an arm's next datagram to answer it with a hold (robot periods)
CLOSE_WAIT_PERIODS = 3


class EgmYuMi:
    """Both arms of a YuMi through EGM (14 joints, left arm first, ``load_robot("yumi")`` order).

    ``Measurement.tau``: the torque stream's joint torques (test signal 4002,
    as the controller reports them) aligned to the sample, or None without a
    torque port. ``Measurement.time``: the robot's feedback clock (s) from the
    first sample, kept monotonic across EGM sessions.
    """

    def __init__(self, config: EgmConfig | None = None, robot_model=None, connect: bool = True) -> None:
        self.config = cfg = config or EgmConfig()
        self._closed = False  # first: a failed bind below calls close()
        if robot_model is None:
            from forceskills.robots import load_robot

            robot_model = load_robot("yumi")
        names = tuple(robot_model.joint_names)
        if len(names) != 14 or not all(n.endswith("_l") for n in names[:7]) or \
                not all(n.endswith("_r") for n in names[7:]):
            raise LinkFailure(f"the EGM YuMi driver needs the 14 YuMi joints, left arm first; got {names}")
        self.joint_names = names
        self.period = float(cfg.period)
        self._v_lim = np.asarray(robot_model.v_max, dtype=float) * cfg.speed_limit_scale
        self._q_min = np.asarray(robot_model.q_min, dtype=float)
        self._q_max = np.asarray(robot_model.q_max, dtype=float)
        self._arms: list[_Arm] = []
        self._torque: UdpChannel | None = None
        try:
            for i, name in enumerate(ARMS):
                ch = UdpChannel(cfg.host, cfg.ports[i], name=f"EGM {name} arm")
                arm = _Arm(name=name, index=slice(7 * i, 7 * i + 7), channel=ch)
                arm.vel = VelocityFromPositions(7, 10.0 * self.period)
                if cfg.torque_port is not None:
                    arm.torque = tq.TorqueAligner(cfg.torque_clock)
                self._arms.append(arm)
            if cfg.torque_port is not None:
                self._torque = UdpChannel(cfg.host, cfg.torque_port, name="torque stream")
        except LinkFailure:
            self.close()
            raise
        self._poll = select.poll()
        for arm in self._arms:
            self._poll.register(arm.channel.fileno(), select.POLLIN)
        self._fd_arm = {arm.channel.fileno(): arm for arm in self._arms}
        self._torque_poll = None
        if self._torque is not None:
            self._torque_poll = select.poll()
            self._torque_poll.register(self._torque.fileno(), select.POLLIN)
        self.health = Health(connected=False, motors_on=False)
        self.measurement = Measurement(q=np.zeros(14), v=np.zeros(14),
                                       tau=None if cfg.torque_port is None else np.zeros(14),
                                       time=0.0, health=self.health)
        self._tau = self.measurement.tau
        self._q_ref = np.zeros(7)
        self._v_ref = np.zeros(7)
        self._zero7 = np.zeros(7)
        self._lo = np.zeros(7)
        self._hi = np.zeros(7)
        self._lim = np.zeros(7)
        self._origin_us: int | None = None
        self._vel_epoch_us: int | None = None
        self._time_shift = 0.0
        self._last_time = -math.inf
        self._t0_ns = time.monotonic_ns()
        self.started = False
        #: supervision of missed ticks starts with the first command (a slow start-up is not a lost link)
        self.armed = False
        self.fault_tick: int | None = None
        self.reads = 0
        self.timeouts = 0
        self.nonfinite_refs = 0
        self.clamped = 0
        self.torque_bad = 0
        #: samples whose torques are the mean over an interval longer than a tick
        self.torque_intervals = 0
        #: superseded ticks whose positions still entered the velocity estimate
        self.inter_samples = 0
        #: the robot time stamp (µs, the robot's clock) of the newest sample of the last read(), None before
        self.sample_time_us: int | None = None
        self._echo_work = np.zeros(7)
        self._lat = np.zeros(_LATENCY_RING)
        self._nlat = 0
        if connect:
            self.connect()

    @property
    def ports(self) -> tuple[int, int]:
        """The bound EGM ports (left, right): the configured ones, or those the OS chose for port 0."""
        return self._arms[0].channel.port, self._arms[1].channel.port

    @property
    def torque_port(self) -> int | None:
        return None if self._torque is None else self._torque.port

    # ------------------------------------------------------------------ set-up
    def connect(self) -> None:
        """Wait for both arms' EGM sessions (motors on, RAPID running, MCI running) and, with a torque
        port, the torque stream; every datagram meanwhile is answered with its own position and zero
        speed. LinkFailure after ``connect_timeout_s``."""
        cfg = self.config
        end = time.monotonic() + cfg.connect_timeout_s
        while True:
            now = time.monotonic()
            if now >= end:
                raise LinkFailure(self._connect_failure())
            for fd, _ev in self._poll.poll(max(1, int(min(0.05, end - now) * 1000))):
                arm = self._fd_arm[fd]
                if self._take(arm):
                    arm.hold[:] = arm.sample.q
                    self._answer(arm, arm.hold, self._zero7)
            self._drain_torque()
            if all(a.ready() for a in self._arms) and self._torque_ready():
                break
        for arm in self._arms:
            arm.sup.reset_window()
            arm.fresh = arm.pending
        self.started = True
        self.health.connected = True
        self.health.motors_on = True

    def _torque_ready(self) -> bool:
        return self._torque is None or all(a.torque is not None and a.torque.n > 0 for a in self._arms)

    def _connect_failure(self) -> str:
        seen = [a.name for a in self._arms if a.has_sample]
        cfg = self.config
        dropped = {k: v for a in self._arms for k, v in a.bad.items() if v}
        if not seen and dropped:
            reasons = ", ".join(f"{v} {k}" for k, v in dropped.items())
            return (f"EGM datagrams came on UDP ports {cfg.ports[0]} (left) and {cfg.ports[1]} (right), but none "
                    f"was usable within {cfg.connect_timeout_s:g} s ({reasons})")
        if not seen:
            return (f"no EGM datagram from the YuMi on UDP ports {cfg.ports[0]} (left) and {cfg.ports[1]} (right) "
                    f"within {cfg.connect_timeout_s:g} s: check the UdpUc devices' remote address and that "
                    f"EGMRunJoint is running")
        not_ready = [a for a in self._arms if not a.ready()]
        if not_ready:
            a = not_ready[0]
            if not a.has_sample:
                return f"the {a.name} arm sends no EGM datagrams (port {a.channel.port}); only {seen} do"
            s = a.sample
            return (f"the {a.name} arm's EGM session is not running (motors {'on' if s.motors_on else 'off'}, "
                    f"MCI state {s.mci_state}, RAPID state {s.rapid_state}) after {cfg.connect_timeout_s:g} s")
        return (f"no torque datagram on UDP port {cfg.torque_port} within {cfg.connect_timeout_s:g} s: "
                f"is the torque-stream task running?")

    # ------------------------------------------------------------------ input
    def _take(self, arm: _Arm) -> bool:
        """Drain one arm's socket; True if its newest datagram was accepted as a new sample."""
        ch = arm.channel
        if ch.drain() == 0:
            return False
        try:
            decode_robot(arm.msg_in, ch.data(), arm.scratch, self.config.require_mtype_data)
        except BadDatagram as exc:
            arm.bad[str(exc)] = arm.bad.get(str(exc), 0) + 1
            return False
        addr = ch.addr
        assert addr is not None
        verdict = arm.sup.classify(arm.scratch.seqno, addr)
        if verdict is Verdict.STALE:
            arm.sup.drop_stale()
            return False
        if verdict is Verdict.RESTART:
            self._restart(arm)
        elif arm.pending:
            arm.sup.unanswered_tick()
        # the tick just before this one, if it was received (superseded in the queue, or an earlier sample of
        # this read): velocities are then still one-period differences, not averages over the gap
        arm.has_inter = False
        if verdict is Verdict.ACCEPT and arm.has_sample:
            if arm.fresh:
                self._keep_inter(arm, arm.sample)
            prev = ch.prev_data()
            if prev is not None:
                try:
                    decode_robot(arm.msg_in, prev, arm.inter_scratch, self.config.require_mtype_data)
                    if (arm.scratch.seqno - arm.inter_scratch.seqno) % (1 << 32) == 1:
                        self._keep_inter(arm, arm.inter_scratch)
                except BadDatagram:
                    pass
        arm.sup.accept(arm.scratch.seqno, addr)
        arm.sample, arm.scratch = arm.scratch, arm.sample
        arm.has_sample = True
        arm.pending = True
        arm.pending_addr = addr
        arm.pending_rx_ns = ch.rx_ns
        arm.fresh = True
        arm.last_rx_mono = time.monotonic()
        if arm.torque is not None:
            arm.torque.egm_sample(arm.sample.time_us, ch.rx_ns)
        if verdict is Verdict.RESTART:
            arm.hold[:] = arm.sample.q
        return True

    def _keep_inter(self, arm: _Arm, s: RobotSample) -> None:
        """``s`` becomes the intermediate sample of the coming one (if it lies a period or so before it)."""
        dt = arm.scratch.time_us - s.time_us
        if 0 < dt <= 1.5 * self.period * 1e6:
            arm.inter.q[:] = s.q
            arm.inter.time_us = s.time_us
            arm.has_inter = True

    def _restart(self, arm: _Arm) -> None:
        """A new EGM session on this arm: forget sequence, velocity and torque history; a fault if running."""
        arm.sup.restart()
        arm.pending = False
        assert arm.vel is not None
        arm.vel.reset()
        if arm.torque is not None:
            arm.torque.reset()
        arm.torque_prev_us = None
        self._origin_us = None  # re-anchor the time axis, kept monotonic by _time_shift
        if self.armed:  # before the first command: a resync (docs/egm.md)
            self._set_fault("session_restart", f"the {arm.name} arm's EGM session restarted "
                                               f"(seqno {arm.scratch.seqno} from {arm.channel.addr})")

    def _drain_torque(self) -> None:
        ch = self._torque
        if ch is None:
            return
        while True:
            n = ch.recv()
            if n < 0:
                return
            d = tq.decode(ch.data())
            if d is None:
                self.torque_bad += 1
                continue
            arm_code, _seq, t32, tau = d
            aligner = self._arms[arm_code - 1].torque
            assert aligner is not None
            aligner.push(t32, tau, ch.rx_ns)

    def read(self) -> Measurement:
        """Block until the next robot tick (both arms' samples, or one arm's after ``pair_wait``), or until
        ``timeout_s`` passes without a datagram (then ``health.fault = "communication"``)."""
        cfg = self.config
        self.reads += 1
        for arm in self._arms:
            if arm.pending:  # the caller skipped write() for the last sample
                arm.pending = False
                arm.sup.unanswered_tick()
            arm.fresh = False
        start = time.monotonic()
        first_fresh: float | None = None
        tol_us = 0.5 * self.period * 1e6
        left, right = self._arms
        while True:
            now = time.monotonic()
            if left.fresh and right.fresh and abs(left.sample.time_us - right.sample.time_us) <= tol_us:
                break
            if first_fresh is not None and now - first_fresh >= cfg.pair_wait:
                break
            if first_fresh is None and now - start >= cfg.timeout_s:
                self.timeouts += 1
                self.health.connected = False
                self._set_fault("communication", f"no EGM datagram for {cfg.timeout_s * 1e3:.0f} ms")
                return self._finish(now)
            limit = (first_fresh + cfg.pair_wait) if first_fresh is not None else (start + cfg.timeout_s)
            events = self._poll.poll(max(0.0, (limit - now) * 1000.0))
            for fd, _ev in events:
                if self._take(self._fd_arm[fd]) and first_fresh is None:
                    first_fresh = time.monotonic()
        return self._finish(time.monotonic())

    def _finish(self, now: float) -> Measurement:
        m = self.measurement
        newest_us = None
        for arm in self._arms:
            if not arm.has_sample:
                continue
            s = arm.sample
            m.q[arm.index] = s.q
            if arm.fresh:
                assert arm.vel is not None
                if self._vel_epoch_us is None:
                    self._vel_epoch_us = s.time_us
                if arm.has_inter and arm.vel.t_prev is not None:  # the tick before, seen but not used
                    arm.vel.update(arm.inter.q, (arm.inter.time_us - self._vel_epoch_us) * 1e-6)
                    self.inter_samples += 1
                arm.has_inter = False
                # relative to an epoch: seconds since 1970 as a float would lose the µs
                m.v[arm.index] = arm.vel.update(s.q, (s.time_us - self._vel_epoch_us) * 1e-6)
                newest_us = s.time_us if newest_us is None else max(newest_us, s.time_us)
        if newest_us is not None:
            self.sample_time_us = newest_us
            if self._origin_us is None:
                self._origin_us = newest_us
                self._time_shift = 0.0 if self._last_time == -math.inf else self._last_time + self.period
            t = (newest_us - self._origin_us) * 1e-6 + self._time_shift
            if t <= self._last_time:  # a new session's clock: keep the time axis monotonic
                self._time_shift += self._last_time + self.period - t
                t = self._last_time + self.period
            m.time = self._last_time = t
        if self._tau is not None:
            self._align_torques(now)
        self._supervise(now)
        return m

    def _align_torques(self, now: float) -> None:
        cfg = self.config
        self._drain_torque()
        max_age_us = cfg.torque_max_age_s * 1e6
        # one torque sample per tick: a newest sample mapped less than half a period before the EGM sample is
        # this tick's (the clock estimate's jitter); wait only for one that is missing
        period_us = self.period * 1e6
        current_us = 0.0 if cfg.torque_clock == "egm" else 0.5 * period_us
        for arm in self._arms:
            if not arm.fresh or arm.torque is None:
                continue
            assert self._tau is not None
            out = self._tau[arm.index]
            age = arm.torque.at(arm.sample.time_us, out)
            if (age is None or age > current_us) and cfg.torque_wait_s > 0:
                assert self._torque_poll is not None
                end = time.monotonic() + cfg.torque_wait_s
                while (age is None or age > current_us) and time.monotonic() < end:
                    if self._torque_poll.poll(max(0.0, (end - time.monotonic()) * 1000.0)):
                        self._drain_torque()
                        age = arm.torque.at(arm.sample.time_us, out)
            if age is None or age > max_age_us:
                if arm.torque_stale_since is None:
                    arm.torque_stale_since = now
                elif now - arm.torque_stale_since > cfg.torque_timeout_s and self.started:
                    self._set_fault("torque_stream", f"no torque sample of the {arm.name} arm for "
                                                     f"{cfg.torque_timeout_s * 1e3:.0f} ms")
            else:
                arm.torque_stale_since = None
                t, prev = arm.sample.time_us, arm.torque_prev_us
                if prev is not None and t - prev > 1.5 * period_us:
                    # a tick the driver did not see (lost, or superseded in the queue): its torque datagram
                    # came; the observer integrates over the whole interval, so it gets the interval's mean
                    half = 0.5 * period_us
                    arm.torque.mean_over(prev + half, t + half, out)
                    self.torque_intervals += 1
            arm.torque_prev_us = arm.sample.time_us

    def _supervise(self, now: float) -> None:
        cfg = self.config
        h = self.health
        rate = 1.0
        lost = late = 0
        motors = True
        for arm in self._arms:
            sup = arm.sup
            rate = min(rate, sup.success_rate)
            lost += sup.gaps + sum(arm.bad.values())
            late += sup.late
            motors = motors and arm.has_sample and arm.sample.motors_on
            if not self.started or h.fault:
                continue
            if now - arm.last_rx_mono > cfg.timeout_s:
                # this arm alone silent (or only bad or stale datagrams from it) while the other arm
                # keeps read() returning: its robot-side session would time out unnoticed
                self.health.connected = False
                self._set_fault("communication", f"no usable EGM datagram from the {arm.name} arm for "
                                                 f"{(now - arm.last_rx_mono) * 1e3:.0f} ms")
            elif not self.armed:
                pass
            elif sup.consecutive >= cfg.max_consecutive_misses:
                self._set_fault("communication", f"{sup.consecutive} consecutive ticks of the {arm.name} arm "
                                                 f"missed")
            elif sup.window_misses > cfg.max_misses_per_100:
                self._set_fault("communication", f"{sup.window_misses} of the last 100 ticks of the {arm.name} "
                                                 f"arm missed")
            elif arm.fresh and cfg.echo_max_age is not None and self._echo_age(arm) > cfg.echo_max_age:
                self._set_fault("communication", f"the {arm.name} arm tracks a reference older than its last "
                                                 f"{cfg.echo_max_age} replies: replies are not reaching the robot")
            elif arm.fresh and not arm.sample.motors_on:
                self._set_fault("motors_off", f"the {arm.name} arm's motors are off")
            elif arm.fresh and arm.sample.rapid_state == proto.RAPID_STOPPED:
                self._set_fault("rapid_stopped", f"RAPID stopped on the {arm.name} arm")
            elif arm.fresh and arm.sample.mci_state != proto.MCI_RUNNING:
                self._set_fault("egm_stopped", f"the {arm.name} arm's EGM session ended (MCI state "
                                               f"{arm.sample.mci_state}: convergence, CommTimeout or a supervision)")
        h.command_success_rate = rate
        h.packets_lost = lost
        h.late = late
        h.motors_on = motors

    def _echo_age(self, arm: _Arm) -> int:
        """How many replies back the reference the robot reports tracking (``planned``) was sent: 1 for the
        reply to its previous datagram; ``ECHO_HISTORY + 1`` when it is none of the remembered ones; 0 when
        the robot reports none (before the first reply)."""
        planned = arm.sample.planned
        if not np.isfinite(planned[0]) or arm.seq_out == 0:
            return 0
        w = self._echo_work
        age = ECHO_HISTORY + 1
        for a in range(1, min(ECHO_HISTORY, arm.seq_out) + 1):
            np.subtract(planned, arm.sent[(arm.seq_out - a + 1) % ECHO_HISTORY], out=w)
            np.abs(w, out=w)
            if w.max() < 1e-9:  # the degree/radian round trip is ~1e-15 rad
                age = a
                break
        arm.echo_age = age
        if age > arm.max_echo_age:
            arm.max_echo_age = age
        return age

    def report_fault(self, fault: str, detail: str) -> None:
        """Latch a fault found outside the EGM channels (e.g. the side channel lost): from now on every
        datagram is answered with a hold, and the next read reports it."""
        self._set_fault(fault, detail)
        if fault == "communication":
            self.health.connected = False

    def _set_fault(self, fault: str, detail: str) -> None:
        if self.health.fault:
            return
        self.health.fault = fault
        self.health.detail = detail
        self.fault_tick = self.reads
        for arm in self._arms:
            if arm.has_sample:
                arm.hold[:] = arm.sample.q

    # ------------------------------------------------------------------ output
    def write(self, q_ref: np.ndarray, v_ref: np.ndarray) -> None:
        """Answer each datagram accepted by the last :meth:`read` once: the references (clamped), or the
        hold position and zero speed when faulted or given anything non-finite."""
        hold = bool(self.health.fault) or not self.started
        if not hold and (getattr(q_ref, "shape", None) != (14,) or getattr(v_ref, "shape", None) != (14,)):
            self._set_fault("nonfinite_reference", f"a reference of the wrong shape (q {getattr(q_ref, 'shape', None)}"
                                                   f", v {getattr(v_ref, 'shape', None)}; 14 joints)")
            hold = True
        if self.started and not self.armed:
            self.armed = True
            for arm in self._arms:
                arm.sup.reset_window()
        if not hold and not math.isfinite(float(np.sum(q_ref)) + float(np.sum(v_ref))):
            self.nonfinite_refs += 1
            self._set_fault("nonfinite_reference", "the controller produced a non-finite reference")
            hold = True
        for arm in self._arms:
            if not arm.pending:
                continue
            if hold:
                self._answer(arm, arm.hold, self._zero7)
                continue
            self._clamp(arm, q_ref[arm.index], v_ref[arm.index])
            self._answer(arm, self._q_ref, self._v_ref)

    def _clamp(self, arm: _Arm, q: np.ndarray, v: np.ndarray) -> None:
        """Speeds to the joint speed limits; positions to the joint range and to ``max_deviation_rad``
        around the measured position (the robot's speed correction is k times that deviation)."""
        i = arm.index
        dev = self.config.max_deviation_rad
        q_meas, lim = arm.sample.q, self._lim
        # the range widened to the measured position: an arm measured outside the model's range (a
        # model that disagrees with the robot) may stay or move back, never be pulled across the range
        # by more than max_deviation_rad (lo > hi made np.clip return hi: a step of 0.2 rad and more)
        np.minimum(self._q_min[i], q_meas, out=lim)
        np.subtract(q_meas, dev, out=self._lo)
        np.maximum(self._lo, lim, out=self._lo)
        np.maximum(self._q_max[i], q_meas, out=lim)
        np.add(q_meas, dev, out=self._hi)
        np.minimum(self._hi, lim, out=self._hi)
        np.clip(q, self._lo, self._hi, out=self._q_ref)
        np.clip(v, -self._v_lim[i], self._v_lim[i], out=self._v_ref)
        if not (np.array_equal(self._q_ref, q) and np.array_equal(self._v_ref, v)):
            self.clamped += 1

    def _answer(self, arm: _Arm, q: np.ndarray, v: np.ndarray) -> None:
        arm.seq_out += 1
        arm.sent[arm.seq_out % ECHO_HISTORY] = q
        tm = (time.monotonic_ns() - self._t0_ns) // 1_000_000
        payload = encode_sensor(arm.msg_out, arm.seq_out, tm, q, v)
        assert arm.pending_addr is not None
        tx = arm.channel.send_to(payload, arm.pending_addr)
        arm.pending = False
        latency = (tx - arm.pending_rx_ns) * 1e-9 if tx else math.inf
        self._lat[self._nlat % _LATENCY_RING] = latency
        self._nlat += 1
        arm.sup.answered_tick(latency > self.config.deadline)

    # ------------------------------------------------------------------ control
    def clear_fault(self) -> bool:
        """Clear a latched fault if both arms are ready again (a new program may then start from the
        measured state); False if the link or the robot is still not ready."""
        if not all(a.ready() for a in self._arms):
            return False
        if any(time.monotonic() - a.last_rx_mono > self.config.timeout_s for a in self._arms):
            return False
        for arm in self._arms:
            arm.sup.reset_window()
            arm.torque_stale_since = None
        self.armed = False
        self.health.fault = ""
        self.health.detail = ""
        self.health.connected = True
        self.fault_tick = None
        return True

    def hold(self, seconds: float) -> None:
        """Keep answering every datagram with the hold position and zero speed for ``seconds`` (after a
        fault: the position measured when it arose; else the current one)."""
        end = time.monotonic() + seconds
        for arm in self._arms:
            if arm.has_sample and not self.health.fault:
                arm.hold[:] = arm.sample.q
            if arm.pending:  # the sample the caller read last and did not answer
                self._answer(arm, arm.hold, self._zero7)
        while time.monotonic() < end:
            for fd, _ev in self._poll.poll(max(1, int((end - time.monotonic()) * 1000))):
                arm = self._fd_arm[fd]
                if self._take(arm):
                    self._answer(arm, arm.hold, self._zero7)

    def close(self) -> None:
        """Answer each arm's next datagram with a hold (zero speed), then close the sockets; the robot keeps
        that last reference until its ``\\CommTimeout`` ends the session. After a write() the arm's next
        datagram is waited for (up to ``CLOSE_WAIT_PERIODS`` periods, not after a lost link): without it
        the robot kept the last reference *with its speed*. Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        waiting = []
        for arm in self._arms:
            try:
                if arm.has_sample:
                    arm.hold[:] = arm.sample.q if not self.health.fault else arm.hold
                    if self._take(arm) or arm.pending:
                        self._answer(arm, arm.hold, self._zero7)
                    elif self.health.connected and arm.seq_out > 0:
                        waiting.append(arm)
            except OSError:
                pass
        end = time.monotonic() + CLOSE_WAIT_PERIODS * self.period
        try:
            while waiting and time.monotonic() < end:
                for fd, _ev in self._poll.poll(max(1, int((end - time.monotonic()) * 1000))):
                    arm = self._fd_arm[fd]
                    if arm in waiting and self._take(arm):
                        self._answer(arm, arm.hold, self._zero7)
                        waiting.remove(arm)
        except OSError:
            pass
        for arm in self._arms:
            arm.channel.close()
        if self._torque is not None:
            self._torque.close()

    # ------------------------------------------------------------------ figures
    def reply_latencies(self) -> np.ndarray:
        """The reply latencies recorded (s): datagram arrival (kernel stamp) to the reply's send."""
        n = min(self._nlat, _LATENCY_RING)
        return self._lat[:n].copy()

    def stats(self) -> dict:
        """Link counters and reply-time figures (a report's link section)."""
        lat = self.reply_latencies()
        lat = lat[np.isfinite(lat)]
        out: dict = {
            "reads": self.reads, "timeouts": self.timeouts, "nonfinite_refs": self.nonfinite_refs,
            "clamped": self.clamped, "torque_bad": self.torque_bad, "torque_intervals": self.torque_intervals,
            "inter_samples": self.inter_samples,
            "fault": self.health.fault,
            "detail": self.health.detail,
        }
        for arm in self._arms:
            s = arm.sup
            out[arm.name] = {
                "received": arm.channel.received, "superseded": arm.channel.superseded, "gaps": s.gaps,
                "stale": s.stale, "late": s.late, "answered": s.answered, "restarts": s.restarts,
                "max_consecutive_misses": s.max_consecutive,
                "max_consecutive_misses_armed": s.max_consecutive_since_reset if self.armed else 0,
                "bad": dict(arm.bad),
                "torque_samples": 0 if arm.torque is None else arm.torque.received,
                "max_echo_age": arm.max_echo_age,
            }
        if lat.size:
            out["reply_ms"] = {"median": float(np.median(lat) * 1e3), "p99": float(np.percentile(lat, 99) * 1e3),
                               "max": float(lat.max() * 1e3), "late": int(np.sum(lat > self.config.deadline)),
                               "n": int(lat.size)}
        return out

    def __enter__(self) -> EgmYuMi:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
