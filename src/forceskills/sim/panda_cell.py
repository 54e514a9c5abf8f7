"""A Franka Panda inserting a peg into a fixed hole in MuJoCo: proof that nothing is YuMi-specific.

The same programs (``examples/plunger_insertion.task``) run on it: the task
``rel`` is the peg tip relative to a fixed frame at the hole's rim (z into the
hole), over the Panda's 7 joints. The plant is MuJoCo loading
``example-robot-data``'s Panda URDF (collision meshes; the finger joints are
removed, the fingers rigid), a fixed block with a bore made of a ring of boxes
(45° chamfer, diametral clearance ``clearance_mm``), and a 5 g peg held by a
weld (:class:`PegPhysics`). The servo (:class:`PandaServo`) is a joint
impedance on MuJoCo actuators, its damping integrated implicitly, with the
plant's gravity, Coriolis and M q̈ feed-forward; the controller integrates its
own command (as on the YuMi cell); the wrench is the momentum observer's
estimate (42)-(44) from the measured motor torques (the actuator torques
actually applied over the period, plus white noise). The true wrench (the
weld's constraint force on the arm) is for evaluation only. Physics at 1 kHz,
controller at ``rate_hz``. ``docs/simulation.md`` has the numbers.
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
from forceskills.estimation.momentum_observer import FrictionModel, MomentumObserver
from forceskills.estimation.wrench import WrenchEstimator
from forceskills.robots.loader import _panda_urdf, load_robot
from forceskills.robots.model import RobotModel
from forceskills.sim.cell import with_noise
from forceskills.sim.joint_limit_forces import add_joint_limit_forces
from forceskills.tasks.pose import COMPONENTS, PoseTask
from forceskills.tasks.stack import TaskJacobianStack

MM = 1e-3
#: the command is re-synchronised to the measurement when they differ by more than this on a joint (rad)
RESYNC_RAD = 0.02
#: start configuration of the arm (Franka's "ready" pose)
Q_READY = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, math.pi / 4])
PANDA_PARAMS = ("x_offset_mm", "y_offset_mm", "phi_offset_deg", "theta_offset_deg", "clearance_mm", "rate_hz",
                "seed", "torque_noise_Nm", "psi_offset_deg", "stiffness_N_m", "robot", "observer_gain")


@dataclass(frozen=True)
class PegGeometry:
    """Peg and hole (mm): a 12 mm peg, 70 mm long, held 10 mm from its top.

    The tip is 60 mm below the TCP, so with the peg at the bore's bottom the
    TCP is 20 mm above the rim and the Panda's fingertips (their collision
    boxes reach 9.5 mm beyond the TCP) clear the block by ~10 mm; with a
    60 mm peg they touched the rim at the bottom (0.5 mm).
    """

    peg_radius: float = 6.0
    peg_length: float = 70.0
    grip_from_top: float = 10.0
    clearance: float = 0.3  # diametral
    bore_depth: float = 40.0
    entry_depth: float = 4.0  # the 45° chamfer: from the bore's wall at this depth to the rim
    gap: float = 30.0  # tip above the rim at the start

    @property
    def tip_below_tcp(self) -> float:
        return self.peg_length - self.grip_from_top

    @property
    def bore_radius(self) -> float:
        return self.peg_radius + 0.5 * self.clearance

    @property
    def entry_radius(self) -> float:
        """Radius of the chamfer at the rim."""
        return self.bore_radius + self.entry_depth


#: the stiffness of libfranka's ``joint_impedance_control`` example (N·m/rad): a joint
#: impedance controller on the Panda's torque interface
JOINT_IMPEDANCE_K = (600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0)
#: the joint impedance libfranka's motion examples give the internal controller
#: (``Robot::setJointImpedance({{3000, 3000, 3000, 2500, 2500, 2000, 2000}})``), N·m/rad
FRANKA_JOINT_IMPEDANCE = (3000.0, 3000.0, 3000.0, 2500.0, 2500.0, 2000.0, 2000.0)


@dataclass(frozen=True)
class PandaServo:
    """The inner joint servo of the Panda on MuJoCo actuators.

    τ = Kp (q_ref − q) + Kd (q̇_ref − q̇) + g(q) + M(q) q̈_ref + C(q, q̇) q̇,
    clamped to ±tau_max (Franka's joint torque limits). A position actuator
    carries Kp, Kd; a motor the feed-forward Kd q̇_ref + M q̈_ref + C q̇ (the
    plant's own model, once per control period); g(q) is routed through the
    actuators (``actuatorgravcomp``). Kp is libfranka's joint impedance
    example (:data:`JOINT_IMPEDANCE_K`; ``kp=None``: Kp = I ω² at
    ``bandwidth``), Kd = 2 ζ √(Kp I) with ζ = 1 (or ``kd`` given), I the
    joint's diagonal inertia at the start pose. (The example's own damping,
    50/50/50/50/30/25/15 N·m·s/rad, is meant for the real joints' rotor
    inertia, which the URDF does not carry: on the URDF's bare wrist it is
    ζ ≈ 4-13, and the wrist can hardly follow the admittance.)

    Why this stiffness: the program's lateral admittance (M = 0.2 kg,
    D = 15 N·s/m at Ts = 4 ms) is stable only against an environment
    stiffness K < 2D/Ts = 7.5 kN/m (``docs/admittance.md``). Peg in bore, the
    arm's servo is the softest link: with these gains the tip's stiffness is
    1.5 / 1.1 / 1.3 kN/m (x / y / z); with :data:`FRANKA_JOINT_IMPEDANCE` it
    is 13 / 6.3 / 6.0 kN/m and the lateral admittance rings against the bore
    (``docs/simulation.md``).

    The damping must be integrated implicitly (``implicitfast`` does it for an
    actuator's velocity term): the mass matrix couples joints 1 and 3 (near-
    parallel axes at the ready pose) into a mode of inertia ≈0.006 kg·m², on
    which an explicit per-joint Kd must keep Δt·λ(M⁻¹Kd) < 2: it was ≈7 for
    the former 150 rad/s PD on ``qfrc_applied``, which chattered between the
    ±87 N·m limits every physics step (1.1 for these gains).
    """

    kp: tuple[float, ...] | None = JOINT_IMPEDANCE_K
    kd: tuple[float, ...] | None = None
    damping_ratio: float = 1.0  # only with kd=None
    bandwidth: float = 150.0  # rad/s, only with kp=None
    tau_max: tuple[float, ...] = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)  # N·m (Franka's limits)
    feedforward: bool = True

    def gains(self, inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Kp, Kd) per joint for the diagonal inertias ``inertia`` (kg·m²)."""
        I = np.asarray(inertia, dtype=float)
        kp = I * self.bandwidth**2 if self.kp is None else np.asarray(self.kp, dtype=float).copy()
        kd = 2.0 * self.damping_ratio * np.sqrt(kp * I) if self.kd is None else np.asarray(self.kd, dtype=float).copy()
        if kp.shape != (7,) or kd.shape != (7,) or np.any(kp <= 0) or np.any(kd <= 0):
            raise ConfigError("PandaServo: kp and kd need 7 positive values each")
        return kp, kd


