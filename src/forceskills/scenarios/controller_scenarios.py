"""Controller scenarios without a physics engine: the kinematic plant and virtual springs.

* ``force-bound``: the YuMi right TCP pushes along its z axis into a spring
  surface; the robust bound (16)-(32), (37) keeps the true force in
  [f_min, f_max] for any true stiffness in [k_min, k_max].
* ``joint-limits``: the right arm driven in P mode at full speed toward a
  pose that needs joints beyond their limits (5)-(7).
* ``admittance-1dof``: the peg-orientation loop of Appendix A on the real
  controller: the right wrist's last joint turns the TCP about its own z
  axis, so ψ of the TCP is that joint plus a constant (J = 1, J̇q̇ = 0), and a
  Kelvin-Voigt torque (A.1) acts on ψ.
* ``workspace-box``: the right TCP is sent past a wall at speed; a
  :class:`~forceskills.control.constraints.WorkspaceBox` (a constraint added
  to the controller, not written into it) stops it at the wall.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from forceskills.control.commands import Admittance, AxisCommand, ForceBound, Limits, Mode
from forceskills.control.constraints import WorkspaceBox
from forceskills.control.controller import ReactiveForceController
from forceskills.robots.ik import solve_task_ik
from forceskills.robots.loader import load_robot
from forceskills.scenarios.cells import SimulatedCell, make_kinematic_cell
from forceskills.scenarios.registry import Param, RunOptions, Scenario, ScenarioOutcome, register
from forceskills.sim.kinematic import SpringContact
from forceskills.tasks.pose import COMPONENTS, PoseTask

#: a comfortable right-arm configuration of the YuMi (found by IK, see _right_arm_start)
_Q_GUESS = np.array([0.5, -1.2, -1.0, 0.3, 0.0, 0.8, 0.0])
#: the TCP start pose of the right-arm scenarios: 0.40 m ahead, 0.20 m right, 0.15 m up, z axis down
START_POSE = np.array([0.40, -0.20, 0.15, math.pi, 0.0, 0.0])


def _right_arm_start() -> tuple[Any, PoseTask, np.ndarray]:
    robot = load_robot("yumi", joints="right")
    task = PoseTask(robot, "tcp_right", None, COMPONENTS, name="tcp")
    q0 = solve_task_ik(task, START_POSE, _Q_GUESS)
    return robot, task, q0


def _run_loop(sim: SimulatedCell, ctrl: ReactiveForceController, duration: float, record: Any,
              options: RunOptions | None = None, state: str = "") -> tuple[list[float], int]:
    times: list[float] = []
    steps = int(round(duration / ctrl.ts))
    failures = 0
    every = max(1, int(round(0.5 / ctrl.ts)))
    progress = options.progress if options is not None else None
    cell = sim.cell
    for k in range(steps):
        if progress is not None and k % every == 0:
            progress(cell.time, duration, state)
        q, v, mu = cell.read()
        t0 = time.perf_counter()
        res = ctrl.step(q, v, mu)
        times.append(time.perf_counter() - t0)
        if not res.ok:
            failures += 1
        record(sim, ctrl, res)
        cell.write(res.q_next, res.v_next)
    return times, failures


# ------------------------------------------------------------------ force-bound
def run_force_bound(p: dict[str, Any], options: RunOptions) -> ScenarioOutcome:
    robot, task, q0 = _right_arm_start()
    ctrl = ReactiveForceController(robot, [task], ts=p["ts"])
    z = ctrl.axis("tcp.z")
    sigma = p["force_noise_N"]
    # the controller's noise box: 3 standard deviations; the cell clips its
    # Gaussian noise there, so the noise is bounded as Remark 1 assumes
    box = 3.0 * sigma
    # the model-error box v_F (19) covers the prediction (4), exact to second
    # order only: its Ts^3 term moves the TCP by up to ~4e-8 m per cycle here,
    # 6e-5 N at k_max (docs/controller.md)
    bound = ForceBound(f_min=p["f_min_N"], f_max=p["f_max_N"], k_min=p["k_min"], k_max=p["k_max"],
                       direction=-1, gamma=p["gamma"], noise=box, model_error=(p["model_error_N"], 0.0))
    ctrl.set_command(z, AxisCommand(Mode.V, -p["speed_mm_s"] / 1000.0, force_bound=bound,
                                    limits=Limits(0.05, 0.5, 10.0)))
    gap = p["gap_mm"] / 1000.0
    surface = SpringContact(axis=z, x0=START_POSE[2] - gap, stiffness=p["stiffness_N_m"], direction=-1)
    sim = make_kinematic_cell(ctrl, q0, contacts=[surface], force_noise=sigma, noise_bound=box, seed=p["seed"])
    forces: list[float] = []
    meas: list[float] = []
    vel: list[float] = []
    tt: list[float] = []
    trace: list[dict[str, Any]] = [{"t": 0.0, "state": "approach", "reason": "start"}]
    state = {"reached": False, "lost": False, "fmin": math.inf, "fmax": -math.inf}

    def record(sim: SimulatedCell, ctrl: ReactiveForceController, res: Any) -> None:
        assert sim.springs is not None
        F = float(sim.springs.contact_forces[0])
        forces.append(F)
        tt.append(sim.time)
        meas.append(float(ctrl.contact_force[z]))
        vel.append(float(-ctrl.xdot[z]) * 1000.0)
        if not state["reached"] and F >= p["f_min_N"]:
            state["reached"] = True
            trace.append({"t": sim.time, "state": "bounded", "reason": f"force reached f_min ({F:.3f} N)"})
        if state["reached"]:
            state["fmin"] = min(state["fmin"], F)
            state["fmax"] = max(state["fmax"], F)
            if F <= 0.0 and not state["lost"]:
                state["lost"] = True
                trace.append({"t": sim.time, "state": "bounded", "reason": "contact lost"})

    times, failures = _run_loop(sim, ctrl, p["duration_s"], record, options, "bounded push")
    reached = bool(state["reached"])
    fmin = state["fmin"] if reached else 0.0
    fmax = state["fmax"] if reached else max(forces, default=0.0)
    tol = 1e-9
    ok = reached and not state["lost"] and fmin >= p["f_min_N"] - box - tol and fmax <= p["f_max_N"] + box + tol
    metrics = {
        "force_min_N": fmin, "force_max_N": fmax, "contact_lost": bool(state["lost"]),
        "reached_f_min": reached, "final_force_N": forces[-1] if forces else 0.0,
        "noise_box_N": box,
    }
    series = {"t": np.array(tt), "force_true_N": np.array(forces), "force_measured_N": np.array(meas),
              "speed_mm_s": np.array(vel)}
    lines = [("force_true_N", p["f_min_N"], "f_min"), ("force_true_N", p["f_max_N"], "f_max")]
    return ScenarioOutcome(ok, metrics, trace, times, failures, sim.time, series=series, lines=lines)


register(Scenario(
    "force-bound",
    "YuMi right TCP pushes along its z axis into a spring surface under a robust force bound (16)-(32), (37)",
    (
        Param("speed_mm_s", 5.0, "mm/s", "approach speed", float, 0.0, 50.0),
        Param("stiffness_N_m", 1450.0, "N/m", "true stiffness of the surface", float, 1.0, 1e6),
        Param("f_min_N", 0.2, "N", "lower force bound", float, 0.0, 100.0),
        Param("f_max_N", 0.5, "N", "upper force bound", float, 0.0, 100.0),
        Param("k_min", 1300.0, "N/m", "controller's stiffness interval, lower end", float, 1.0, 1e6),
        Param("k_max", 1600.0, "N/m", "controller's stiffness interval, upper end", float, 1.0, 1e6),
        Param("force_noise_N", 0.0, "N", "std of the force measurement noise (clipped at 3 std)", float, 0.0, 10.0),
        Param("gamma", 0.05, "m/s^2", "braking acceleration gamma_x of (32)", float, 1e-4, 10.0),
        Param("model_error_N", 2e-4, "N", "half-width of the model-error box v_F on F (19)", float, 0.0, 1.0),
        Param("gap_mm", 2.0, "mm", "initial distance to the surface", float, 0.0, 100.0),
        Param("duration_s", 2.0, "s", "simulated time", float, 0.01, 600.0),
        Param("ts", 0.004, "s", "control period", float, 1e-4, 0.02),
        Param("seed", 0, "", "noise seed", int, 0, 2**31),
    ),
    run_force_bound,
))


# ----------------------------------------------------------------- joint-limits
def run_joint_limits(p: dict[str, Any], options: RunOptions) -> ScenarioOutcome:
    robot, task, q0 = _right_arm_start()
    ctrl = ReactiveForceController(robot, [task], ts=p["ts"])
    # 0.2 m back, 0.2 m right, 0.4 m up and tilted by 69 deg about y: reaching it
    # needs axes 7 and 5 beyond their ranges (they end at their limits)
    lin = Limits(p["task_speed_m_s"], 20.0, 500.0)
    ang = Limits(10.0, 100.0, 2000.0)
    target = START_POSE + np.array([-0.2, -0.2, 0.4, 0.0, 1.2, 0.0])
    for i, c in enumerate(COMPONENTS):
        ctrl.set_command(f"tcp.{c}", AxisCommand(Mode.P, float(target[i]), limits=ang if i >= 3 else lin))
    sim = make_kinematic_cell(ctrl, q0)
    viol = np.zeros(1)
    vr = np.zeros(1)
    ar = np.zeros(1)

    def record(sim: SimulatedCell, ctrl: ReactiveForceController, res: Any) -> None:
        qn = res.q_next
        viol[0] = max(viol[0], float(np.max(np.maximum(qn - robot.q_max, robot.q_min - qn))))
        vr[0] = max(vr[0], float(np.max(np.abs(res.v_next) / robot.v_max)))
        ar[0] = max(ar[0], float(np.max(np.abs(res.u) / robot.a_max)))

    times, failures = _run_loop(sim, ctrl, p["duration_s"], record, options, "move")
    q_end = sim.plant.q
    at_limit = int(np.sum((q_end >= robot.q_max - 1e-3) | (q_end <= robot.q_min + 1e-3)))
    metrics = {
        "max_position_violation_rad": max(0.0, viol[0]),
        "max_velocity_ratio": vr[0],
        "max_acceleration_ratio": ar[0],
        "joints_at_limit": at_limit,
        "final_task_error_m": float(np.linalg.norm(ctrl.x[:3] - target[:3])),
    }
    tol = 1e-9
    ok = (metrics["max_position_violation_rad"] <= tol and vr[0] <= 1 + tol and ar[0] <= 1 + tol
          and failures == 0)
    return ScenarioOutcome(ok, metrics, [{"t": 0.0, "state": "move", "reason": "start"}], times, failures,
                           sim.time)


register(Scenario(
    "joint-limits",
    "YuMi right arm in P mode at full speed toward a pose beyond its joint limits (5)-(7)",
    (
        Param("task_speed_m_s", 1.5, "m/s", "task-space speed limit of the generator", float, 0.01, 10.0),
        Param("duration_s", 3.0, "s", "simulated time", float, 0.01, 600.0),
        Param("ts", 0.004, "s", "control period", float, 1e-4, 0.02),
    ),
    run_joint_limits,
    series=False,
))


# -------------------------------------------------------------- admittance-1dof
def run_admittance_1dof(p: dict[str, Any], options: RunOptions) -> ScenarioOutcome:
    robot = load_robot("yumi", joints="right")
    q_full = solve_task_ik(PoseTask(robot, "tcp_right", None, COMPONENTS), START_POSE, _Q_GUESS)
    one = _one_dof_at(q_full)
    task = PoseTask(one, "tcp_right", None, ("psi",), name="peg")
    ctrl = ReactiveForceController(one, [task], ts=p["ts"], stage2="none")
    psi = ctrl.axis("peg.psi")
    ctrl.set_command(psi, AxisCommand(Mode.V, 0.0, admittance=Admittance(p["mass"], p["damping"])))
    q0 = np.array([q_full[6]])
    ctrl.evaluate_tasks(q0, np.zeros(1))
    hole = float(ctrl.x[0]) - math.radians(p["offset_deg"])
    env = SpringContact(axis=psi, x0=hole, stiffness=p["stiffness_N_m"], damping=p["env_damping"],
                        two_sided=True)
    sim = make_kinematic_cell(ctrl, q0, contacts=[env])
    err: list[float] = []
    tt: list[float] = []

    def record(sim: SimulatedCell, ctrl: ReactiveForceController, res: Any) -> None:
        err.append(float(ctrl.x[0] - hole))
        tt.append(sim.time)

    times, failures = _run_loop(sim, ctrl, p["duration_s"], record, options, "compliant")
    e = np.abs(np.array(err))
    n = len(e)
    initial = float(e[: max(1, n // 10)].max())
    final = float(e[-max(1, n // 10):].max())
    # stable: bounded (never grows past twice the initial misalignment) and decaying
    peak = float(e.max()) if n else 0.0
    stable = bool(np.all(np.isfinite(e)) and peak <= 2.0 * initial and final < 0.05 * initial)
    metrics = {"stable": stable, "final_amplitude": final, "initial_amplitude": initial, "peak_amplitude": peak,
               "final_amplitude_ratio": final / initial if initial > 0 else 0.0}
    return ScenarioOutcome(stable, metrics, [{"t": 0.0, "state": "compliant", "reason": "start"}], times,
                           failures, sim.time,
                           series={"t": np.array(tt), "misalignment_rad": np.array(err)})


def _one_dof_at(q_arm: np.ndarray) -> Any:
    """The right wrist's last joint alone, the other right-arm joints locked at ``q_arm``."""
    import pinocchio as pin

    from forceskills.robots.loader import SHIPPED
    from forceskills.robots.model import RobotModel

    spec = SHIPPED["yumi"]
    full = pin.buildModelFromMJCF(str(spec.path()))
    q_ref = np.zeros(full.nq)
    for name, val in zip(spec.groups["right"].joint_names, q_arm):
        jid = full.getJointId(name)
        q_ref[full.joints[jid].idx_q] = val
    keep = "yumi_joint_6_r"
    lock = [j for j in range(1, full.njoints) if full.names[j] != keep]
    red = pin.buildReducedModel(full, lock, q_ref)
    return RobotModel(name="yumi-wrist", model=red, v_max=np.array([spec.v_max[keep]]),
                      a_max=np.array([spec.a_max[keep]]), mjcf_path=spec.path(),
                      limit_notes=spec.limit_notes)


