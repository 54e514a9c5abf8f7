"""The MuJoCo cell: the simulated YuMi pipette cell behind the cell protocol (``sim/cell.py``).

Per control period (``ts = 1/rate_hz``, 250 Hz by default, up to 1 kHz) the
cell runs ``ts / timestep`` physics steps (1 ms each by default):

* :meth:`MujocoCell.write` hands the joint references (q_{k+1}, q̇_{k+1}) to
  the inner joint servo, IRC5-like: the reference stream is interpolated by
  cubic Hermite segments between successive references, and each arm joint's
  actuator applies  τ = Kp (q_ref − q) + Kd (q̇_ref − q̇) + g(q)  (g from the
  plant's own model, ``actuatorgravcomp``), clamped to ±τ_max
  (``ServoParams``, ``docs/simulation.md``). The grippers move at 25 mm/s.
* :meth:`MujocoCell.read` returns the *measured* joint positions and
  velocities (optional white noise) and the wrench µ per controller axis
  estimated sensorlessly: the generalized-momentum observer (42)-(43) on the
  controller's Pinocchio model, fed with the measured motor torques (the
  actuator torques actually applied over the period, plus white noise of
  ``torque_noise_Nm``), then µ = (Jᵀ)† r (44) with the stacked task
  Jacobian, the relative task over the follower's joints and the leader's
  task over the leader's.

The true external wrench (welds and contacts acting on the robot, from
MuJoCo's constraint forces) is computed separately, only for evaluation:
:meth:`MujocoCell.true_wrench`, :meth:`MujocoCell.true_contact_force`; it never
reaches ``read()``.

Grasping is real: :meth:`MujocoCell.set_gripper` closes the fingers (on the
plant's finger actuators); when both fingers of a gripper touch the same
part, a weld equality between the gripper and the part is switched on at
their current relative pose (and the fingers' own contacts are switched off
while the weld holds, see ``docs/simulation.md``); opening switches the weld
off first, so a released part is a free body again.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time as _time
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import mujoco
import numpy as np
import pinocchio as pin

from forceskills.control.controller import ReactiveForceController
from forceskills.errors import ConfigError
from forceskills.estimation.momentum_observer import FrictionModel, MomentumObserver
from forceskills.estimation.wrench import WrenchBlock, WrenchEstimator
from forceskills.robots.model import RobotModel
from forceskills.sim import pipette_scene as ps
from forceskills.sim.cell import with_noise
from forceskills.sim.joint_limit_forces import add_joint_limit_forces
from forceskills.tasks.stack import TaskJacobianStack
from forceskills.tasks.pose import COMPONENTS, PoseTask

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

_ALIASES = {"leader": "left", "follower": "right", "l": "left", "r": "right", "left": "left", "right": "right"}
_FRICTION_DOF = int(mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF)
#: --set keys the factory understands
CELL_PARAMS = ("x_offset_mm", "y_offset_mm", "phi_offset_deg", "theta_offset_deg", "psi_offset_deg",
               "clearance_mm", "stiffness_N_m", "torque_noise_Nm", "q_noise_rad", "v_noise_rad_s", "rate_hz",
               "seed", "cap_yaw_deg", "observer_gain", "friction_scale", "look", "feedback")
#: keys that belong to the scenario runner; accepted and ignored here
RUNNER_PARAMS = ("speed_mm_s", "program", "robot")


class RenderingUnavailable(RuntimeError):
    """Offscreen rendering could not be set up (no GL context: try MUJOCO_GL=egl)."""


@dataclass(frozen=True)
class NoiseParams:
    """Measurement noise (white, Gaussian standard deviations)."""

    torque_noise_Nm: float = 0.01
    q_noise_rad: float = 0.0
    v_noise_rad_s: float = 0.0

    def __post_init__(self) -> None:
        for k in ("torque_noise_Nm", "q_noise_rad", "v_noise_rad_s"):
            v = getattr(self, k)
            if not (v >= 0 and math.isfinite(v)):
                raise ConfigError(f"{k} must be a finite value >= 0, got {v}")


@dataclass
class _Gripper:
    side: str
    phase: str = "idle"  # idle | closing | opening
    closed: bool = False
    target: float = 0.0
    held: str | None = None
    eq_id: int = -1


class MujocoCell:
    """A :class:`~forceskills.sim.cell.Cell` on a MuJoCo plant.

    Build it with :func:`make_pipette_cell` (or from a
    :class:`~forceskills.sim.pipette_scene.SceneBuild` and a controller whose
    robot model is the scene's, e.g. :func:`~forceskills.sim.pipette_scene.pipette_robot_model`).
    """

    def __init__(self, scene: ps.SceneBuild, controller: ReactiveForceController,
                 noise: NoiseParams | None = None, seed: int = 0, observer_gain: float | np.ndarray = 60.0,
                 friction_model: FrictionModel | None | str = "nominal", wrench_damping: float = 0.0,
                 offsets: Mapping[str, float] | None = None, look: str = "auto", track_truth: bool = True,
                 feedback: str = "command", resync_rad: float = 0.02) -> None:
        if feedback not in ("command", "measured"):
            raise ConfigError(f"feedback must be 'command' or 'measured', got '{feedback}'")
        #: which joint state the controller integrates (34) from: its own last
        #: command, as an external controller of a position-controlled robot
        #: does (the IRC5 tracks it; the servo error is what presses on a
        #: contact), or the measurement (re-seeding loses that error every
        #: cycle and the robot can hardly build a contact force).
        #: ``resync_rad``: the command is re-synchronised to the measurement
        #: when they differ by more than this on any joint (a blocked arm).
        self.feedback = feedback
        self.resync_rad = float(resync_rad)
        self.resyncs = 0
        self._q_cmd: np.ndarray | None = None
        self._v_cmd: np.ndarray | None = None
        self.scene = scene
        self.controller = controller
        self.ts = float(controller.ts)
        self.time = 0.0
        self.cycles = 0
        self.model = mujoco.MjModel.from_xml_string(scene.xml)
        self.data = mujoco.MjData(self.model)
        m, d = self.model, self.data
        dt = float(m.opt.timestep)
        n_sub = self.ts / dt
        if abs(n_sub - round(n_sub)) > 1e-6 or round(n_sub) < 1:
            raise ConfigError(f"the control period {self.ts} s must be a multiple of the physics step {dt} s")
        self.substeps = int(round(n_sub))
        self.noise = noise or NoiseParams()
        self.rng = np.random.default_rng(seed)
        self.offsets = {k: float(v) for k, v in (offsets or {}).items()}
        self.look = look
        self.track_truth = track_truth
        robot = controller.robot
        if tuple(robot.joint_names) != ps.ARM_JOINTS:
            raise ConfigError("the controller's robot must have the 14 YuMi arm joints in file order")
        self.n = robot.nq
        # ---- indices
        self._qadr = np.array([m.joint(j).qposadr[0] for j in ps.ARM_JOINTS])
        self._dadr = np.array([m.joint(j).dofadr[0] for j in ps.ARM_JOINTS])
        self._servo = slice(m.actuator(f"servo_{ps.ARM_JOINTS[0]}").id, m.actuator(f"servo_{ps.ARM_JOINTS[-1]}").id + 1)
        self._ff = slice(m.actuator(f"ff_{ps.ARM_JOINTS[0]}").id, m.actuator(f"ff_{ps.ARM_JOINTS[-1]}").id + 1)
        assert self._servo.stop - self._servo.start == self.n and self._ff.stop - self._ff.start == self.n
        self.kp = scene.servo.per_joint("kp")
        self.kd = scene.servo.per_joint("kd")
        self.ki = scene.servo.per_joint("ki")
        self._ilim = scene.servo.integral_limit * scene.servo.per_joint("tau_max")
        self._integral = np.zeros(self.n)  # Ki ∫ e dt (N·m)
        self.tau_max = scene.servo.per_joint("tau_max")
        self._finger_act = {s: [m.actuator(f"finger_{j}").id for j in ps.FINGER_JOINTS[s]] for s in ("left", "right")}
        self._finger_q = {s: [m.joint(j).qposadr[0] for j in ps.FINGER_JOINTS[s]] for s in ("left", "right")}
        self._finger_dof = {s: [m.joint(j).dofadr[0] for j in ps.FINGER_JOINTS[s]] for s in ("left", "right")}
        self._finger_geoms = {s: [m.geom(g).id for g in ps.FINGER_GEOMS[s]] for s in ("left", "right")}
        self._finger_contype = {s: [int(m.geom_contype[g]) for g in self._finger_geoms[s]] for s in ("left", "right")}
        names = {m.body(i).name for i in range(m.nbody)}
        self._part_body = {p: m.body(p).id for p in ps.PARTS if p in names}
        self._body_part = {}
        for p, bid in self._part_body.items():
            for b in range(m.nbody):
                root = b
                while root != 0 and root not in self._part_body.values():
                    root = int(m.body_parentid[root])
                if root == bid:
                    self._body_part[b] = p
        self._eq = {(s, p): m.equality(f"grasp_{s}_{p}").id for s, p in ps.GRASPS if p in self._part_body}
        self._gbody = {s: m.body(ps.GRIPPER_BODY[s]).id for s in ("left", "right")}
        has_cap = "cap" in self._part_body
        self._spring_q = m.joint("cap_spring").qposadr[0] if has_cap else -1
        self._spring_k = float(m.jnt_stiffness[m.joint("cap_spring").id]) if has_cap else 0.0
        self._robot_bodies = np.array([b for b in range(1, m.nbody) if b not in self._body_part_ids()], dtype=int)
        self._qfrc_x = np.zeros(m.nv)
        self._robot_dof_mask = np.zeros(m.nv, dtype=bool)
        self._robot_dof_mask[self._dadr] = True
        # ---- state
        self._set_initial_state()
        self.grippers = {s: _Gripper(s) for s in ("left", "right")}
        self._grasp_yaw_plan: float | None = None
        self._look_yaw: float | None = None
        self._cap_in_tcp: float | None = None  # γ: cap yaw relative to the grasping TCP (look and move)
        self.info: dict[str, Any] = {}
        for side, part in scene.grasped.items():
            self._grasp(side, part)
            g = self.grippers[side]
            g.closed, g.target = True, scene.finger0[side]
        for side in ("left", "right"):
            if side not in scene.grasped:
                self.grippers[side].target = scene.servo.finger_open
            for a in self._finger_act[side]:
                d.ctrl[a] = self.grippers[side].target
        mujoco.mj_forward(m, d)
        # ---- servo reference and its interpolation
        self._qref = d.qpos[self._qadr].copy()
        self._vref = np.zeros(self.n)
        # reference samples: positions at the start of each physics step (the
        # stiffness acts on the state the step integrates from), velocities at its
        # end (implicitfast integrates the damping Kd (q̇_ref − q̇) at the new
        # velocity, so the matching reference is the one at the step's end)
        s = np.arange(self.substeps) / self.substeps
        T = self.ts
        self._hp = np.stack([2 * s**3 - 3 * s**2 + 1, (s**3 - 2 * s**2 + s) * T, -2 * s**3 + 3 * s**2,
                             (s**3 - s**2) * T], axis=1)
        s = s + 1.0 / self.substeps
        self._hv = np.stack([(6 * s**2 - 6 * s) / T, 3 * s**2 - 4 * s + 1, (-6 * s**2 + 6 * s) / T,
                             3 * s**2 - 2 * s], axis=1)
        self._Q = np.zeros((4, self.n))
        self._qr = np.zeros((self.substeps, self.n))
        self._vr_raw = np.zeros((self.substeps, self.n))
        self._fl = scene.servo.per_joint("frictionloss")
        self._damp = scene.servo.per_joint("damping")
        d.ctrl[self._servo] = self._qref
        d.ctrl[self._ff] = 0.0
        # ---- measurement
        self._tau_sum = np.zeros(self.n)
        self._tau_meas = np.zeros(self.n)
        self._tmp = np.zeros(self.n)
        self._ebuf = np.zeros(self.n)
        # per physics step of a period: applied torques, joint velocities (row 0:
        # at the period's start), |τ| and which joints hit their torque limit
        self._ts = np.zeros((self.substeps, self.n))
        self._vs = np.zeros((self.substeps + 1, self.n))
        self._ts_abs = np.zeros((self.substeps, self.n))
        self._ts_sat = np.zeros((self.substeps, self.n), dtype=bool)
        self._nilim = -self._ilim
        # views of the plant's buffers (fixed for the life of the MjData)
        self._ctrl_servo = d.ctrl[self._servo]
        self._ctrl_ff = d.ctrl[self._ff]
        self._qfrc_constraint = d.qfrc_constraint
        self._rbuf = np.zeros(self.n)
        self._base = np.zeros((self.substeps, self.n))
        self._fric = np.zeros((self.substeps, self.n))
        self._tff = np.zeros(self.n)
        self._tff2 = np.zeros(self.n)
        self._sat_corr = np.zeros(self.n)
        self._kidt = self.ki * float(m.opt.timestep)
        self._dt = float(m.opt.timestep)
        self._aff = np.zeros(self.n)
        self._a_nv = np.zeros(m.nv)
        self._Ma_nv = np.zeros(m.nv)
        self.feedforward = bool(scene.servo.feedforward)
        self._unsat = np.zeros(self.n, dtype=bool)
        self._q_meas = np.zeros(self.n)
        self._v_meas = np.zeros(self.n)
        self._nbuf = np.zeros(self.n)
        self._sat = self.tau_max * (1.0 - 1e-9)
        self._have_tau = False
        # ---- estimation (on a private copy of the controller's task stack)
        if friction_model == "nominal":
            friction_model = FrictionModel(scene.servo.per_joint("damping"), scene.servo.per_joint("frictionloss"),
                                           v_eps=0.002)
        self.observer = MomentumObserver(robot, gain=observer_gain, friction=friction_model or None,
                                         armature=scene.servo.per_joint("armature"))
        # one private task stack for the observer's wrench (at the measured q) and
        # the true wrench (at the true q): it keeps J for the q it last saw, so
        # without position noise the two share one kinematics pass
        self._stack = TaskJacobianStack(controller)
        self._pose_data = robot.model.createData()  # named poses: the controller's view, its own workspace
        blocks = self._wrench_blocks(controller)
        self.estimator = WrenchEstimator(controller.m, self.n, blocks, damping=wrench_damping)
        # the true wrench goes through the undamped (Jᵀ)†: the same estimator when
        # the observer's is undamped too (one factorization per J for both)
        self._true_estimator = (self.estimator if wrench_damping == 0.0
                                else WrenchEstimator(controller.m, self.n, blocks))
        self._mu = np.zeros(controller.m)
        self._tau_ext = np.zeros(self.n)
        self._mu_true = np.full(controller.m, np.nan)
        self._mu_true_stale = True  # _mu_true is not yet computed for the current state
        self._q_true = np.zeros(self.n)
        # the truth's sums over a period's physics steps (all dofs): constraint
        # forces, the joints' own friction-loss and limit forces, test forces
        self._qc_sum = np.zeros(m.nv)
        self._internal_sum = np.zeros(m.nv)
        self._qx_sum = np.zeros(m.nv)
        self._internal = np.zeros(m.nv)
        self._tendon_friction = bool(m.ntendon) and bool(np.any(m.tendon_frictionloss > 0))
        # when exactly the arm joints have friction loss (in dof order), the friction
        # rows of an awake arm are the arm joints' in the order of the controller
        self._arm_friction_rows = (not self._tendon_friction and bool(np.all(np.diff(self._dadr) > 0))
                                   and set(np.flatnonzero(m.dof_frictionloss > 0)) == set(self._dadr.tolist()))
        self._fr_arm_sum = np.zeros(self.n)
        self._qa = np.zeros(self.n)
        self.wall_time = 0.0
        # ---- rendering
        self._renderer: mujoco.Renderer | None = None
        self._render_error: str | None = None
        self._recording: dict[str, Any] | None = None
        self.frames: list[np.ndarray] = []
        self._hooks: list[tuple[int, Callable[["MujocoCell"], None]]] = []
        self.info.update({
            "phase": scene.phase, "substeps": self.substeps, "physics_dt": dt, "rate_hz": 1.0 / self.ts,
            "look_and_move": None, "observer_gain": np.broadcast_to(observer_gain, (self.n,)).tolist(),
            "stiffness_N_m": scene.stiffness, "clearance_mm": scene.geometry.clearance,
            "noise": self.noise, "servo": scene.servo,
        })

    # ------------------------------------------------------------ construction
    @staticmethod
    def _wrench_blocks(controller: ReactiveForceController) -> list[WrenchBlock]:
        """µ per task: the relative task from the follower's joints, then
        every other task from the joints of the arm that carries its frame."""
        rob = controller.robot
        right = tuple(int(i) for i in rob.joint_indices(rob.groups["right"].joint_names))
        left = tuple(int(i) for i in rob.joint_indices(rob.groups["left"].joint_names))
        blocks, r = [], 0
        ordered: list[tuple[int, WrenchBlock]] = []
        for t in controller.tasks:
            rows = tuple(range(r, r + t.dim))
            r += t.dim
            if t.leader is not None:
                ordered.append((0, WrenchBlock(rows, right)))
            else:
                cols = right if t.follower.endswith("right") or t.follower.endswith("_r") else left
                ordered.append((1, WrenchBlock(rows, cols)))
        for _, b in sorted(ordered, key=lambda x: x[0]):
            blocks.append(b)
        return blocks

    def _body_part_ids(self) -> set[int]:
        m = self.model
        ids = set()
        for b in range(1, m.nbody):
            r = b
            while r != 0 and m.body(r).name not in ps.PARTS and m.body(r).name != "cap_fixture":
                r = int(m.body_parentid[r])
            if r != 0:
                ids.add(b)
        return ids

    def _set_initial_state(self) -> None:
        m, d, sc = self.model, self.data, self.scene
        mujoco.mj_resetData(m, d)
        d.qpos[self._qadr] = sc.q0
        for side, (a, b) in ps.FINGER_JOINTS.items():
            w = sc.finger0.get(side, sc.servo.finger_open)
            d.qpos[m.joint(a).qposadr[0]] = w
            d.qpos[m.joint(b).qposadr[0]] = w
        for p, (pos, quat) in sc.part_poses.items():
            adr = m.joint(f"{p}_free").qposadr[0]
            d.qpos[adr:adr + 3] = pos
            d.qpos[adr + 3:adr + 7] = quat
        mujoco.mj_forward(m, d)

    # ------------------------------------------------------------ grasping
    def _side(self, name: str) -> str:
        try:
            return _ALIASES[name.lower()]
        except (KeyError, AttributeError):
            raise ConfigError(f"unknown gripper '{name}'; use left/right or leader/follower") from None

    def _grasp(self, side: str, part: str) -> None:
        """Switch on the weld gripper-part at the current relative pose."""
        m, d = self.model, self.data
        eq = self._eq[(side, part)]
        b1, b2 = self._gbody[side], self._part_body[part]
        R1 = d.xmat[b1].reshape(3, 3)
        m.eq_data[eq, 0:3] = 0.0
        m.eq_data[eq, 3:6] = R1.T @ (d.xpos[b2] - d.xpos[b1])
        qi = np.zeros(4)
        mujoco.mju_negQuat(qi, d.xquat[b1])
        rq = np.zeros(4)
        mujoco.mju_mulQuat(rq, qi, d.xquat[b2])
        m.eq_data[eq, 6:10] = rq
        d.eq_active[eq] = 1
        for k, gid in enumerate(self._finger_geoms[side]):  # the weld models the grip: fingers stop colliding
            m.geom_contype[gid] = self._finger_contype[side][k] & ~1
        g = self.grippers[side]
        g.held, g.eq_id = part, eq

    def _release(self, side: str) -> None:
        g = self.grippers[side]
        if g.held is not None:
            self.data.eq_active[g.eq_id] = 0
        if g.held == "cap":
            # the cap is put down somewhere: the next cap pose needs a new look (until
            # then cap_lift and the like are planned from the look taken before the grasp)
            self._look_yaw = None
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
                    p = self._body_part.get(int(self.model.geom_bodyid[o]))
                    if p is not None:
                        hit[f].add(p)
        both = hit[f0] & hit[f1]
        return next(iter(sorted(both)), None)

    def set_gripper(self, name: str, closed: bool) -> None:
        """Close (grasp) or open (release) a gripper ('left'/'right', 'leader'/'follower')."""
        side = self._side(name)
        g = self.grippers[side]
        if closed:
            if g.closed and g.phase != "opening":
                return
            g.closed, g.phase = True, "closing"
        else:
            self._release(side)
            g.closed, g.phase = False, "opening"

    def gripper_busy(self, name: str) -> bool:
        return self.grippers[self._side(name)].phase != "idle"

    def holding(self, name: str) -> str | None:
        """The part a gripper holds (weld active), or None."""
        return self.grippers[self._side(name)].held

    def _update_gripper(self, g: _Gripper, dt: float) -> None:
        d = self.data
        sv = self.scene.servo
        qf = d.qpos[self._finger_q[g.side]]
        if g.phase == "closing":
            g.target = max(0.0, g.target - sv.finger_speed * dt)
            part = self._touching_part(g.side)
            if part is not None and (g.side, part) in self._eq:
                self._grasp(g.side, part)
                g.target = float(np.mean(qf))
                g.phase = "idle"
                self._on_grasp(g.side, part)
            elif g.target <= 0.0 and np.all(np.abs(d.qvel[self._finger_dof[g.side]]) < 1e-3):
                g.phase = "idle"
        elif g.phase == "opening":
            g.target = min(sv.finger_open, g.target + sv.finger_speed * dt)
            if g.target >= sv.finger_open and np.all(np.abs(qf - g.target) < 2e-4):
                g.phase = "idle"
        for a in self._finger_act[g.side]:
            d.ctrl[a] = g.target

    # ------------------------------------------------------------ the cycle
    def write(self, q_next: np.ndarray, v_next: np.ndarray) -> None:
        """Servo to (q_{k+1}, q̇_{k+1}) over one control period (``substeps`` physics steps)."""
        t0 = _time.perf_counter()
        m, d = self.model, self.data
        Q = self._Q
        # the period's reference: a cubic Hermite segment from the joint state the
        # servo measures now (its own encoders) to (q_{k+1}, q̇_{k+1}); when the
        # controller integrated (34) from the same state this is exactly its
        # double-integrator path, and a_ff its constant acceleration u
        d.qpos.take(self._qadr, out=Q[0])
        d.qvel.take(self._dadr, out=Q[1])
        Q[2] = q_next
        Q[3] = v_next
        if self.feedback == "command":
            if self._q_cmd is None:
                self._q_cmd, self._v_cmd = np.array(q_next, dtype=float), np.array(v_next, dtype=float)
            else:
                self._q_cmd[:] = q_next
                self._v_cmd[:] = v_next
        np.matmul(self._hp, Q, out=self._qr)
        np.matmul(self._hv, Q, out=self._vr_raw)
        a_ff = self._aff
        np.subtract(v_next, Q[1], out=a_ff)
        a_ff /= self.ts
        N = self.substeps
        dadr, kd = self._dadr, self.kd
        # motor command per step: Kd q̇_ref + [M(q) a_ff + C(q, q̇) q̇ + friction(q̇_ref)] + Ki∫e;
        # the model terms from the plant's own model (g(q) goes through
        # actuatorgravcomp), evaluated once per period (4 ms; they change little)
        base = self._base
        np.multiply(self._vr_raw, self.kd, out=base)  # Kd q̇_ref, (N, n)
        if self.feedforward:
            anv, mav = self._a_nv, self._Ma_nv
            anv[dadr] = a_ff
            mujoco.mj_mulM(m, d, mav, anv)
            tff = self._tff
            d.qfrc_bias.take(dadr, out=tff)
            t2 = self._tff2
            d.qfrc_gravcomp.take(dadr, out=t2)
            tff -= t2
            mav.take(dadr, out=t2)
            tff += t2
            base += tff
            fr = self._fric
            np.divide(self._vr_raw, 0.01, out=fr)
            np.tanh(fr, out=fr)
            fr *= self._fl
            base += fr
            np.multiply(self._vr_raw, self._damp, out=fr)
            base += fr
        grippers = [g for g in self.grippers.values() if g.phase != "idle"]
        dt = self._dt
        qvel, qfrc, qpos = d.qvel, d.qfrc_actuator, d.qpos
        ctrl_servo, ctrl_ff = self._ctrl_servo, self._ctrl_ff
        qadr, kidt, integ, ilim, nilim, e = self._qadr, self._kidt, self._integral, self._ilim, self._nilim, self._ebuf
        TS, VS, qr_all = self._ts, self._vs, self._qr
        VS[0] = Q[1]  # q̇ at the period's start
        track = self.track_truth
        if track:
            self._qc_sum[:] = 0.0
            self._internal_sum[:] = 0.0
            self._fr_arm_sum[:] = 0.0
            xf_any = bool(np.count_nonzero(d.xfrc_applied))
            if xf_any:
                self._qx_sum[:] = 0.0
        step = mujoco.mj_step
        for j in range(N):
            qr = qr_all[j]
            # integral action, clamped (anti-windup)
            qpos.take(qadr, out=e)
            np.subtract(qr, e, out=e)
            e *= kidt
            integ += e
            np.maximum(integ, nilim, out=integ)
            np.minimum(integ, ilim, out=integ)
            ctrl_servo[:] = qr
            np.add(base[j], integ, out=ctrl_ff)
            for g in grippers:
                self._update_gripper(g, dt)
            step(m, d)
            qfrc.take(dadr, out=TS[j])
            qvel.take(dadr, out=VS[j + 1])
            if track:
                self._accumulate_truth(xf_any)
        # the torque applied over the period: implicitfast integrates the servo's
        # damping at the new velocity, τ_n = f(q̇_n) − Kd (q̇_{n+1} − q̇_n); summed
        # over the period the correction telescopes to −Kd (q̇_end − q̇_start)
        tau_sum, tmp = self._tau_sum, self._tmp
        tau_sum[:] = TS[0]
        for j in range(1, N):
            tau_sum += TS[j]
        np.abs(TS, out=self._ts_abs)
        np.greater_equal(self._ts_abs, self._sat, out=self._ts_sat)
        if np.count_nonzero(self._ts_sat):  # a clamped joint: no implicit damping term on that step
            self._sat_corr[:] = 0.0
            for j in range(N):
                sat = self._ts_sat[j]
                if sat.any():
                    np.subtract(VS[j], VS[j + 1], out=tmp)
                    self._sat_corr -= np.where(sat, kd * tmp, 0.0)
            np.subtract(VS[N], VS[0], out=tmp)
            tmp *= kd
            tau_sum -= tmp
            tau_sum += self._sat_corr
        else:
            np.subtract(VS[N], VS[0], out=tmp)
            tmp *= kd
            tau_sum -= tmp
        np.divide(tau_sum, self.substeps, out=self._tau_meas)
        self._have_tau = True
        self._qref[:] = q_next
        self._vref[:] = v_next
        self.time += self.ts
        self.cycles += 1
        if track:
            self._finish_truth(xf_any)
        self.wall_time += _time.perf_counter() - t0
        if self._recording is not None and self.time + 1e-12 >= self._recording["next"]:
            self._recording["next"] += 1.0 / self._recording["fps"]
            try:
                self.frames.append(self.grab_frame(self._recording["camera"], self._recording["width"],
                                                   self._recording["height"]))
            except RenderingUnavailable:
                self._recording = None
        for every, fn in self._hooks:
            if self.cycles % every == 0:
                fn(self)

    def _accumulate_truth(self, xf_any: bool) -> None:
        """Sum, over the steps of a period, the constraint forces and the arm
        joints' own friction-loss and limit forces (MuJoCo orders the
        constraint rows: equality, friction, limit, contact), and the test
        forces applied to robot bodies (``xfrc_applied``)."""
        d = self.data
        self._qc_sum += self._qfrc_constraint
        nf, nl = d.nf, d.nl
        if nf:
            ne = d.ne
            if nf == self.n and self._arm_friction_rows:
                self._fr_arm_sum += d.efc_force[ne:ne + nf]
            else:
                ids = d.efc_id[ne:ne + nf]
                f = d.efc_force[ne:ne + nf]
                if self._tendon_friction:
                    sel = d.efc_type[ne:ne + nf] == _FRICTION_DOF
                    ids, f = ids[sel], f[sel]
                self._internal_sum[ids] += f  # one row per dof: no repeated index
        if nl:
            add_joint_limit_forces(self.model, d, self._internal_sum)
        if xf_any:
            m = self.model
            xf = d.xfrc_applied
            qx = self._qfrc_x
            for b in self._robot_bodies:
                if xf[b].any():
                    qx[:] = 0.0
                    mujoco.mj_applyFT(m, d, xf[b, :3], xf[b, 3:], d.xipos[b], int(b), qx)
                    self._qx_sum += qx

    def _finish_truth(self, xf_any: bool) -> None:
        """τ_ext on the arm joints, the mean over the period just run: all
        constraint forces minus the joints' own friction-loss and limit forces,
        plus the applied ones (``qfrc_applied`` is constant over the period)."""
        d = self.data
        internal = self._internal
        np.subtract(self._qc_sum, self._internal_sum, out=internal)
        if xf_any:
            internal += self._qx_sum
        internal.take(self._dadr, out=self._tau_ext)
        self._tau_ext -= self._fr_arm_sum
        self._tau_ext /= self.substeps
        d.qfrc_applied.take(self._dadr, out=self._qa)
        self._tau_ext += self._qa
        self._mu_true[:] = np.nan
        self._mu_true_stale = True

    def read(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Measured q, q̇ and the estimated wrench µ per controller axis."""
        t0 = _time.perf_counter()
        d = self.data
        nz = self.noise
        q, v = self._q_meas, self._v_meas
        d.qpos.take(self._qadr, out=q)
        d.qvel.take(self._dadr, out=v)
        if nz.q_noise_rad > 0:
            self.rng.standard_normal(out=self._nbuf)
            self._nbuf *= nz.q_noise_rad
            q += self._nbuf
        if nz.v_noise_rad_s > 0:
            self.rng.standard_normal(out=self._nbuf)
            self._nbuf *= nz.v_noise_rad_s
            v += self._nbuf
        if not self._have_tau:  # before the first period: the holding torque
            d.qfrc_actuator.take(self._dadr, out=self._tau_meas)
        tau = with_noise(self.rng, self._tau_meas, nz.torque_noise_Nm, self._nbuf)
        r = self.observer.update(q, v, tau, self.ts)  # the first call only initialises (r = 0)
        self.estimator.estimate(self._stack.evaluate(q), r, out=self._mu)
        self.wall_time += _time.perf_counter() - t0
        if self._q_cmd is not None:
            assert self._v_cmd is not None
            dq = self._rbuf
            np.subtract(self._q_cmd, q, out=dq)
            np.abs(dq, out=dq)
            if dq.max() > self.resync_rad:
                self._q_cmd[:] = q
                self._v_cmd[:] = v
                self.resyncs += 1
            return self._q_cmd, self._v_cmd, self._mu
        return q, v, self._mu

    @property
    def residual(self) -> np.ndarray:
        """The observer's last r ≈ τ_ext (N·m), controller joint order."""
        return self.observer.r

    @property
    def measured_torque(self) -> np.ndarray:
        """Mean actuator torque over the last period (noise-free), N·m."""
        return self._tau_meas

    # ------------------------------------------------------------ truth (evaluation only)
    def true_joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.data.qpos[self._qadr].copy(), self.data.qvel[self._dadr].copy()

    def true_external_torque(self) -> np.ndarray:
        """Mean τ_ext on the arm joints over the last period (welds and contacts), N·m."""
        return self._tau_ext

    def true_wrench(self) -> np.ndarray:
        """The true wrench per controller axis (same convention as ``read()``'s µ):
        the true τ_ext through the same (Jᵀ)† at the true q (exact when the
        forces act on the hands)."""
        if not self.track_truth:
            raise ConfigError("this cell was built with track_truth=False")
        if self._mu_true_stale:
            q = self._q_true
            self.data.qpos.take(self._qadr, out=q)
            self._true_estimator.estimate(self._stack.evaluate(q), self._tau_ext, out=self._mu_true)
            self._mu_true_stale = False
        return self._mu_true

    def true_contact_force(self, axis: str | int, direction: int = 1) -> float:
        """True contact force along a controller axis, positive when pressing
        (``docs/conventions.md``): F = −direction · µ_true[axis]."""
        i = self.controller.axis(axis) if isinstance(axis, str) else int(axis)
        return float(-direction * self.true_wrench()[i])

    def spring_force(self) -> float:
        """Force in the bayonet's spring (N, positive when the cap is pressed on the body)."""
        return self._spring_k * float(self.data.qpos[self._spring_q])

    def cap_angle_deg(self) -> float:
        """True bayonet angle (deg): where the body's pins sit in the cap's slots,
        0 at the slot entries, ``stop_angle_deg`` (30) at the slot ends (mod 180°)."""
        d = self.data
        R = d.xmat[self._part_body["cap"]].reshape(3, 3).T @ d.xmat[self._part_body["body"]].reshape(3, 3)
        a = math.atan2(R[1, 0], R[0, 0])
        return math.degrees((a + 0.5 * math.pi) % math.pi - 0.5 * math.pi)

    def part_pose(self, part: str) -> pin.SE3:
        """True world pose of a part (body frame of ``pipette_scene``)."""
        b = self._part_body[part]
        return pin.SE3(self.data.xmat[b].reshape(3, 3).copy(), self.data.xpos[b].copy())

    def real_time_factor(self) -> float:
        """Simulated seconds per wall second spent inside read()/write()."""
        return self.time / self.wall_time if self.wall_time > 0 else math.inf

    # ------------------------------------------------------------ named poses
    def _frame_pose(self, frame: str) -> pin.SE3:
        """Pose of a controller-model frame at the measured q (the controller's view)."""
        model, data = self._stack.model, self._pose_data
        q = self._q_meas if self.observer.initialized else self.data.qpos[self._qadr].copy()
        pin.framesForwardKinematics(model, data, q)
        return pin.SE3(data.oMf[model.getFrameId(frame)])

    def _leader_frame_pose(self) -> pin.SE3:
        return self._frame_pose(ps.LEADER_FRAME)

    def _follower_pose(self) -> pin.SE3:
        return self._frame_pose(ps.FOLLOWER_FRAME)

    @staticmethod
    def _as_axes(prefix: str, v: np.ndarray) -> dict[str, float]:
        return {f"{prefix}.{c}": float(x) for c, x in zip(COMPONENTS, v)}

    def _off(self, v: np.ndarray, pivot: float, psi: bool = False) -> np.ndarray:
        """Apply the ``--set`` offsets to a nominal rel pose: x/y in the leader
        frame; φ, θ as a rotation Rx(φ)Ry(θ) of the follower about the held
        part's working point (its tip, ``pivot`` m along the follower z), so
        that a tilt does not also shift the tip; ψ about the follower's z."""
        o = self.offsets
        phi = math.radians(o.get("phi_offset_deg", 0.0))
        theta = math.radians(o.get("theta_offset_deg", 0.0))
        T = ps.rel_pose_to_se3(v)
        if phi or theta:
            from forceskills.tasks.euler import euler_to_matrix

            to_tip = pin.SE3(np.eye(3), np.array([0.0, 0.0, pivot]))
            T = T * to_tip * pin.SE3(euler_to_matrix(phi, theta, 0.0), np.zeros(3)) * to_tip.inverse()
        out = ps.se3_to_rel_pose(T)
        out[0] += o.get("x_offset_mm", 0.0) * 1e-3
        out[1] += o.get("y_offset_mm", 0.0) * 1e-3
        if psi:
            out[5] += math.radians(o.get("psi_offset_deg", 0.0))
        return out

    def look_cap(self) -> float:
        """'Look': the cap's bayonet angle (yaw of its slot entry about world z, rad).

        From the ``fixture_top`` camera image when rendering works (the red
        marker on the cap's plate), else from the scene state. The method
        used and its error against the true yaw go to ``info``.
        """
        true = self._cap_world_yaw()
        method = "scene_state"
        est = true
        if self.look in ("auto", "camera"):
            try:
                est = self._cap_yaw_from_camera()
                method = "camera"
            except RenderingUnavailable as exc:
                if self.look == "camera":
                    raise
                self.info["look_fallback_reason"] = str(exc)
        err = math.degrees(math.atan2(math.sin(est - true), math.cos(est - true)))
        self.info["look_and_move"] = method
        self.info["look_error_deg"] = err
        self.info["cap_yaw_measured_deg"] = math.degrees(est)
        return est

    def _cap_world_yaw(self) -> float:
        R = self.data.xmat[self._part_body["cap"]].reshape(3, 3)
        return math.atan2(R[1, 0], R[0, 0])

    def _cap_yaw_from_camera(self) -> float:
        img = self.grab_frame("fixture_top", 480, 480)
        m, d = self.model, self.data
        cam = m.camera("fixture_top").id
        rgb = img.astype(np.int16)
        r_, g_, b_ = rgb[..., 0], rgb[..., 1], rgb[..., 2]
        # chromaticity, robust to shading and shadows: the marker is red with equal
        # green and blue; the cap's orange has green well above blue
        tot = r_ + g_ + b_ + 1
        red = (r_ > 40) & (r_ * 100 > 55 * tot) & (np.abs(g_ - b_) * 100 < 15 * r_)
        if red.sum() < 4:
            raise RenderingUnavailable("look and move: the cap marker is not visible in the fixture camera")
        ys, xs = np.nonzero(red)
        h, w = red.shape
        u, vv = xs.mean() + 0.5, ys.mean() + 0.5
        fovy = math.radians(float(m.cam_fovy[cam]))
        f = 0.5 * h / math.tan(0.5 * fovy)
        ray_cam = np.array([(u - 0.5 * w) / f, -(vv - 0.5 * h) / f, -1.0])  # camera looks along −z
        Rc = d.cam_xmat[cam].reshape(3, 3)
        ray = Rc @ ray_cam
        pc = d.cam_xpos[cam]
        # intersect with the plate's top plane (known from the fixture: calibrated, not measured)
        g = self.scene.geometry
        z_plane = self.scene.fixture_pos[2] + (g.plate_thickness + 0.4) * ps.MM
        t = (z_plane - pc[2]) / ray[2]
        p = pc + t * ray
        c = self.scene.fixture_pos
        return math.atan2(p[1] - c[1], p[0] - c[0])

    def named_pose(self, name: str) -> dict[str, float] | None:
        """Scene-derived poses in the ``rel`` task coordinates (follower TCP in
        the leader frame, SI units); ``None`` for an unknown name.

        ``appr_ins`` (with the x/y/φ/θ offsets), ``inserted``, ``ins_retreat``;
        ``cap_pregrasp``, ``cap_grasp``, ``cap_lift`` (the cap on its fixture,
        from the current leader pose and the look; ``cap_grasp_abs`` gives the
        grasp as the absolute follower TCP pose, axes ``follower_abs.*``);
        ``cap_approach``, ``cap_aligned`` (cap above the body, its slots aligned
        with the pins from the look, plus the offsets and ``psi_offset_deg``),
        ``cap_contact``.
        """
        g = self.scene.geometry
        lay = self.scene.layout or ps.CellLayout()
        if name in ("appr_ins", "inserted", "ins_retreat"):
            v = ps.nominal_rel(g, "inserted" if name == "inserted" else "appr_ins", lay)
            if name == "ins_retreat":
                v = ps.nominal_rel(g, "inserted", lay)
                v[2] -= 0.06
            return self._as_axes("rel", self._off(v, g.plunger_tcp * ps.MM) if name == "appr_ins" else v)
        if name in ("cap_pregrasp", "cap_grasp", "cap_lift", "cap_grasp_abs"):
            T = self._cap_grasp_world()
            if name in ("cap_pregrasp", "cap_lift"):
                T = pin.SE3(T.rotation, T.translation + np.array([0, 0, 0.05]))
            if name == "cap_grasp_abs":
                return self._as_axes("follower_abs", ps.se3_to_rel_pose(T))
            rel = self._leader_frame_pose().inverse() * T
            return self._as_axes("rel", ps.se3_to_rel_pose(rel))
        if name in ("cap_approach", "cap_aligned", "cap_contact"):
            psi = self._aligned_psi()
            v = ps.cap_rel_pose(g, name, psi)
            return self._as_axes("rel", self._off(v, g.cap_tip * ps.MM, psi=True) if name != "cap_contact" else v)
        return None

    def _cap_grasp_world(self) -> pin.SE3:
        """Follower TCP pose grasping the cap on the fixture, TCP x along the slot entry.

        The look is static: taken once (the first cap pose asked for, before
        the follower hovers over the fixture and hides the cap from the camera)
        and reused until the cap is grasped."""
        if self._look_yaw is None:
            self._look_yaw = self.look_cap()
        yaw = self._look_yaw
        g = self.scene.geometry
        c = self.scene.fixture_pos
        p_cap = c - np.array([0.0, 0.0, g.plate_bottom * ps.MM])
        # of the two equivalent entries (0, π) take the one nearer the follower's current yaw
        Rf = self._follower_pose().rotation
        cur = math.atan2(Rf[1, 0], Rf[0, 0])
        if abs(math.atan2(math.sin(yaw + math.pi - cur), math.cos(yaw + math.pi - cur))) < abs(
                math.atan2(math.sin(yaw - cur), math.cos(yaw - cur))):
            yaw += math.pi
        self._grasp_yaw_plan = yaw
        T_cap = pin.SE3(ps._rz(yaw), p_cap)
        return T_cap * ps.cap_to_tcp(g, 0.0)

    def _aligned_psi(self) -> float:
        """ψ of the rel task that aligns the cap's slot entries with the pins.

        ψ = −γ (mod π), γ the cap's yaw relative to the TCP: from the look
        (camera) and the TCP pose at the grasp when the cap was grasped in this
        run, from the scene state otherwise (the cap in the hand is not
        visible to the fixed cameras)."""
        if self._cap_in_tcp is None:
            self._cap_in_tcp = self._gamma_from_state()
            if self.info.get("look_and_move") is None:
                self.info["look_and_move"] = "scene_state"
                self.info["look_fallback_reason"] = "cap already in the hand: not visible to the fixed cameras"
        gam = self._cap_in_tcp
        psi = -gam
        psi = math.atan2(math.sin(psi), math.cos(psi))
        if psi > 0.5 * math.pi:
            psi -= math.pi
        elif psi < -0.5 * math.pi:
            psi += math.pi
        return psi

    def _gamma_from_state(self) -> float:
        """γ with Rz(γ)·diag(1,−1,−1) = R_capᵀ R_tcp (true poses)."""
        d = self.data
        Rc = d.xmat[self._part_body["cap"]].reshape(3, 3)
        sid = self.model.site(ps.FOLLOWER_FRAME).id
        Rt = d.site_xmat[sid].reshape(3, 3)
        Rz = Rc.T @ Rt @ ps.R_PART_TCP
        return math.atan2(Rz[1, 0], Rz[0, 0])

    def _on_grasp(self, side: str, part: str) -> None:
        """After a cap grasp planned by the look: γ from the look and the measured TCP pose."""
        if part != "cap" or side != "right":
            return
        yaw = self._grasp_yaw_plan
        if yaw is None or self.info.get("look_and_move") != "camera":
            self._cap_in_tcp = self._gamma_from_state()
            self.info["look_and_move"] = "scene_state"
            return
        Rt = self._follower_pose().rotation
        Rz = ps._rz(yaw).T @ Rt @ ps.R_PART_TCP
        self._cap_in_tcp = math.atan2(Rz[1, 0], Rz[0, 0])

    # ------------------------------------------------------------ rendering
    def rendering_available(self) -> bool:
        try:
            self._get_renderer(64, 64)
            return True
        except RenderingUnavailable:
            return False

    def _get_renderer(self, width: int, height: int) -> mujoco.Renderer:
        if self._render_error is not None:
            raise RenderingUnavailable(self._render_error)
        r = self._renderer
        gl = os.environ.get("MUJOCO_GL", "")
        if r is None and not gl and not os.environ.get("DISPLAY") and os.name == "posix":
            # MuJoCo would try GLFW, which needs a display (and may abort the process)
            self._render_error = ("offscreen rendering is not available: no DISPLAY and MUJOCO_GL is unset; "
                                  "set MUJOCO_GL=egl (or osmesa) before starting Python")
            self.info["rendering"] = self._render_error
            raise RenderingUnavailable(self._render_error)
        if r is None or r.width != width or r.height != height:
            try:
                if r is not None:
                    r.close()
                self._renderer = r = mujoco.Renderer(self.model, height, width)
            except Exception as exc:  # no GL context, no display, ...
                gl = os.environ.get("MUJOCO_GL", "<unset>")
                self._render_error = (f"offscreen rendering is not available (MUJOCO_GL={gl}): {exc}; "
                                      "try MUJOCO_GL=egl or MUJOCO_GL=osmesa")
                self.info["rendering"] = self._render_error
                raise RenderingUnavailable(self._render_error) from None
        return r

    def grab_frame(self, camera: str = "overview", width: int = 640, height: int = 480) -> np.ndarray:
        """One RGB frame (H × W × 3, uint8) from a scene camera."""
        r = self._get_renderer(width, height)
        r.update_scene(self.data, camera=camera)
        return r.render().copy()

    def render(self, path: str | os.PathLike[str], camera: str = "overview", width: int = 960,
               height: int = 720) -> None:
        """Write a PNG snapshot (raises RenderingUnavailable without a GL context)."""
        from PIL import Image

        Image.fromarray(self.grab_frame(camera, width, height)).save(str(path))

    def start_recording(self, fps: float = 25.0, camera: str = "overview", width: int = 640,
                        height: int = 480) -> None:
        """Grab a frame every 1/fps simulated seconds into ``self.frames`` (frame grabber for video)."""
        self._get_renderer(width, height)
        self.frames = []
        self._recording = {"fps": float(fps), "camera": camera, "width": width, "height": height,
                           "next": self.time}

    def stop_recording(self) -> list[np.ndarray]:
        self._recording = None
        return self.frames

    def add_hook(self, fn: Callable[["MujocoCell"], None], every: int = 1) -> None:
        """Call ``fn(cell)`` after every ``every``-th write() (logging, custom frame grabbing)."""
        self._hooks.append((max(1, int(every)), fn))

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


