"""Grippers that really grasp, in MuJoCo: fingers on position actuators, a weld per gripper and part.

Closing moves the fingers at the servo's finger speed; when both fingers of a
gripper touch the same part, a weld equality between the gripper and the
part is switched on at their current relative pose (and the fingers' own
contacts are switched off while the weld holds: the weld models the grip,
``docs/simulation.md``). Opening switches the weld off first, so a released
part is a free body again. :class:`WeldGrippers` is the cell's
:class:`~forceskills.hal.GripperPort` and a step hook of the plant's servo
loop (the fingers move between physics steps).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Callable, Mapping, Sequence

import mujoco
import numpy as np

from forceskills.errors import ConfigError

#: gripper names a program may use, per side
SIDE_ALIASES = {"leader": "left", "follower": "right", "l": "left", "r": "right", "left": "left", "right": "right"}



def weld_at_current_pose(m: mujoco.MjModel, d: mujoco.MjData, eq: int, b1: int, b2: int) -> None:
    """Switch the weld equality ``eq`` between bodies ``b1`` and ``b2`` on, holding ``b2`` where it is
    relative to ``b1`` now (anchor at b1's origin, the relative position and orientation from ``d``)."""
    R1 = d.xmat[b1].reshape(3, 3)
    m.eq_data[eq, 0:3] = 0.0
    m.eq_data[eq, 3:6] = R1.T @ (d.xpos[b2] - d.xpos[b1])
    qi = np.zeros(4)
    mujoco.mju_negQuat(qi, d.xquat[b1])
    rq = np.zeros(4)
    mujoco.mju_mulQuat(rq, qi, d.xquat[b2])
    m.eq_data[eq, 6:10] = rq
    d.eq_active[eq] = 1

class GripperPhase(str, Enum):
    IDLE = "idle"
    CLOSING = "closing"
    OPENING = "opening"


@dataclass
class GripperState:
    side: str
    phase: GripperPhase = GripperPhase.IDLE
    closed: bool = False
    target: float = 0.0
    held: str | None = None
    eq_id: int = -1


@dataclass(frozen=True)
class GripperSpec:
    """Names in the model: finger joints and geoms, the gripper body, and the opening (m) and speed (m/s)."""

    finger_joints: Mapping[str, Sequence[str]]
    finger_geoms: Mapping[str, Sequence[str]]
    gripper_body: Mapping[str, str]
    finger_open: float
    finger_speed: float


class WeldGrippers:
    """Both grippers of a cell; ``parts`` are the free bodies that can be grasped, ``grasps``
    the (side, part) pairs with a weld equality ``grasp_<side>_<part>`` in the model."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, spec: GripperSpec, parts: Sequence[str],
                 grasps: Sequence[tuple[str, str]], sides: Sequence[str] = ("left", "right")) -> None:
        m = model
        self.model, self.data, self.spec = model, data, spec
        self.sides = tuple(sides)
        self._finger_act = {s: [m.actuator(f"finger_{j}").id for j in spec.finger_joints[s]] for s in self.sides}
        self._finger_q = {s: [m.joint(j).qposadr[0] for j in spec.finger_joints[s]] for s in self.sides}
        self._finger_dof = {s: [m.joint(j).dofadr[0] for j in spec.finger_joints[s]] for s in self.sides}
        self._finger_geoms = {s: [m.geom(g).id for g in spec.finger_geoms[s]] for s in self.sides}
        self._finger_contype = {s: [int(m.geom_contype[g]) for g in self._finger_geoms[s]] for s in self.sides}
        names = {m.body(i).name for i in range(m.nbody)}
        self.part_body = {p: m.body(p).id for p in parts if p in names}
        self.body_part: dict[int, str] = {}
        for p, bid in self.part_body.items():
            for b in range(m.nbody):
                root = b
                while root != 0 and root not in self.part_body.values():
                    root = int(m.body_parentid[root])
                if root == bid:
                    self.body_part[b] = p
        self._eq = {(s, p): m.equality(f"grasp_{s}_{p}").id for s, p in grasps if p in self.part_body}
        self._gbody = {s: m.body(spec.gripper_body[s]).id for s in self.sides}
        self.state = {s: GripperState(s) for s in self.sides}
        self._active: list[GripperState] = []
        #: called with (side, part) after a grasp, and (side, part) before a release
        self.on_grasp: list[Callable[[str, str], None]] = []
        self.on_release: list[Callable[[str, str], None]] = []

    # ------------------------------------------------------------ set-up
    def start(self, grasped: Mapping[str, str], finger0: Mapping[str, float]) -> None:
        """The initial grasps (welds on at the current poses) and finger targets."""
        for side, part in grasped.items():
            self._grasp(side, part)
            g = self.state[side]
            g.closed, g.target = True, finger0[side]
        for side in self.sides:
            if side not in grasped:
                self.state[side].target = self.spec.finger_open
            for a in self._finger_act[side]:
                self.data.ctrl[a] = self.state[side].target

    # ------------------------------------------------------------ the port
    def side(self, name: str) -> str:
        try:
            s = SIDE_ALIASES[name.lower()]
        except (KeyError, AttributeError):
            raise ConfigError(f"unknown gripper '{name}'; use left/right or leader/follower") from None
        if s not in self.state:
            raise ConfigError(f"this cell has no {s} gripper")
        return s

    def gripper_refusal(self, name: str) -> str | None:
        """Why ``name`` is not a gripper of this cell (None when it is)."""
        try:
            self.side(name)
        except ConfigError as exc:
            return str(exc)
        return None

    def set_gripper(self, name: str, closed: bool) -> None:
        """Close (grasp) or open (release) a gripper ('left'/'right', 'leader'/'follower')."""
        g = self.state[self.side(name)]
        if closed:
            if g.closed and g.phase is not GripperPhase.OPENING:
                return
            g.closed, g.phase = True, GripperPhase.CLOSING
        else:
            self._release(g.side)
            g.closed, g.phase = False, GripperPhase.OPENING

    def gripper_busy(self, name: str) -> bool:
        return self.state[self.side(name)].phase is not GripperPhase.IDLE

    def holding(self, name: str) -> str | None:
        """The part a gripper holds (weld active), or None."""
        return self.state[self.side(name)].held

    # ------------------------------------------------------------ step hook
    def begin_period(self) -> None:
        self._active = [g for g in self.state.values() if g.phase is not GripperPhase.IDLE]

    def before_step(self, dt: float) -> None:
        for g in self._active:
            self._update(g, dt)

    def after_step(self) -> None:
        return None

    def end_period(self) -> None:
        return None

    # ------------------------------------------------------------ mechanics
    def _grasp(self, side: str, part: str) -> None:
        """Switch on the weld gripper-part at the current relative pose."""
        m, d = self.model, self.data
        eq = self._eq[(side, part)]
        weld_at_current_pose(m, d, eq, self._gbody[side], self.part_body[part])
        for k, gid in enumerate(self._finger_geoms[side]):  # the weld models the grip: fingers stop colliding
            m.geom_contype[gid] = self._finger_contype[side][k] & ~1
        g = self.state[side]
        g.held, g.eq_id = part, eq

    def _release(self, side: str) -> None:
        g = self.state[side]
        if g.held is not None:
            for fn in self.on_release:
                fn(side, g.held)
            self.data.eq_active[g.eq_id] = 0
        for k, gid in enumerate(self._finger_geoms[side]):
            self.model.geom_contype[gid] = self._finger_contype[side][k]
        g.held, g.eq_id = None, -1

    def _touching_part(self, side: str) -> str | None:
        """The part both fingers of ``side`` touch, if any."""
        d = self.data
        f0, f1 = self._finger_geoms[side]
        hit: dict[int, set[str]] = {f0: set(), f1: set()}
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = int(c.geom[0]), int(c.geom[1])
            for f, o in ((g1, g2), (g2, g1)):
                if f in hit:
                    p = self.body_part.get(int(self.model.geom_bodyid[o]))
                    if p is not None:
                        hit[f].add(p)
        both = hit[f0] & hit[f1]
        return next(iter(sorted(both)), None)

    def _update(self, g: GripperState, dt: float) -> None:
        d = self.data
        sp = self.spec
        qf = d.qpos[self._finger_q[g.side]]
        if g.phase is GripperPhase.CLOSING:
            g.target = max(0.0, g.target - sp.finger_speed * dt)
            part = self._touching_part(g.side)
            if part is not None and (g.side, part) in self._eq:
                self._grasp(g.side, part)
                g.target = float(np.mean(qf))
                g.phase = GripperPhase.IDLE
                for fn in self.on_grasp:
                    fn(g.side, part)
            elif g.target <= 0.0 and np.all(np.abs(d.qvel[self._finger_dof[g.side]]) < 1e-3):
                g.phase = GripperPhase.IDLE
        elif g.phase is GripperPhase.OPENING:
            g.target = min(sp.finger_open, g.target + sp.finger_speed * dt)
            if g.target >= sp.finger_open and np.all(np.abs(qf - g.target) < 2e-4):
                g.phase = GripperPhase.IDLE
        for a in self._finger_act[g.side]:
            d.ctrl[a] = g.target