register(Scenario(
    "admittance-1dof",
    "Appendix A's 1-DoF peg-orientation loop on the real controller: admittance (13)-(15) against a "
    "Kelvin-Voigt environment (A.1)",
    (
        Param("mass", 0.1, "kg m^2/rad", "admittance inertia M", float, 1e-9, 1e6),
        Param("damping", 15.0, "N m s/rad", "admittance damping D", float, 1e-9, 1e6),
        Param("stiffness_N_m", 1450.0, "N m/rad", "environment stiffness K_env", float, 0.0, 1e7),
        Param("env_damping", 0.0, "N m s/rad", "environment damping D_env", float, 0.0, 1e6),
        Param("offset_deg", 0.01, "deg", "initial misalignment theta - theta_hole (small: the Jury analysis is "
              "linear, large offsets saturate the joint acceleration)", float, -30.0, 30.0),
        Param("ts", 0.004, "s", "control period", float, 1e-4, 0.02),
        Param("duration_s", 4.0, "s", "simulated time", float, 0.01, 600.0),
    ),
    run_admittance_1dof,
))


# ---------------------------------------------------------------- workspace-box
def run_workspace_box(p: dict[str, Any], options: RunOptions) -> ScenarioOutcome:
    robot, task, q0 = _right_arm_start()
    wall = START_POSE[0] + p["wall_mm"] / 1000.0
    box = WorkspaceBox(["tcp.x"], lo=[wall - 1.0], hi=[wall], brake=p["brake_m_s2"])
    ctrl = ReactiveForceController(robot, [task], ts=p["ts"], constraints=[box])
    target = wall + p["past_wall_mm"] / 1000.0
    ctrl.set_command("tcp.x", AxisCommand(Mode.P, target, limits=Limits(p["speed_m_s"], p["accel_m_s2"], 50.0)))
    x = ctrl.axis("tcp.x")
    sim = make_kinematic_cell(ctrl, q0)
    xs: list[float] = []
    vs: list[float] = []
    tt: list[float] = []
    trace: list[dict[str, Any]] = [{"t": 0.0, "state": "toward_wall", "reason": "start"}]
    reached = [False]

    def record(sim: SimulatedCell, ctrl: ReactiveForceController, res: Any) -> None:
        xs.append(float(ctrl.x[x]))
        vs.append(float(ctrl.xdot[x]))
        tt.append(sim.time)
        if not reached[0] and ctrl.x[x] >= wall - 1e-3 and abs(ctrl.xdot[x]) < 1e-3:
            reached[0] = True
            trace.append({"t": sim.time, "state": "at_wall", "reason": "at rest within 1 mm of the wall"})

    times, failures = _run_loop(sim, ctrl, p["duration_s"], record, options, "toward the wall")
    # the final state too (after the last write)
    ctrl.evaluate_tasks(sim.plant.q, sim.plant.v)
    xs.append(float(ctrl.x[x]))
    vs.append(float(ctrl.xdot[x]))
    tt.append(sim.time)
    xa = np.array(xs)
    violation = float(max(0.0, (xa - wall).max())) * 1000.0
    stopped = bool(abs(xs[-1] - wall) <= 1e-3 and abs(vs[-1]) < 1e-3)
    metrics = {"max_violation_mm": violation, "stopped_at_wall": stopped,
               "final_distance_to_wall_mm": (wall - xs[-1]) * 1000.0, "final_speed_m_s": abs(vs[-1]),
               "peak_speed_m_s": float(np.abs(vs).max()), "qp_failures": failures}
    ok = violation <= 1e-6 and stopped and failures == 0
    series = {"t": np.array(tt), "x_to_wall_mm": (xa - wall) * 1000.0, "vx_mm_s": np.array(vs) * 1000.0}
    return ScenarioOutcome(ok, metrics, trace, times, failures, sim.time, series=series,
                           lines=[("x_to_wall_mm", 0.0, "wall")])


