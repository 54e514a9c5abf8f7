"""A Franka Panda inserting a peg into a fixed hole in MuJoCo: proof that nothing is YuMi-specific.

The same programs (``examples/plunger_insertion.task``) run on it: the task
``rel`` is the peg tip relative to a fixed frame at the hole's rim (z into the
hole), over the Panda's 7 joints. The plant is MuJoCo loading
``example-robot-data``'s Panda URDF (collision meshes; the finger joints are
removed, the fingers rigid), a fixed block with a bore made of a ring of boxes
(chamfered entry ring, diametral clearance ``clearance_mm``), and a peg held
by a soft weld. The servo is a joint PD with the plant's gravity and Coriolis
compensation; the controller integrates its own command (as on the YuMi
cell); the wrench is the momentum observer's estimate (42)-(44) from the
applied motor torques. Physics at 1 kHz, controller at ``rate_hz``.
"""

from __future__ import annotations

import math
import re
import tempfile
import time as _time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import mujoco
import numpy as np
import pinocchio as pin

from forceskills.control.controller import ReactiveForceController
from forceskills.errors import ConfigError
from forceskills.estimation.momentum_observer import MomentumObserver
from forceskills.estimation.wrench import WrenchEstimator
from forceskills.robots.loader import _panda_urdf, load_robot
from forceskills.robots.model import RobotModel
from forceskills.tasks.pose import COMPONENTS, PoseTask
from forceskills.tasks.stack import TaskJacobianStack

MM = 1e-3
#: start configuration of the arm (Franka's "ready" pose)
Q_READY = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, math.pi / 4])
PANDA_PARAMS = ("x_offset_mm", "y_offset_mm", "phi_offset_deg", "theta_offset_deg", "clearance_mm", "rate_hz",
                "seed", "torque_noise_Nm", "psi_offset_deg", "stiffness_N_m", "robot", "observer_gain")


@dataclass(frozen=True)
class PegGeometry:
    """Peg and hole (mm): a 12 mm peg, 60 mm long, held 10 mm from its top."""

    peg_radius: float = 6.0
    peg_length: float = 60.0
    grip_from_top: float = 10.0
    clearance: float = 0.3  # diametral
    bore_depth: float = 40.0
    entry_radius: float = 8.0  # a wider entry ring, 4 mm deep: the chamfer
    entry_depth: float = 4.0
    gap: float = 30.0  # tip above the rim at the start

    @property
    def tip_below_tcp(self) -> float:
        return self.peg_length - self.grip_from_top


@dataclass
class _Scene:
    geometry: PegGeometry


def _panda_mjcf_model() -> mujoco.MjSpec:
    """MuJoCo spec of the Panda URDF: package paths resolved, visuals dropped, fingers rigid."""
    urdf = _panda_urdf()
    txt = urdf.read_text()
    txt = re.sub(r"package://example-robot-data/robots/panda_description/", str(urdf.parents[1]) + "/", txt)
    txt = re.sub(r"<visual>.*?</visual>", "", txt, flags=re.S)
    with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as fh:
        fh.write(txt)
        path = fh.name
    spec = mujoco.MjSpec.from_file(path)
    Path(path).unlink(missing_ok=True)
    for e in list(spec.equalities):  # the URDF's finger mimic
        spec.delete(e)
    for j in ("panda_finger_joint1", "panda_finger_joint2"):
        el = spec.joint(j)
        if el is not None:
            spec.delete(el)
    return spec


def _robot_with_frames(g: PegGeometry, q0: np.ndarray) -> tuple[RobotModel, pin.SE3]:
    """The Panda controller model with a ``peg_tip`` frame and a fixed ``hole`` frame."""
    base = load_robot("panda")
    model = pin.Model(base.model)
    tcp = model.getFrameId("tcp")
    f = model.frames[tcp]
    tip = pin.Frame("peg_tip", f.parentJoint, tcp, f.placement * pin.SE3(np.eye(3), np.array(
        [0.0, 0.0, g.tip_below_tcp * MM])), pin.FrameType.OP_FRAME)
    model.addFrame(tip)
    data = model.createData()
    pin.framesForwardKinematics(model, data, q0)
    T_tip = data.oMf[model.getFrameId("peg_tip")]
    # the hole's rim frame: the tip's orientation at the start, g.gap further along its z
    T_hole = pin.SE3(T_tip.rotation.copy(), T_tip.translation + T_tip.rotation[:, 2] * g.gap * MM)
    model.addFrame(pin.Frame("hole", 0, 0, T_hole, pin.FrameType.OP_FRAME))
    robot = RobotModel(name="panda", model=model, v_max=base.v_max, a_max=base.a_max,
                       urdf_path=base.urdf_path, groups=dict(base.groups), limit_notes=base.limit_notes)
    return robot, T_hole