@dataclass(frozen=True)
class PegPhysics:
    """Contact and grasp parameters of the peg cell, the YuMi's (``pipette_scene.PhysicsParams``).

    MuJoCo's soft constraints are mass-normalised, so the grasp's stiffness
    follows the peg's mass. Measured statically (arm holding, a load on the
    peg): with these values and the 5 g peg the grasp is 50 kN/m in
    translation and 0.6 N·m/rad in rotation about the tip (a peg pivoting
    between two finger pads; it lets a tilted peg align in the bore, as the
    YuMi's plunger does); with MuJoCo's default impedance (0.9-0.95) it is
    1 kN/m and < 0.004 N·m/rad, a peg turning freely in the hand; a 60 g peg
    is 0.6 MN/m and 7 N·m/rad, and at ±3° it wedges (``docs/simulation.md``).
    """

    #: peg/bore contacts: stiff (2 ms) with a hard impedance
    contact_solref: tuple[float, float] = (0.002, 1.0)
    contact_solimp: tuple[float, float, float] = (0.99, 0.999, 0.0005)
    #: peg/bore friction, plastic on plastic (or lubricated metal). Whitney's
    #: wedging condition: a peg tilted by θ makes two-point contact at a depth
    #: l ≈ c/θ (c the diametral clearance, 5.7 mm at 3°) and can wedge if
    #: l < µ·D (D = 12 mm); with µ = 0.5 or 1 the ±3° insertions wedge 18-23 mm deep
    friction: float = 0.25
    #: the grasp weld: 10 ms with a hard impedance, as the YuMi's
    weld_solref: tuple[float, float] = (0.01, 1.0)
    weld_solimp: tuple[float, float, float] = (0.999, 0.999, 0.001)
    peg_mass: float = 0.005  # kg, a light plastic peg like the YuMi's plunger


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