register(Scenario(
    "workspace-box",
    "YuMi right TCP sent past a wall on a kinematic plant; a WorkspaceBox constraint stops it at the wall",
    (
        Param("speed_m_s", 0.2, "m/s", "speed limit of the move toward the wall", float, 0.001, 2.0),
        Param("accel_m_s2", 1.0, "m/s^2", "acceleration limit of the move", float, 0.01, 20.0),
        Param("wall_mm", 50.0, "mm", "distance from the start to the wall along x", float, 1.0, 200.0),
        Param("past_wall_mm", 100.0, "mm", "how far past the wall the target is", float, 0.0, 500.0),
        Param("brake_m_s2", 1.0, "m/s^2", "the box's braking acceleration", float, 0.01, 20.0),
        Param("duration_s", 2.0, "s", "simulated time", float, 0.01, 600.0),
        Param("ts", 0.004, "s", "control period", float, 1e-4, 0.02),
    ),
    run_workspace_box,
))


# ------------------------------------------------------------ priorities: spin-limit, unreachable
def _arm_for(p: dict[str, Any]) -> tuple[Any, PoseTask, np.ndarray, str]:
    """The arm of the priority scenarios: (robot, its TCP pose task, a start q, the TCP frame).
    ``robot``: yumi (the right arm, TCP 0.4 m ahead, z down), panda (Franka's ready pose) or a file
    (``ee`` names its end-effector frame; the start is the middle of every joint range)."""
    name = str(p.get("robot", "yumi"))
    if name == "yumi":
        robot, task, q0 = _right_arm_start()
        return robot, task, q0, "tcp_right"
    if name == "panda":
        robot = load_robot("panda")
        task = PoseTask(robot, "tcp", None, COMPONENTS, name="tcp")
        return robot, task, np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, math.pi / 4]), "tcp"
    ee = str(p.get("ee") or "")
    if not ee:
        from forceskills.errors import ConfigError

        raise ConfigError("robot=PATH needs --set ee=FRAME (the end-effector frame of the arm to control)")
    robot = load_robot(name, ee=ee)
    task = PoseTask(robot, ee, None, COMPONENTS, name="tcp")
    lo, hi = np.maximum(robot.q_min, -math.pi), np.minimum(robot.q_max, math.pi)
    return robot, task, 0.5 * (lo + hi) + 0.1, ee


