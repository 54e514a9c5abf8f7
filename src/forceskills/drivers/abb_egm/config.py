"""Settings of the EGM driver (one dataclass, checked once; ``docs/egm.md`` explains each)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from forceskills.errors import ConfigError
from forceskills.validation import check_number

#: a real IRC5's EGM cycle (s): 4 ms nominal, 4.032 ms measured
ROBOT_PERIOD = 0.004032
#: the UDP ports of the two arms' UdpUc devices in common YuMi set-ups
DEFAULT_PORTS = (6511, 6512)
DEFAULT_TORQUE_PORT = 6515
#: the largest max_deviation_rad (15°): the robot's speed correction is k times the deviation
MAX_DEVIATION_RAD = math.radians(15.0)
#: replies remembered per arm for the reference echo
ECHO_HISTORY = 32


@dataclass
class EgmConfig:
    """Where to listen and how strictly to supervise the link.

    Ports are the PC's: the controller's UdpUc devices send to them and the
    driver answers each datagram's source. ``torque_port = None``: no torque
    stream (``Measurement.tau`` is None).
    """

    host: str = "0.0.0.0"
    ports: tuple[int, int] = DEFAULT_PORTS  # (left = ROB_L, right = ROB_R)
    torque_port: int | None = None
    period: float = ROBOT_PERIOD
    #: no datagram for this long (s) -> fault "communication"
    timeout_s: float = 0.050
    #: at start-up: no ready session on both arms within this long -> LinkFailure
    connect_timeout_s: float = 10.0
    #: missed robot ticks (lost, superseded or answered late) allowed in the last 100
    max_misses_per_100: int = 10
    #: this many missed ticks in a row -> fault "communication"
    max_consecutive_misses: int = 8
    #: a reply later than this after the datagram's arrival counts as late (s); None: one period
    reply_deadline_s: float | None = None
    #: how long to wait for the other arm's sample of the same tick (s); None: half a period
    pair_wait_s: float | None = None
    #: |q_ref - q_measured| per joint is clamped to this (rad): k * deviation is the robot's speed correction
    max_deviation_rad: float = math.radians(5.0)
    #: speed references are clamped to this share of the robot's joint speed limits
    speed_limit_scale: float = 1.0
    #: the torque stream's clock: "estimate" (offset from arrival times, a real controller) or "egm"
    #: (the stream is stamped with the EGM feedback clock, as the fake can do)
    torque_clock: str = "estimate"
    #: wait this long (s) for the torque sample of an EGM tick that has not arrived yet
    torque_wait_s: float = 0.001
    #: torque samples older than this (s) than the EGM sample are stale
    torque_max_age_s: float = 0.012
    #: torques stale for this long (s) -> fault "torque_stream"
    torque_timeout_s: float = 0.100
    #: EgmRobot datagrams must carry header.mtype = MSGTYPE_DATA
    require_mtype_data: bool = True
    #: the reference echo: when set, the robot's ``planned`` (the reference it tracks) must be one of the
    #: last ``echo_max_age`` replies, else fault "communication" (replies are not reaching the robot).
    #: The fake echoes exactly; whether a real controller's ``planned`` is the last reference received is
    #: to be verified in RobotStudio (docs/egm.md), so it is off by default.
    echo_max_age: int | None = None

    def __post_init__(self) -> None:
        bound = [int(p) for p in self.ports if int(p) != 0]  # port 0: any free port (tests)
        if len(self.ports) != 2 or len(set(bound)) != len(bound):
            raise ConfigError(f"the YuMi needs two distinct EGM ports (left, right), got {self.ports}")
        for p in (*self.ports, *(() if self.torque_port is None else (self.torque_port,))):
            if not 0 <= int(p) < 65536:
                raise ConfigError(f"port {p} is out of range")
        if self.torque_port and self.torque_port in self.ports:
            raise ConfigError("the torque stream needs a port of its own")
        for name in ("period", "timeout_s", "connect_timeout_s", "max_deviation_rad", "speed_limit_scale",
                     "torque_max_age_s", "torque_timeout_s"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} must be positive, got {v}")
        # a NaN pair wait made read() spin for ever once one arm went silent (the lockstep clock waits
        # longer than a period on purpose: docs/egm.md)
        for name, lo_open in (("torque_wait_s", False), ("pair_wait_s", False), ("reply_deadline_s", True)):
            if getattr(self, name) is not None:  # within [0, timeout_s] (the deadline: above 0)
                check_number(name, getattr(self, name), lo=0.0, lo_open=lo_open, hi=float(self.timeout_s))
        # the clamps are the last line of defence: they may be tightened, not opened
        if self.speed_limit_scale > 1.0:
            raise ConfigError(f"speed_limit_scale must be within (0, 1], got {self.speed_limit_scale}")
        if self.max_deviation_rad > MAX_DEVIATION_RAD:
            raise ConfigError(f"max_deviation_rad must be within (0, {MAX_DEVIATION_RAD:.4f}] rad (15°), got "
                              f"{self.max_deviation_rad}")
        if self.period > 0.1 or self.timeout_s > 10.0 or self.connect_timeout_s > 600.0:
            raise ConfigError("period must be at most 0.1 s, timeout_s 10 s, connect_timeout_s 600 s")
        if not 0 <= self.max_misses_per_100 <= 100 or self.max_consecutive_misses < 1:
            raise ConfigError("max_misses_per_100 must be in 0..100 and max_consecutive_misses >= 1")
        if self.echo_max_age is not None and not 1 <= int(self.echo_max_age) <= ECHO_HISTORY:
            raise ConfigError(f"echo_max_age must be within 1..{ECHO_HISTORY} replies, got {self.echo_max_age}")
        if self.torque_clock not in ("estimate", "egm"):
            raise ConfigError(f"torque_clock must be 'estimate' or 'egm', got '{self.torque_clock}'")

    @property
    def deadline(self) -> float:
        return self.period if self.reply_deadline_s is None else float(self.reply_deadline_s)

    @property
    def pair_wait(self) -> float:
        return 0.5 * self.period if self.pair_wait_s is None else float(self.pair_wait_s)
