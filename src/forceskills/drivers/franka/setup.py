"""The composition for the scenario runner: a Franka peg-in-hole cell from parameters.

:func:`build_peg_cell` builds everything from one parameter dict:
``robot=franky-sim`` starts :class:`~forceskills.drivers.franka.frankysim.launcher.FrankySim`
with the scene and connects to it over loopback; ``robot=franka`` connects to
the arm at ``host``. Either way the result holds the driver
(:class:`~forceskills.drivers.franka.robot.FrankaRobot`), the hand
(:class:`~forceskills.drivers.franka.gripper.FrankaGripper`), the pose
source (:class:`PegPoses`), the controller and wrench source, and (franky-sim
only) the truth client; :meth:`FrankaPegSetup.cell` composes them into a
:class:`~forceskills.runtime.Cell`, :func:`run_program` runs a program on it
and ends it in the failure state when the robot reports a fault.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from forceskills.control.controller import ReactiveForceController
from forceskills.drivers.franka.gripper import FrankaGripper, GripperConfig
from forceskills.drivers.franka.model import Q_READY, TCP_OFFSET, fr3_peg_model
from forceskills.drivers.franka.robot import FrankaConfig, FrankaRobot, check_vector
from forceskills.errors import ConfigError
from forceskills.estimation.momentum_observer import MomentumObserver
from forceskills.estimation.sources import RobotEstimateWrench, SensorlessWrench
from forceskills.estimation.wrench import WrenchEstimator
from forceskills.runtime import Cell, CommandFeedback
from forceskills.sim.panda_peg import PegGeometry
from forceskills.tasks.pose import COMPONENTS, PoseTask
from forceskills.validation import check_number

MM = 1e-3

#: parameters of :func:`build_peg_cell` (the runner's ``--set`` keys)
FRANKA_PARAMS = ("robot", "host", "rate_hz", "latency_ticks", "wrench", "observer_gain", "x_offset_mm",
                 "y_offset_mm", "phi_offset_deg", "theta_offset_deg", "clearance_mm", "min_success_rate",
                 "realtime", "link_timeout_s", "start_offset_deg", "sim_kp", "sim_damping_ratio", "resync_rad",
                 "joint_impedance", "sim_servo", "sim_tau_j", "gripper")
#: the joint stiffness of libfranka's motion examples (``Robot::setJointImpedance``), N·m/rad
FRANKA_JOINT_IMPEDANCE = (3000.0, 3000.0, 3000.0, 2500.0, 2500.0, 2000.0, 2000.0)
#: where the simulated arm starts: the ready pose moved on joints 1, 2, 4 (deg), so that the
#: program's approach is a real task-space motion (about 50 mm and 3°)
START_OFFSET_DEG = (6.0, 4.0, 0.0, 4.0, 0.0, -3.0, 0.0)


#: the numeric keys of :func:`build_peg_cell`: (lowest, highest, whether the lowest is excluded);
#: the offsets and the clearance as the simulated cells' (``forceskills scenarios``), the rate
#: where the shipped program's admittance is stable (D < 2M/Ts: Ts < 6.7 ms)
NUMBER_RANGES: dict[str, tuple[float, float, bool]] = {
    "rate_hz": (250.0, 1000.0, False), "observer_gain": (0.0, 1000.0, True),
    "x_offset_mm": (-20.0, 20.0, False), "y_offset_mm": (-20.0, 20.0, False),
    "phi_offset_deg": (-20.0, 20.0, False), "theta_offset_deg": (-20.0, 20.0, False),
    "clearance_mm": (0.05, 2.0, False), "min_success_rate": (0.0, 1.0, False),
    "link_timeout_s": (0.0, 10.0, True), "sim_damping_ratio": (0.0, 10.0, True), "resync_rad": (0.0, 1.0, True),
}
#: the keys that take 7 numbers, one per joint (positive: > 0), and each one's largest magnitude
VECTOR_KEYS: dict[str, tuple[bool, float]] = {"start_offset_deg": (False, 30.0), "sim_kp": (True, 1e5),
                                              "joint_impedance": (True, 1e5)}
#: the keys that take one word, and their words
CHOICES = {"robot": ("franky-sim", "franka"), "wrench": ("sensorless", "robot_estimate"),
           "realtime": ("ignore", "enforce"), "sim_servo": ("impedance", "franky"), "sim_tau_j": ("link", "applied")}


def check_params(p: Mapping[str, Any]) -> None:
    """Every key of :func:`build_peg_cell` of its type and in its range, before anything starts
    (a ConfigError naming the key: one line, never a traceback after franky-sim or the arm's session
    is up, never a NaN or a truncated value that reaches the robot)."""
    unknown = set(p) - set(FRANKA_PARAMS)
    if unknown:
        raise ConfigError(f"robot={p.get('robot', 'franky-sim')}: unknown keys {sorted(unknown)}; "
                          f"valid: {', '.join(FRANKA_PARAMS)}")
    for key, words in CHOICES.items():
        if key in p and p[key] not in words:
            raise ConfigError(f"{key} must be one of {', '.join(words)}, got {p[key]!r}")
    for key, (lo, hi, lo_open) in NUMBER_RANGES.items():
        if key in p:
            check_number(key, p[key], lo=lo, lo_open=lo_open, hi=hi)
    if "latency_ticks" in p and p["latency_ticks"] is not None and (
            isinstance(p["latency_ticks"], bool) or not isinstance(p["latency_ticks"], int)):
        raise ConfigError(f"latency_ticks must be a whole number of ticks, got {p['latency_ticks']!r}")
    for key, (positive, biggest) in VECTOR_KEYS.items():
        if key in p and not (key == "joint_impedance" and not p[key]):
            check_vector(key, p[key], 7, positive=positive, biggest=biggest)
    if "gripper" in p and not isinstance(p["gripper"], bool):
        raise ConfigError(f"gripper must be true or false, got {p['gripper']!r}")
    if "host" in p and not (isinstance(p["host"], str) and p["host"]):
        raise ConfigError(f"host must be an address, got {p['host']!r}")
    if p.get("robot", "franky-sim") == "franky-sim" and p.get("host", "auto") != "auto" \
            and not str(p["host"]).startswith("127."):
        raise ConfigError(f"franky-sim listens on loopback only (127.x.x.x or auto), got host {p['host']!r}")


class PegPoses:
    """``appr_ins``: the peg's tip ``gap`` above the hole's rim, with the run's offsets (the Panda cell's)."""

    def __init__(self, g: PegGeometry, p: Mapping[str, Any]) -> None:
        self.pose = {"rel.x": float(p.get("x_offset_mm", 0.0)) * MM, "rel.y": float(p.get("y_offset_mm", 0.0)) * MM,
                     "rel.z": -g.gap * MM, "rel.phi": math.radians(float(p.get("phi_offset_deg", 0.0))),
                     "rel.theta": math.radians(float(p.get("theta_offset_deg", 0.0))), "rel.psi": 0.0}

    def named_pose(self, name: str) -> dict[str, float] | None:
        return dict(self.pose) if name == "appr_ins" else None


def link_model(robot: Any) -> Any:
    """The observer's model for link-side joint torques (τ_J of a Franka): the rigid links only,
    without the rotor inertia (``armature``), damping and friction the MJCF gives the joints."""
    import pinocchio as pin

    from forceskills.robots.model import RobotModel

    m = pin.Model(robot.model)
    m.armature[:] = 0.0
    m.damping[:] = 0.0
    m.friction[:] = 0.0
    return RobotModel(name=robot.name, model=m, v_max=robot.v_max, a_max=robot.a_max, mjcf_path=robot.mjcf_path)


def sim_servo_gains(robot_model: Any, kp: tuple[float, ...], damping_ratio: float,
                    q: np.ndarray = Q_READY) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """franky-sim's joint PD (τ = Kp (q_c − q) − Kv q̇ + c + g): Kv = 2ζ√(Kp I), I the diagonal of the
    mass matrix (armature included) at ``q``."""
    import pinocchio as pin

    data = robot_model.model.createData()
    inertia = np.diag(pin.crba(robot_model.model, data, np.asarray(q, dtype=float))).copy()
    kp_a = np.asarray(kp, dtype=float)
    kv = 2.0 * damping_ratio * np.sqrt(kp_a * inertia)
    return tuple(float(x) for x in kp_a), tuple(float(x) for x in kv)


def scene_params(robot_model: Any, T_hole: Any, g: PegGeometry, q_start: np.ndarray,
                 kp: tuple[float, ...], kv: tuple[float, ...]) -> dict[str, Any]:
    """The franky-sim server's parameters for this cell (JSON-ready)."""
    return {"hole_pos": [float(x) for x in T_hole.translation], "hole_R": [float(x) for x in T_hole.rotation.ravel()],
            "q_start": [float(x) for x in q_start], "kp": list(kp), "kv": list(kv), "clearance_mm": g.clearance,
            "tcp_offset": TCP_OFFSET, "hand_width": 2 * g.peg_radius * MM}