def run_spin_limit(p: dict[str, Any], options: RunOptions) -> ScenarioOutcome:
    """Hold the TCP position and φ, θ; spin ψ until a wrist joint reaches its limit. With strict
    priorities the held axes keep holding and the spin stops; with one weighted cost (``priorities
    = false``) the solver trades the held axes for the spin (docs/controller.md, "Priorities")."""
    robot, task, q0, _ = _arm_for(p)
    ctrl = ReactiveForceController(robot, [task], ts=p["ts"], priorities=bool(p["priorities"]))
    psi = ctrl.axis("tcp.psi")
    ctrl.set_command(psi, AxisCommand(Mode.V, float(p["spin_rad_s"]), limits=Limits(4.0, 20.0, 400.0)))
    sim = make_kinematic_cell(ctrl, q0)
    ctrl.evaluate_tasks(q0, np.zeros(robot.nq))
    x0 = ctrl.x.copy()
    drift = np.zeros(2)
    viol = np.zeros(1)
    scaled = [0]
    turned = [0.0]
    last = [float(x0[5])]

    def record(sim: SimulatedCell, ctrl: ReactiveForceController, res: Any) -> None:
        drift[0] = max(drift[0], float(np.linalg.norm(ctrl.x[:3] - x0[:3])))
        d = ctrl.x[3:5] - x0[3:5]
        drift[1] = max(drift[1], float(np.abs(np.arctan2(np.sin(d), np.cos(d))).max()))
        qn = res.q_next
        viol[0] = max(viol[0], float(np.max(np.maximum(qn - robot.q_max, robot.q_min - qn))))
        scaled[0] += bool(res.scaled)
        dpsi = float(ctrl.x[5] - last[0])
        turned[0] += math.atan2(math.sin(dpsi), math.cos(dpsi))
        last[0] = float(ctrl.x[5])

    times, failures = _run_loop(sim, ctrl, p["duration_s"], record, options, "spin")
    q_end = sim.plant.q
    at_limit = int(np.sum((q_end >= robot.q_max - 1e-3) | (q_end <= robot.q_min + 1e-3)))
    metrics = {"held_position_drift_mm": drift[0] * 1000.0, "held_orientation_drift_deg": math.degrees(drift[1]),
               "joints_at_limit": at_limit, "max_position_violation_rad": max(0.0, viol[0]),
               "spin_turned_deg": math.degrees(turned[0]),
               "scaled_cycles": scaled[0], "priorities": bool(p["priorities"])}
    ok = (metrics["held_position_drift_mm"] < 1.0 and metrics["held_orientation_drift_deg"] < 0.5
          and at_limit >= 1 and metrics["max_position_violation_rad"] <= 1e-9)
    return ScenarioOutcome(ok, metrics, [{"t": 0.0, "state": "spin", "reason": "start"}], times, failures,
                           sim.time, scaled_cycles=scaled[0])