def _build_scene(g: PegGeometry, T_hole: pin.SE3, T_tcp0: pin.SE3, kp: np.ndarray, kd: np.ndarray,
                 servo: PandaServo, phys: PegPhysics) -> mujoco.MjModel:
    spec = _panda_mjcf_model()
    # the servo: a position actuator (Kp, Kd) and a feed-forward motor per arm joint,
    # gravity through the actuators, the total clamped to the joint's torque limit
    for i in range(7):
        jn = f"panda_joint{i + 1}"
        j = spec.joint(jn)
        j.actfrclimited = mujoco.mjtLimited.mjLIMITED_TRUE
        j.actfrcrange = [-servo.tau_max[i], servo.tau_max[i]]
        j.actgravcomp = True
    for i in range(7):
        a = spec.add_actuator()
        a.name, a.target, a.trntype = f"servo_panda_joint{i + 1}", f"panda_joint{i + 1}", mujoco.mjtTrn.mjTRN_JOINT
        a.set_to_position(kp=float(kp[i]), kv=float(kd[i]))
    for i in range(7):
        a = spec.add_actuator()
        a.name, a.target, a.trntype = f"ff_panda_joint{i + 1}", f"panda_joint{i + 1}", mujoco.mjtTrn.mjTRN_JOINT
        a.set_to_motor()
    for b in spec.bodies:
        if b.name.startswith("panda_"):
            b.gravcomp = 1.0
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
    bore_geoms: list[Any] = []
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
        bore_geoms.append(gm)
    # the chamfer: boxes tilted by 45 deg whose inner faces form a cone from the
    # bore's radius at depth e to radius + e at the rim. Each face ends exactly on
    # the bore's wall at depth e (a face running on past it would stand proud of
    # the wall, a lip that stops the peg) and runs 0.5 mm on above the rim.
    c45 = math.sqrt(0.5)
    r_mid = rb + 0.5 * e
    half_w = (r_mid + e + t) * math.tan(math.pi / n) + 0.4 * MM
    ext = 0.5 * MM
    for k in range(n):
        a = 2 * math.pi * k / n
        q_rot = np.zeros(4)
        qz = np.array([math.cos(a / 2), 0, 0, math.sin(a / 2)])
        qy = np.array([math.cos(math.pi / 8), 0, math.sin(math.pi / 8), 0])
        mujoco.mju_mulQuat(q_rot, qz, qy)
        rc = r_mid + 0.5 * t * c45 + 0.5 * ext * c45
        zc = -0.5 * e - 0.5 * t * c45 + 0.5 * ext * c45
        gm = blk.add_geom()
        gm.type, gm.size = mujoco.mjtGeom.mjGEOM_BOX, [0.5 * t, half_w, 0.5 * e / c45 + 0.5 * ext]
        gm.pos = [rc * math.cos(a), rc * math.sin(a), zc]
        gm.quat = q_rot.tolist()
        gm.rgba = [0.5, 0.6, 0.85, 1]
        bore_geoms.append(gm)
    bottom = blk.add_geom()
    bottom.type, bottom.size = mujoco.mjtGeom.mjGEOM_CYLINDER, [(r_bore + 4) * MM, 2 * MM, 0]
    bottom.pos = [0, 0, -(g.bore_depth + 2) * MM]
    bore_geoms.append(bottom)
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
    pg.mass = phys.peg_mass
    pg.rgba = [0.9, 0.6, 0.2, 1]
    for gm in bore_geoms + [pg]:
        gm.solref = list(phys.contact_solref)
        gm.solimp = list(phys.contact_solimp) + [0.5, 2.0]
        gm.friction = [phys.friction, 0.005, 0.0001]
    # the held peg does not collide with the hand that holds it (the weld models the grip)
    for bname in ("panda_link6", "panda_link7", "panda_link8", "panda_hand", "panda_leftfinger", "panda_rightfinger"):
        if spec.body(bname) is not None:
            ex = spec.add_exclude()
            ex.bodyname1, ex.bodyname2 = bname, "plunger"
    eq = spec.add_equality()
    eq.type, eq.name1, eq.name2, eq.name = mujoco.mjtEq.mjEQ_WELD, "panda_link7", "plunger", "grasp"
    eq.objtype = mujoco.mjtObj.mjOBJ_BODY
    eq.solref = list(phys.weld_solref)
    eq.solimp = list(phys.weld_solimp) + [0.5, 2.0]
    cam = wb.add_camera()
    cam.name = "overview"
    cam.pos = (T_hole.translation + np.array([0.6, -0.6, 0.4])).tolist()
    cam.mode = mujoco.mjtCamLight.mjCAMLIGHT_TARGETBODY
    cam.targetbody = "body"
    return spec.compile()