def _build_scene(g: PegGeometry, T_hole: pin.SE3, T_tcp0: pin.SE3) -> mujoco.MjModel:
    spec = _panda_mjcf_model()
    spec.option.timestep = 0.001
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    wb = spec.worldbody
    floor = wb.add_geom()
    floor.type, floor.size, floor.pos = mujoco.mjtGeom.mjGEOM_PLANE, [1, 1, 0.01], [0, 0, 0]
    light = wb.add_light()
    light.pos, light.dir = [0.5, 0, 1.5], [0, 0, -1]
    # the block with the bore: its frame at the rim, z up (against the hole frame's z)
    R_up = T_hole.rotation @ np.diag([1.0, -1.0, -1.0])
    q_up = np.zeros(4)
    mujoco.mju_mat2Quat(q_up, R_up.flatten())
    blk = wb.add_body()
    blk.name, blk.pos, blk.quat = "body", T_hole.translation.tolist(), q_up.tolist()
    r_bore = g.peg_radius + 0.5 * g.clearance
    n = 16
    t = 4.0 * MM
    # the bore: a ring of boxes below the chamfer
    e = g.entry_depth * MM
    rb = r_bore * MM
    h = (g.bore_depth * MM - e)
    half_w = (rb + t) * math.tan(math.pi / n) + 0.2 * MM
    for k in range(n):
        a = 2 * math.pi * k / n
        gm = blk.add_geom()
        gm.type, gm.size = mujoco.mjtGeom.mjGEOM_BOX, [0.5 * t, half_w, 0.5 * h]
        rc = rb + 0.5 * t
        gm.pos = [rc * math.cos(a), rc * math.sin(a), -e - 0.5 * h]
        gm.quat = [math.cos(a / 2), 0, 0, math.sin(a / 2)]
        gm.rgba = [0.6, 0.7, 0.9, 1]
    # the chamfer: boxes tilted by 45 deg whose inner faces form a cone from the
    # bore's radius at depth e to radius + e at the rim
    c45 = math.sqrt(0.5)
    r_mid = rb + 0.5 * e
    half_w = (r_mid + e + t) * math.tan(math.pi / n) + 0.4 * MM
    for k in range(n):
        a = 2 * math.pi * k / n
        q_rot = np.zeros(4)
        qz = np.array([math.cos(a / 2), 0, 0, math.sin(a / 2)])
        qy = np.array([math.cos(math.pi / 8), 0, math.sin(math.pi / 8), 0])
        mujoco.mju_mulQuat(q_rot, qz, qy)
        rc = r_mid + 0.5 * t * c45
        zc = -0.5 * e - 0.5 * t * c45
        gm = blk.add_geom()
        gm.type, gm.size = mujoco.mjtGeom.mjGEOM_BOX, [0.5 * t, half_w, 0.5 * e / c45 + 0.5 * MM]
        gm.pos = [rc * math.cos(a), rc * math.sin(a), zc]
        gm.quat = q_rot.tolist()
        gm.rgba = [0.5, 0.6, 0.85, 1]
    bottom = blk.add_geom()
    bottom.type, bottom.size = mujoco.mjtGeom.mjGEOM_CYLINDER, [(r_bore + 4) * MM, 2 * MM, 0]
    bottom.pos = [0, 0, -(g.bore_depth + 2) * MM]
    # the peg: a free body whose origin is its tip, axis along the tcp z
    T_tip0 = T_tcp0 * pin.SE3(np.eye(3), np.array([0.0, 0.0, g.tip_below_tcp * MM]))
    qp = np.zeros(4)
    mujoco.mju_mat2Quat(qp, T_tip0.rotation.flatten())
    peg = wb.add_body()
    peg.name, peg.pos, peg.quat = "plunger", T_tip0.translation.tolist(), qp.tolist()
    peg.add_freejoint()
    pg = peg.add_geom()
    pg.type, pg.size = mujoco.mjtGeom.mjGEOM_CAPSULE, [g.peg_radius * MM, 0.5 * (g.peg_length - 2 * g.peg_radius) * MM, 0]
    pg.pos = [0, 0, -0.5 * g.peg_length * MM]
    pg.mass = 0.005  # a light plastic peg, like the YuMi's plunger
    pg.rgba = [0.9, 0.6, 0.2, 1]
    # the held peg does not collide with the hand that holds it (the weld models the grip)
    for bname in ("panda_link6", "panda_link7", "panda_link8", "panda_hand", "panda_leftfinger", "panda_rightfinger"):
        if spec.body(bname) is not None:
            ex = spec.add_exclude()
            ex.bodyname1, ex.bodyname2 = bname, "plunger"
    eq = spec.add_equality()
    eq.type, eq.name1, eq.name2, eq.name = mujoco.mjtEq.mjEQ_WELD, "panda_link7", "plunger", "grasp"
    eq.objtype = mujoco.mjtObj.mjOBJ_BODY
    eq.solref = [0.01, 1.0]
    cam = wb.add_camera()
    cam.name = "overview"
    cam.pos = (T_hole.translation + np.array([0.6, -0.6, 0.4])).tolist()
    cam.mode = mujoco.mjtCamLight.mjCAMLIGHT_TARGETBODY
    cam.targetbody = "body"
    return spec.compile()