@dataclass
class FrankaPegSetup:
    """Everything of one Franka peg-in-hole run; :meth:`close` stops all of it."""

    robot: FrankaRobot
    gripper: FrankaGripper | None
    poses: PegPoses
    controller: ReactiveForceController
    wrench: Any
    feedback: CommandFeedback
    geometry: PegGeometry
    server: Any = None
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def truth(self) -> Any:
        return None if self.server is None else self.server.truth

    def cell(self) -> Cell:
        return Cell(self.robot, self.controller, self.wrench, self.feedback, self.gripper, self.poses)

    def close(self) -> None:
        for part in (self.robot, self.gripper):
            if part is not None:
                try:
                    part.close()
                except Exception:  # noqa: BLE001 - the rest must still stop
                    pass
        if self.server is not None:
            self.server.stop()

    def __enter__(self) -> "FrankaPegSetup":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def build_peg_cell(params: Mapping[str, Any] | None = None) -> FrankaPegSetup:
    """The Franka peg-in-hole cell from parameters (:data:`FRANKA_PARAMS`); raises ConfigError or LinkFailure."""
    p = dict(params or {})
    check_params(p)
    kind = str(p.get("robot", "franky-sim"))
    if kind == "franka" and "host" not in p:
        raise ConfigError("robot=franka needs host=ADDRESS (the arm's FCI address)")
    wrench_kind = str(p.get("wrench", "sensorless"))
    g = PegGeometry(clearance=float(p.get("clearance_mm", 0.3)))
    model, T_hole = fr3_peg_model(g)
    rate = float(p.get("rate_hz", 250.0))
    cfg = FrankaConfig(rate_hz=rate, latency_ticks=None if p.get("latency_ticks") is None else int(p["latency_ticks"]),
                       realtime=str(p.get("realtime", "ignore" if kind == "franky-sim" else "enforce")),
                       min_success_rate=float(p.get("min_success_rate", 0.9)),
                       # franky-sim on a shared machine stalls now and then (its Python 1 kHz loop)
                       link_timeout_s=float(p.get("link_timeout_s", 0.5 if kind == "franky-sim" else 0.1)),
                       joint_impedance=tuple(p["joint_impedance"]) if p.get("joint_impedance") else
                       (FRANKA_JOINT_IMPEDANCE if kind == "franka" else None))
    cfg.ticks_per_period()
    server = None
    host = str(p.get("host", "127.0.0.1"))
    if kind == "franky-sim":
        from forceskills.drivers.franka.frankysim.launcher import FrankySim

        off = np.radians(np.asarray(p.get("start_offset_deg", START_OFFSET_DEG), dtype=float))
        if off.shape != (7,):
            raise ConfigError("start_offset_deg needs 7 values")
        kp, kv = sim_servo_gains(model, tuple(p.get("sim_kp", FRANKA_JOINT_IMPEDANCE)),
                                 float(p.get("sim_damping_ratio", 1.0)))
        sp = scene_params(model, T_hole, g, Q_READY + off, kp, kv)
        sp["servo"] = str(p.get("sim_servo", "impedance"))
        sp["tau_j"] = str(p.get("sim_tau_j", "link"))
        if sp["servo"] not in ("impedance", "franky") or sp["tau_j"] not in ("link", "applied"):
            raise ConfigError("sim_servo must be 'impedance' or 'franky', sim_tau_j 'link' or 'applied'")
        server = FrankySim(sp, host=host).start()
        host = server.host
    robot = gripper = None
    try:
        robot = FrankaRobot(host, model.joint_names, cfg)
        if p.get("gripper", True):
            # a grasp succeeds at the peg's width ± 5 mm: closed on nothing (1.6 mm) it fails, not 0 ± 80 mm
            gripper = FrankaGripper(host, GripperConfig(grasp_width=2 * g.peg_radius * MM, epsilon=0.005))
    except BaseException:
        if robot is not None:
            robot.close()
        if server is not None:
            server.stop()
        raise
    rel = PoseTask(model, "peg_tip", "hole", COMPONENTS, name="rel")
    controller = ReactiveForceController(model, [rel], ts=robot.period)
    n = model.nq
    est = WrenchEstimator.single(controller.m, n)
    if wrench_kind == "sensorless":
        observer = MomentumObserver(link_model(model), gain=float(p.get("observer_gain", 60.0)))
        wrench: Any = SensorlessWrench(controller.stack, observer, est, controller.ts)
    else:
        wrench = RobotEstimateWrench(controller.stack, est)
    feedback = CommandFeedback("command", resync_rad=float(p.get("resync_rad", 0.05)))
    return FrankaPegSetup(robot=robot, gripper=gripper, poses=PegPoses(g, p), controller=controller, wrench=wrench,
                          feedback=feedback, geometry=g, server=server, params=p)


def run_program(program: Any, cell: Cell, max_time_s: float, on_cycle: Any = None,
                realtime: Any = None) -> tuple[Any, str]:
    """Run ``program`` with the skill executor. A robot fault (``Health.fault``) ends it in the
    program's failure state with the fault as the reason (the cell and the executor do this for every
    robot). ``realtime``: the loop's :class:`~forceskills.runtime.realtime.RealtimeOptions` (default:
    the collector held off, no core, no priority). Returns (ExecutionResult, fault or "")."""
    from forceskills.runtime.realtime import RealtimeOptions
    from forceskills.skills.executor import run

    # the loop's real-time discipline: the collector held off (docs/realtime.md)
    result = run(program, cell, max_time_s, on_cycle=on_cycle, realtime=realtime or RealtimeOptions())
    fault = ""
    if result.fault:
        m = cell.measurement
        fault = (m.health.fault if m is not None and m.health.fault else "") or result.fault
    return result, fault