def run_unreachable(p: dict[str, Any], options: RunOptions) -> ScenarioOutcome:
    """A P target ``distance_m`` ahead of the TCP, out of the arm's reach; the orientation holds. With
    strict priorities the motion is slowed along its straight line when the joints cannot follow it,
    not bent along the workspace's boundary; the arm ends at rest."""
    robot, task, q0, _ = _arm_for(p)
    ctrl = ReactiveForceController(robot, [task], ts=p["ts"], priorities=bool(p["priorities"]))
    ctrl.evaluate_tasks(q0, np.zeros(robot.nq))
    x0 = ctrl.x.copy()
    d = np.array([float(p["dir_x"]), float(p["dir_y"]), float(p["dir_z"])])
    if not np.linalg.norm(d) > 0:
        from forceskills.errors import ConfigError

        raise ConfigError("dir_x, dir_y, dir_z must not all be zero")
    d /= np.linalg.norm(d)
    target = x0[:3] + float(p["distance_m"]) * d
    for i, c in enumerate(("x", "y", "z")):
        ctrl.set_command(f"tcp.{c}", AxisCommand(Mode.P, float(target[i])))
    sim = make_kinematic_cell(ctrl, q0)
    dev = np.zeros(1)
    prog = np.zeros(1)
    viol = np.zeros(1)
    scaled = [0]
    speeds: list[float] = []

    def record(sim: SimulatedCell, ctrl: ReactiveForceController, res: Any) -> None:
        r = ctrl.x[:3] - x0[:3]
        along = float(r @ d)
        dev[0] = max(dev[0], float(np.linalg.norm(r - along * d)))
        prog[0] = max(prog[0], along)
        qn = res.q_next
        viol[0] = max(viol[0], float(np.max(np.maximum(qn - robot.q_max, robot.q_min - qn))))
        speeds.append(float(np.linalg.norm(ctrl.xdot[:3])))
        scaled[0] += bool(res.scaled)

    times, failures = _run_loop(sim, ctrl, p["duration_s"], record, options, "reach")
    metrics = {"path_deviation_mm": dev[0] * 1000.0, "final_speed": speeds[-1] if speeds else 0.0,
               "final_joint_speed": float(np.abs(sim.plant.v).max()),
               "progress_m": prog[0], "max_position_violation_rad": max(0.0, viol[0]),
               "scaled_cycles": scaled[0], "qp_failures": failures, "priorities": bool(p["priorities"])}
    ok = metrics["path_deviation_mm"] < 1.0 and metrics["final_speed"] < 1e-3 and failures == 0
    return ScenarioOutcome(ok, metrics, [{"t": 0.0, "state": "reach", "reason": "start"}], times, failures,
                           sim.time, scaled_cycles=scaled[0])