class PandaPegCell:
    """The Panda peg-in-hole cell (the :class:`~forceskills.sim.cell.Cell` protocol)."""

    def __init__(self, params: Mapping[str, Any] | None = None) -> None:
        p = dict(params or {})
        unknown = set(p) - set(PANDA_PARAMS)
        if unknown:
            raise ConfigError(f"robot=panda: unknown keys {sorted(unknown)}; valid: {', '.join(PANDA_PARAMS)}")
        rate = float(p.get("rate_hz", 250.0))
        if abs(1000.0 / rate - round(1000.0 / rate)) > 1e-9:
            raise ConfigError(f"rate_hz must divide the 1 kHz physics rate, got {rate}")
        self.g = PegGeometry(clearance=float(p.get("clearance_mm", 0.3)))
        self.scene = _Scene(self.g)
        self.params = p
        robot, T_hole = _robot_with_frames(self.g, Q_READY)
        self.robot = robot
        rel = PoseTask(robot, "peg_tip", "hole", COMPONENTS, name="rel")
        self.controller = ReactiveForceController(robot, [rel], ts=1.0 / rate)
        self.ts = self.controller.ts
        data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, Q_READY)
        T_tcp0 = pin.SE3(data.oMf[robot.frame_id("tcp")])
        self.model = _build_scene(self.g, T_hole, T_tcp0)
        self.data = mujoco.MjData(self.model)
        m, d = self.model, self.data
        self._qadr = np.array([m.joint(f"panda_joint{i}").qposadr[0] for i in range(1, 8)])
        self._dadr = np.array([m.joint(f"panda_joint{i}").dofadr[0] for i in range(1, 8)])
        d.qpos[self._qadr] = Q_READY
        self._eq = m.equality("grasp").id
        mujoco.mj_forward(m, d)
        # weld the peg where it is now (relative pose at the start)
        b1, b2 = m.body("panda_link7").id, m.body("plunger").id
        R1 = d.xmat[b1].reshape(3, 3)
        m.eq_data[self._eq, 0:3] = 0.0
        m.eq_data[self._eq, 3:6] = R1.T @ (d.xpos[b2] - d.xpos[b1])
        qi = np.zeros(4)
        mujoco.mju_negQuat(qi, d.xquat[b1])
        rq = np.zeros(4)
        mujoco.mju_mulQuat(rq, qi, d.xquat[b2])
        m.eq_data[self._eq, 6:10] = rq
        d.eq_active[self._eq] = 1
        mujoco.mj_forward(m, d)
        # servo: joint PD, bandwidth 150 rad/s on the diagonal of the plant's mass matrix
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, M, d.qM) if hasattr(d, "qM") else mujoco.mj_fullM(m, d, M)
        mdiag = np.diag(M)[self._dadr]
        w = 150.0
        self.kp = mdiag * w * w
        self.kd = 2.0 * mdiag * w
        self.tau_max = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
        self.substeps = int(round(self.ts / m.opt.timestep))
        self.time = 0.0
        self.wall_time = 0.0
        self.info: dict[str, Any] = {"look_and_move": "not used (no cap)", "robot": "panda"}
        self.rng = np.random.default_rng(int(p.get("seed", 0)))
        self.torque_noise = float(p.get("torque_noise_Nm", 0.01))
        n = 7
        self.observer = MomentumObserver(robot, gain=float(p.get("observer_gain", 60.0)))
        self.estimator = WrenchEstimator.single(self.controller.m, n)
        self._q_cmd = Q_READY.copy()
        self._v_cmd = np.zeros(n)
        self._tau = np.zeros(n)
        self._tau_ext = np.zeros(n)
        self._mu = np.zeros(self.controller.m)
        self._mu_true = np.zeros(self.controller.m)
        self._first = True
        self._stack = TaskJacobianStack(self.controller)
        self._hooks: list[tuple[int, Callable[["PandaPegCell"], None]]] = []
        self._renderer: mujoco.Renderer | None = None
        self._recording: dict[str, Any] | None = None
        self.frames: list[np.ndarray] = []
        self.cycles = 0
        self.grippers = {"follower": True, "leader": True}

    # ------------------------------------------------------------------ cycle
    def _jacobian(self, q: np.ndarray) -> np.ndarray:
        """The controller's stacked task Jacobian on a private workspace (the
        controller's own state is never touched)."""
        return self._stack.evaluate(q)

    def read(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t0 = _time.perf_counter()
        d = self.data
        q = d.qpos[self._qadr].copy()
        v = d.qvel[self._dadr].copy()
        tau = self._tau + (self.rng.normal(0.0, self.torque_noise, 7) if self.torque_noise > 0 else 0.0)
        if self._first:
            self.observer.reset(q, v)
            self._first = False
            r = self.observer.r
        else:
            r = self.observer.update(q, v, tau, self.ts)
        self.estimator.estimate(self._jacobian(q), r, out=self._mu)
        self.wall_time += _time.perf_counter() - t0
        if float(np.max(np.abs(self._q_cmd - q))) > 0.02:  # a blocked arm: re-synchronise
            self._q_cmd[:], self._v_cmd[:] = q, v
        return self._q_cmd, self._v_cmd, self._mu

    def write(self, q_next: np.ndarray, v_next: np.ndarray) -> None:
        t0 = _time.perf_counter()
        m, d = self.model, self.data
        q0, v0 = self._q_cmd.copy(), self._v_cmd.copy()
        a = (np.asarray(v_next) - v0) / self.ts
        self._tau[:] = 0.0
        self._tau_ext[:] = 0.0
        for k in range(self.substeps):
            s = (k + 1) * m.opt.timestep
            qr = q0 + v0 * s + 0.5 * a * s * s
            vr = v0 + a * s
            q = d.qpos[self._qadr]
            v = d.qvel[self._dadr]
            tau = self.kp * (qr - q) + self.kd * (vr - v) + d.qfrc_bias[self._dadr]
            np.clip(tau, -self.tau_max, self.tau_max, out=tau)
            d.qfrc_applied[self._dadr] = tau
            mujoco.mj_step(m, d)
            self._tau += tau
            self._tau_ext += d.qfrc_constraint[self._dadr]
        self._tau /= self.substeps
        self._tau_ext /= self.substeps
        self._q_cmd[:] = q_next
        self._v_cmd[:] = v_next
        self.time += self.ts
        self.cycles += 1
        self.wall_time += _time.perf_counter() - t0
        if self._recording is not None and self.time >= self._recording["next"]:
            self.frames.append(self.grab_frame())
            self._recording["next"] += 1.0 / self._recording["fps"]
        for every, fn in self._hooks:
            if self.cycles % every == 0:
                fn(self)

    # ------------------------------------------------------------- the rest
    def true_wrench(self) -> np.ndarray:
        """The constraint torques on the arm (the weld holding the peg) through the same (Jᵀ)†."""
        q = self.data.qpos[self._qadr].copy()
        return WrenchEstimator.single(self.controller.m, 7).estimate(self._jacobian(q), self._tau_ext,
                                                                      out=self._mu_true)

    def spring_force(self) -> float:
        return 0.0

    def part_pose(self, part: str) -> pin.SE3:
        b = self.model.body(part).id
        return pin.SE3(self.data.xmat[b].reshape(3, 3).copy(), self.data.xpos[b].copy())

    def set_gripper(self, name: str, closed: bool) -> None:
        side = {"right": "follower", "left": "leader"}.get(name, name)
        self.grippers[side] = closed
        if side == "follower" and not closed:
            self.data.eq_active[self._eq] = 0

    def gripper_busy(self, name: str) -> bool:
        return False

    def named_pose(self, name: str) -> dict[str, float] | None:
        if name != "appr_ins":
            return None
        p = self.params
        return {"rel.x": float(p.get("x_offset_mm", 0.0)) * MM, "rel.y": float(p.get("y_offset_mm", 0.0)) * MM,
                "rel.z": -self.g.gap * MM, "rel.phi": math.radians(float(p.get("phi_offset_deg", 0.0))),
                "rel.theta": math.radians(float(p.get("theta_offset_deg", 0.0))), "rel.psi": 0.0}

    def grab_frame(self, width: int = 640, height: int = 480) -> np.ndarray:
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, height, width)
        self._renderer.update_scene(self.data, camera="overview")
        return self._renderer.render().copy()

    def start_recording(self, fps: float = 25.0) -> None:
        self.grab_frame()
        self.frames = []
        self._recording = {"fps": fps, "next": self.time}

    def stop_recording(self) -> list[np.ndarray]:
        self._recording = None
        return self.frames

    def add_hook(self, fn: Callable[["PandaPegCell"], None], every: int = 1) -> None:
        self._hooks.append((max(1, int(every)), fn))

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def make_panda_cell(params: Mapping[str, Any] | None = None) -> PandaPegCell:
    return PandaPegCell(params)
