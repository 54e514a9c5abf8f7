"""Fault injection of the fake controller: what the link and the robot do wrong, and when.

Ticks count the fake robot's cycles from 0. "to_pc" is the robot-to-PC
direction (``EgmRobot`` and torque datagrams), "to_robot" the PC's replies.
All random choices draw from one seeded generator, so a plan is repeatable
(in lockstep mode, exactly).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from forceskills.errors import ConfigError


def _spans(spans) -> tuple[tuple[int, int], ...]:
    out = []
    for s in spans:
        a, n = int(s[0]), int(s[1])
        if a < 0 or n < 1:
            raise ConfigError(f"a fault span is (first tick >= 0, ticks >= 1), got {tuple(s)}")
        out.append((a, n))
    return tuple(out)


@dataclass
class FaultPlan:
    seed: int = 0
    #: drop probability of each datagram, per direction
    loss_to_pc: float = 0.0
    loss_to_robot: float = 0.0
    #: (first tick, ticks): every datagram of that direction lost
    bursts_to_pc: tuple = ()
    bursts_to_robot: tuple = ()
    #: (first tick, ticks): the link is down both ways
    outages: tuple = ()
    #: probabilities per EgmRobot datagram: sent twice; held back and sent after the next one; corrupted
    duplicate: float = 0.0
    reorder: float = 0.0
    corrupt: float = 0.0
    #: every EgmRobot reaches the PC this many ticks late (a constant transport delay)
    delay_to_pc_ticks: int = 0
    #: (first tick, ticks): the left arm alone sends nothing (its UdpUc device silent), the right arm goes on
    silent_left: tuple = ()
    #: ticks at which the left arm's feedback carries a NaN
    nan_feedback: tuple = ()
    #: ticks at which the left arm sends garbage and the right arm a wrong-type datagram, instead of their data
    garbage: tuple = ()
    #: (tick, silent ticks): motors off and RAPID stopped for 3 ticks, silence, then a new EGM session
    #: (seqno from 0, a new source port)
    restarts: tuple = ()
    #: rad added to every joint while a restart's robot is down (someone jogged it)
    jog_on_restart: float = 0.0
    #: a look (the side channel's ``named_pose``) is answered this many ticks after it came: a camera
    #: still looking; the pose is the scene's when it was asked
    look_delay_ticks: int = 0
    _rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("loss_to_pc", "loss_to_robot", "duplicate", "reorder", "corrupt"):
            p = float(getattr(self, name))
            if not 0.0 <= p <= 1.0:
                raise ConfigError(f"{name} is a probability in [0, 1], got {p}")
        if self.delay_to_pc_ticks < 0:
            raise ConfigError("delay_to_pc_ticks must be >= 0")
        if self.look_delay_ticks < 0:
            raise ConfigError("look_delay_ticks must be >= 0")
        self.bursts_to_pc = _spans(self.bursts_to_pc)
        self.bursts_to_robot = _spans(self.bursts_to_robot)
        self.outages = _spans(self.outages)
        self.restarts = _spans(self.restarts)
        self.silent_left = _spans(self.silent_left)
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ConfigError(f"seed must be a whole number >= 0, got {self.seed}")
        self.nan_feedback = tuple(int(t) for t in self.nan_feedback)
        self.garbage = tuple(int(t) for t in self.garbage)
        for name in ("nan_feedback", "garbage"):
            if any(t < 0 for t in getattr(self, name)):
                raise ConfigError(f"{name} ticks must be >= 0, got {getattr(self, name)}")
        self._rng = np.random.default_rng(self.seed)

    @staticmethod
    def _in(spans, tick: int) -> bool:
        return any(a <= tick < a + n for a, n in spans)

    def link_down(self, tick: int) -> bool:
        return self._in(self.outages, tick)

    def drop_to_pc(self, tick: int) -> bool:
        """Lose this EgmRobot/torque datagram? (one draw per call)"""
        r = self._rng.random()
        return self.link_down(tick) or self._in(self.bursts_to_pc, tick) or r < self.loss_to_pc

    def drop_to_robot(self, tick: int) -> bool:
        r = self._rng.random()
        return self.link_down(tick) or self._in(self.bursts_to_robot, tick) or r < self.loss_to_robot

    def draw(self, p: float) -> bool:
        return bool(self._rng.random() < p) if p > 0 else False

    def garbage_bytes(self, n: int = 64) -> bytes:
        """Undecodable bytes (a zero tag is never valid protobuf)."""
        return b"\x00" + bytes(self._rng.integers(0, 256, n - 1, dtype=np.uint8))

    def corrupted(self, payload: bytes) -> bytes:
        b = bytearray(payload)
        b[0] = 0  # field number 0: undecodable whatever follows
        for i in self._rng.integers(1, max(2, len(b)), 3):
            b[int(i) % len(b)] ^= 0xFF
        return bytes(b)

    def restart_at(self, tick: int) -> tuple[int, int] | None:
        for a, n in self.restarts:
            if a == tick:
                return a, n
        return None