_ARM = (
    Param("robot", "yumi", "", "yumi (right arm), panda, or an MJCF/URDF file (with ee)", str),
    Param("ee", "", "", "the end-effector frame when robot is a file", str),
    Param("priorities", True, "", "strict priority levels (false: the paper's one weighted stage-1 cost)", bool),
    Param("ts", 0.004, "s", "control period", float, 1e-4, 0.02),
)
register(Scenario(
    "spin-limit",
    "hold the TCP position and phi, theta; spin psi until a wrist joint saturates: the held axes keep holding",
    _ARM + (Param("spin_rad_s", 3.0, "rad/s", "the spin speed of psi", float, 0.01, 4.0),
            Param("duration_s", 4.0, "s", "simulated time", float, 0.01, 600.0)),
    run_spin_limit,
    series=False,
))
register(Scenario(
    "unreachable",
    "a P target out of reach: the motion is slowed along its straight line, not bent, and ends at rest",
    _ARM + (Param("distance_m", 0.8, "m", "how far the target is", float, 0.01, 10.0),
            Param("dir_x", 1.0, "", "direction of the target, x", float, -1.0, 1.0),
            Param("dir_y", 0.0, "", "direction of the target, y", float, -1.0, 1.0),
            Param("dir_z", 0.0, "", "direction of the target, z", float, -1.0, 1.0),
            Param("duration_s", 6.0, "s", "simulated time", float, 0.01, 600.0)),
    run_unreachable,
    series=False,
))