class PandaPegCell:
    """The Panda peg-in-hole cell (the :class:`~forceskills.sim.cell.Cell` protocol).

    ``servo`` and ``physics`` default to :class:`PandaServo` and :class:`PegPhysics`.
    """

    def __init__(self, params: Mapping[str, Any] | None = None, servo: PandaServo | None = None,
                 physics: PegPhysics | None = None) -> None:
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
        self.servo = servo or PandaServo()
        self.physics = physics or PegPhysics()
        robot, T_hole = _robot_with_frames(self.g, Q_READY)
        self.robot = robot
        rel = PoseTask(robot, "peg_tip", "hole", COMPONENTS, name="rel")
        self.controller = ReactiveForceController(robot, [rel], ts=1.0 / rate)
        self.ts = self.controller.ts
        data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, Q_READY)
        T_tcp0 = pin.SE3(data.oMf[robot.frame_id("tcp")])
        # servo gains on the diagonal inertia at the start pose
        # (the controller's model; MuJoCo's mass matrix of the same URDF agrees to 1e-15)
        mdiag = np.diag(pin.crba(robot.model, data, Q_READY)).copy()
        self.kp, self.kd = self.servo.gains(mdiag)
        self.tau_max = np.asarray(self.servo.tau_max, dtype=float)
        self.model = _build_scene(self.g, T_hole, T_tcp0, self.kp, self.kd, self.servo, self.physics)
        self.data = mujoco.MjData(self.model)
        m, d = self.model, self.data
        self._qadr = np.array([m.joint(f"panda_joint{i}").qposadr[0] for i in range(1, 8)])
        self._dadr = np.array([m.joint(f"panda_joint{i}").dofadr[0] for i in range(1, 8)])
        self._servo = slice(m.actuator("servo_panda_joint1").id, m.actuator("servo_panda_joint7").id + 1)
        self._ff = slice(m.actuator("ff_panda_joint1").id, m.actuator("ff_panda_joint7").id + 1)
        d.qpos[self._qadr] = Q_READY
        d.ctrl[self._servo] = Q_READY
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
        self.substeps = int(round(self.ts / m.opt.timestep))
        self.time = 0.0
        self.wall_time = 0.0
        self.info: dict[str, Any] = {"look_and_move": "not used (no cap)", "robot": "panda",
                                     "servo": self.servo, "physics": self.physics}
        self.rng = np.random.default_rng(int(p.get("seed", 0)))
        self.torque_noise = float(p.get("torque_noise_Nm", 0.01))
        n = 7
        # the observer's model is the URDF's (Pinocchio), with its joint damping as known friction
        friction = FrictionModel(np.asarray(robot.model.damping, dtype=float).copy(), np.zeros(n))
        self.observer = MomentumObserver(robot, gain=float(p.get("observer_gain", 60.0)), friction=friction)
        self.estimator = WrenchEstimator.single(self.controller.m, n)
        self._true_estimator = WrenchEstimator.single(self.controller.m, n)
        self._q_cmd = Q_READY.copy()
        self._v_cmd = np.zeros(n)
        self._mu = np.zeros(self.controller.m)
        self._mu_true = np.zeros(self.controller.m)
        self._stack = TaskJacobianStack(self.controller)
        # ---- servo reference and measurement work arrays (the hot loop allocates nothing it can avoid)
        N, dt = self.substeps, float(m.opt.timestep)
        # reference samples over a period, from the last command (q_k, q̇_k) with the constant
        # acceleration that reaches q̇_{k+1}: the controller's own double-integrator path (34);
        # positions at the start of each physics step (the stiffness acts on the state the
        # step integrates from), velocities at its end (implicitfast integrates the damping
        # at the new velocity)
        self._s0 = (np.arange(N) * dt)[:, None]
        self._s1 = self._s0 + dt
        self._half_s0sq = 0.5 * self._s0 * self._s0
        self._qr = np.zeros((N, n))
        self._vr = np.zeros((N, n))
        self._tmpN = np.zeros((N, n))
        self._aff = np.zeros(n)
        self._a_nv = np.zeros(m.nv)
        self._Ma_nv = np.zeros(m.nv)
        self._tff = np.zeros(n)
        self._tau = np.zeros(n)  # the mean motor torque over the last period (the measurement)
        self._tau_sum = np.zeros(n)
        self._tau_step = np.zeros(n)
        self._sat_corr = np.zeros(n)
        self._v_start = np.zeros(n)
        self._v_prev = np.zeros(n)
        self._tmp = np.zeros(n)
        self._nbuf = np.zeros(n)
        self._sat = self.tau_max * (1.0 - 1e-9)
        self._satmask = np.zeros(n, dtype=bool)
        self._q_meas = np.zeros(n)
        self._v_meas = np.zeros(n)
        self._q_true = np.zeros(n)
        self._tau_ext = np.zeros(n)
        self._tau_ext_sum = np.zeros(n)
        self._internal = np.zeros(m.nv)
        self._have_tau = False
        self._hooks: list[tuple[int, Callable[["PandaPegCell"], None]]] = []
        self._renderer: mujoco.Renderer | None = None
        self._recording: dict[str, Any] | None = None
        self.frames: list[np.ndarray] = []
        self.cycles = 0
        self.resyncs = 0
        self.grippers = {"follower": True, "leader": True}

    # ------------------------------------------------------------------ cycle
    def _jacobian(self, q: np.ndarray) -> np.ndarray:
        """The controller's stacked task Jacobian on a private workspace (the
        controller's own state is never touched)."""
        return self._stack.evaluate(q)

    def read(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Measured q, q̇ and µ = (Jᵀ)† r (44), r the momentum observer's residual (42)-(43)
        fed with the measured motor torque (plus white noise ``torque_noise_Nm``)."""
        t0 = _time.perf_counter()
        d = self.data
        q, v = self._q_meas, self._v_meas
        d.qpos.take(self._qadr, out=q)
        d.qvel.take(self._dadr, out=v)
        if not self._have_tau:  # before the first period: the holding torque
            self._tau[:] = d.qfrc_actuator[self._dadr]
        tau = with_noise(self.rng, self._tau, self.torque_noise, self._nbuf)
        r = self.observer.update(q, v, tau, self.ts)  # the first call only initialises (r = 0)
        self.estimator.estimate(self._jacobian(q), r, out=self._mu)
        self.wall_time += _time.perf_counter() - t0
        e = self._tmp
        np.subtract(self._q_cmd, q, out=e)
        np.abs(e, out=e)
        if e.max() > RESYNC_RAD:  # a blocked arm: re-synchronise the command to the measurement
            self._q_cmd[:], self._v_cmd[:] = q, v
            self.resyncs += 1
        return self._q_cmd, self._v_cmd, self._mu

    def write(self, q_next: np.ndarray, v_next: np.ndarray) -> None:
        """Servo along the controller's path to (q_{k+1}, q̇_{k+1}) over one period (``substeps`` physics steps)."""
        t0 = _time.perf_counter()
        m, d = self.model, self.data
        dadr, kd = self._dadr, self.kd
        q0, v0 = self._q_cmd, self._v_cmd
        a = self._aff
        np.subtract(v_next, v0, out=a)
        a /= self.ts
        # q_ref(s) = q_k + q̇_k s + ½ a s², q̇_ref(s) = q̇_k + a s
        qr, vr, tmp = self._qr, self._vr, self._tmpN
        np.multiply(self._s0, v0, out=qr)
        np.multiply(self._half_s0sq, a, out=tmp)
        qr += tmp
        qr += q0
        np.multiply(self._s1, a, out=vr)
        vr += v0
        # motor command per step: Kd q̇_ref + [M(q) a + C(q, q̇) q̇] (the plant's own model, once per
        # period); g(q) goes through actuatorgravcomp
        tff = self._tff
        if self.servo.feedforward:
            self._a_nv[dadr] = a
            mujoco.mj_mulM(m, d, self._Ma_nv, self._a_nv)
            d.qfrc_bias.take(dadr, out=tff)
            d.qfrc_gravcomp.take(dadr, out=self._tmp)
            tff -= self._tmp
            self._Ma_nv.take(dadr, out=self._tmp)
            tff += self._tmp
        else:
            tff[:] = 0.0
        self._tau_sum[:] = 0.0
        self._tau_ext_sum[:] = 0.0
        self._sat_corr[:] = 0.0
        ctrl, qvel, qfrc = d.ctrl, d.qvel, d.qfrc_actuator
        ts_, vp, sat = self._tau_step, self._v_prev, self._satmask
        qvel.take(dadr, out=self._v_start)
        for k in range(self.substeps):
            ctrl[self._servo] = qr[k]
            np.multiply(vr[k], kd, out=ts_)
            ts_ += tff
            ctrl[self._ff] = ts_
            qvel.take(dadr, out=vp)
            mujoco.mj_step(m, d)
            qfrc.take(dadr, out=ts_)
            self._tau_sum += ts_
            np.abs(ts_, out=ts_)
            np.greater_equal(ts_, self._sat, out=sat)
            if sat.any():  # a clamped joint: MuJoCo drops its implicit damping term
                qvel.take(dadr, out=self._tmp)
                vp -= self._tmp
                vp *= kd
                vp *= sat
                self._sat_corr -= vp
            self._accumulate_truth()
        # the torque applied over the period: implicitfast integrates the damping at the new
        # velocity, τ_n = f(q̇_n) − Kd (q̇_{n+1} − q̇_n); summed over the period the correction
        # telescopes to −Kd (q̇_end − q̇_start)
        qvel.take(dadr, out=self._tmp)
        self._tmp -= self._v_start
        self._tmp *= kd
        self._tau_sum -= self._tmp
        self._tau_sum += self._sat_corr
        np.divide(self._tau_sum, self.substeps, out=self._tau)
        np.divide(self._tau_ext_sum, self.substeps, out=self._tau_ext)
        self._have_tau = True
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

    def _accumulate_truth(self) -> None:
        """τ_ext on the arm joints in the step just taken: the constraint forces (the
        grasp weld, contacts on the arm) minus the joints' own limit forces, plus
        any torque a test applies (``qfrc_applied``)."""
        d, m = self.data, self.model
        internal = self._internal
        np.copyto(internal, d.qfrc_constraint)
        add_joint_limit_forces(m, d, internal, -1.0)
        internal += d.qfrc_applied
        self._tau_ext_sum += internal[self._dadr]

    # ------------------------------------------------------------- the rest
    def true_wrench(self) -> np.ndarray:
        """The true τ_ext on the arm (the weld holding the peg) through the same (Jᵀ)†, for evaluation only."""
        q = self._q_true
        self.data.qpos.take(self._qadr, out=q)
        return self._true_estimator.estimate(self._jacobian(q), self._tau_ext, out=self._mu_true)

    @property
    def measured_torque(self) -> np.ndarray:
        """Mean motor torque over the last period (noise-free), N·m."""
        return self._tau

    @property
    def residual(self) -> np.ndarray:
        """The observer's last r ≈ τ_ext (N·m)."""
        return self.observer.r

    def true_external_torque(self) -> np.ndarray:
        """Mean τ_ext on the arm joints over the last period (N·m)."""
        return self._tau_ext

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