# ================================================================== factory
def _params(params: Mapping[str, Any] | None) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in (params or {}).items():
        if k in RUNNER_PARAMS:
            continue
        if k not in CELL_PARAMS:
            raise ConfigError(f"unknown cell parameter '{k}'; valid: {', '.join(CELL_PARAMS)}")
        out[k] = v
    return out


def make_controller(robot: RobotModel, rate_hz: float = 250.0) -> ReactiveForceController:
    """The cell's controller: ``rel`` (follower TCP relative to the pipette
    axis frame, x y z φ θ ψ, all 14 joints) and ``leader`` (the leader TCP's
    absolute pose, 6 components), every axis holding its position."""
    rel = PoseTask(robot, ps.FOLLOWER_FRAME, ps.LEADER_FRAME, COMPONENTS, name="rel")
    leader = PoseTask(robot, ps.LEADER_TCP, None, COMPONENTS, name="leader")
    return ReactiveForceController(robot, [rel, leader], ts=1.0 / rate_hz)


def make_pipette_cell(phase: str = "insertion", params: Mapping[str, Any] | None = None, seed: int | None = None,
                      rate_hz: float | None = None, controller_factory: Callable[[RobotModel, float],
                                                                                 ReactiveForceController] | None = None,
                      **kwargs: Any) -> MujocoCell:
    """The simulated YuMi pipette cell with its controller.

    ``phase``: ``"insertion"`` | ``"cap"`` | ``"full"`` (see
    :func:`~forceskills.sim.pipette_scene.build_pipette_scene`). ``params``:
    the ``--set`` keys of :data:`CELL_PARAMS` (offsets in mm/deg,
    ``clearance_mm``, ``stiffness_N_m``, ``torque_noise_Nm``, ``rate_hz``,
    ``seed``, ...); runner keys (:data:`RUNNER_PARAMS`) are ignored.
    """
    p = _params(params)
    seed = int(p.get("seed", 0 if seed is None else seed))
    rate = float(p.get("rate_hz", 250.0 if rate_hz is None else rate_hz))
    if not 1.0 <= rate <= 1000.0:
        raise ConfigError(f"rate_hz must be in [1, 1000], got {rate}")
    if abs(1000.0 / rate - round(1000.0 / rate)) > 1e-9:
        raise ConfigError(f"rate_hz must divide the 1 kHz physics rate (250, 500, 1000, ...), got {rate}")
    g = ps.PipetteGeometry(clearance=float(p.get("clearance_mm", 0.3)))
    robot = ps.pipette_robot_model(g)
    fs = float(p.get("friction_scale", 1.0))
    servo = ps.ServoParams()
    if fs != 1.0:
        if fs < 0:
            raise ConfigError("friction_scale must be >= 0")
        servo = dataclasses.replace(servo, damping=tuple(x * fs for x in servo.damping),
                           frictionloss=tuple(x * fs for x in servo.frictionloss))
    cap_yaw = p.get("cap_yaw_deg")
    scene = ps.build_pipette_scene(phase, clearance_mm=g.clearance, stiffness_N_m=float(p.get("stiffness_N_m", 1450.0)),
                                   cap_yaw_deg=None if cap_yaw is None else float(cap_yaw), seed=seed, servo=servo,
                                   robot=robot)
    controller = (controller_factory or make_controller)(robot, rate)
    noise = NoiseParams(torque_noise_Nm=float(p.get("torque_noise_Nm", 0.01)),
                        q_noise_rad=float(p.get("q_noise_rad", 0.0)),
                        v_noise_rad_s=float(p.get("v_noise_rad_s", 0.0)))
    offsets = {k: float(p[k]) for k in ("x_offset_mm", "y_offset_mm", "phi_offset_deg", "theta_offset_deg",
                                        "psi_offset_deg") if k in p}
    cell = MujocoCell(scene, controller, noise=noise, seed=seed, observer_gain=float(p.get("observer_gain", 60.0)),
                      offsets=offsets, look=str(p.get("look", "auto")),
                      feedback=str(p.get("feedback", "command")), **kwargs)
    cell.info["params"] = dict(p)
    return cell
