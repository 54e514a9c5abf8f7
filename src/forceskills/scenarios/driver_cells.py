"""Real-robot drivers as robots of the scenario runner: the shipped programs through the robots' own protocols.

``--set robot=``

* ``franky-sim``: the Franka FR3 peg-in-hole (``peg-in-hole`` only) through
  libfranka against franky-sim, started here on a free loopback address and
  stopped at the end (``drivers/franka``, ``docs/franka.md``); ``franka``:
  the arm at ``host``. The report adds the driver's figures and, from
  franky-sim, the truth (``inserted``, ``insertion_depth_mm``, ``peak_force_N``).
* ``egm-fake``: the YuMi through EGM (``drivers/abb_egm``, ``docs/egm.md``)
  against the fake controller in a subprocess, whose plant is the MuJoCo
  pipette cell at EGM's period (4.032 ms: four physics steps of 1.008 ms),
  with its grippers and look-and-move over the side channel; ``egm``: a
  YuMi (or a fake started by hand) sending to this PC. The report adds the
  link's figures and, from the fake, the truth the metrics need.
* ``egm-direct``: the same MuJoCo cell at EGM's period in this process, seen
  exactly as through EGM (degrees, differenced velocities, float32 torques,
  the connect tick: ``drivers/abb_egm/view.py``), without the network: the
  reference the link runs are compared with.

A robot that cannot be reached is one line and exit 2 (:class:`DriverLinkError`);
a link lost mid-run ends the program in its failure state with reason
``communication`` (exit 1). Figures are from a shared machine: the report
carries the load average before and after the run beside them.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Callable

import numpy as np

from forceskills.errors import ConfigError, ForceSkillsError
from forceskills.hal import POSE_PENDING, LinkFailure, PosePending
from forceskills.runtime.realtime import CpuTaken, RealtimeOptions
from forceskills.scenarios.registry import Param, RunOptions, ScenarioOutcome

FRANKA_ROBOTS = ("franky-sim", "franka")
EGM_ROBOTS = ("egm-fake", "egm", "egm-direct")
#: robots run in this module (``egm-direct`` runs as a simulated cell, see :func:`make_egm_direct_cell`)
LINKED_ROBOTS = ("franky-sim", "franka", "egm-fake", "egm")
DRIVER_ROBOTS = FRANKA_ROBOTS + EGM_ROBOTS


#: after a link fault, the driver keeps answering with the hold for this long before it closes (s)
FAULT_HOLD_S = 0.5


class DriverLinkError(ForceSkillsError):
    """The robot (or its simulator) could not be reached or started: one line, exit 2."""


HOST = Param("host", "", "", "the robot's address (robot=franka: the FCI address; robot=egm: the controller, for "
             "the side channel; franky-sim and egm-fake: a loopback address, chosen when empty)", str)
LOOP_KEYS = (
    Param("loop_cpu", -1, "", "pin the program's control loop to this core (-1: not pinned; docs/realtime.md)", int,
          -1, 4095),
    Param("loop_priority", 0, "", "run the control loop at this SCHED_FIFO priority, 1-99 (0: the normal "
          "scheduler; needs the right; docs/realtime.md)", int, 0, 99),
)
FRANKA_KEYS = (
    Param("franka_realtime", "auto", "", "libfranka's real-time scheduling (auto: enforce on a real arm, ignore on "
          "franky-sim)", str, choices=("auto", "enforce", "ignore")),
    Param("franka_min_success_rate", 0.9, "", "brake and fail below this control command success rate", float,
          0.0, 1.0),
    Param("franka_link_timeout_s", 0.0, "s", "no robot state for this long: communication (0: 0.1 s on a real "
          "arm, 0.5 s on franky-sim)", float, 0.0, 10.0),
    Param("franka_latency_ticks", 0, "", "ms a reference may take after its period starts (0: the driver's "
          "default)", int, 0, 20),
    Param("franka_sim_servo", "impedance", "", "franky-sim's joint servo: Franka's joint impedance law, or "
          "franky-sim's own", str, choices=("impedance", "franky")),
    Param("franka_sim_tau_j", "link", "", "franky-sim's tau_J: link side (a Franka's sensors), or the applied "
          "torque", str, choices=("link", "applied")),
)
EGM_KEYS = (
    Param("egm_mode", "law", "", "egm-fake: the robot-side law (speed = k (ref - q) + speed_ref, lag, low-pass) "
          "or none", str, choices=("law", "transparent")),
    Param("egm_clock", "realtime", "", "egm-fake: tick on the wall clock, or after each reply (repeatable runs)",
          str, choices=("realtime", "lockstep")),
    Param("egm_loss", 0.0, "", "egm-fake: drop probability of each datagram, in each direction", float, 0.0, 0.5),
    Param("egm_outage_ticks", 0, "ticks", "egm-fake: this many consecutive replies do not reach the robot, from "
          "egm_outage_start_s on (the PC sees it in the reference the robot reports tracking)", int, 0, 100000),
    Param("egm_link_down_ticks", 0, "ticks", "egm-fake: the link is down both ways for this many ticks, from "
          "egm_outage_start_s on", int, 0, 100000),
    Param("egm_outage_start_s", 1.0, "s", "egm-fake: when the outage starts (robot time after the program's "
          "start)", float, 0.0, 3600.0),
    Param("egm_lag_ticks", 3, "ticks", "egm-fake: the robot-side law's lag", int, 0, 50),
    Param("egm_look_delay_ticks", 0, "ticks", "egm-fake: each look (a named pose on the side channel) is answered "
          "this many ticks after it was asked: a camera still looking", int, 0, 100000),
    Param("egm_gain", 25.0, "1/s", "egm-fake: the robot-side law's position gain k", float, 1.0, 200.0),
    Param("egm_torque", True, "", "stream the joint torques (the momentum observer's input); without, the cell "
          "has no wrench and force-guarded programs are refused", bool),
    Param("egm_ports", "6511,6512", "", "robot=egm: the PC's UDP ports of the left and right arm", str),
    Param("egm_torque_port", 6515, "", "robot=egm: the PC's UDP port of the torque stream", int, 1, 65535),
    Param("egm_side_port", 0, "", "robot=egm: the side channel's UDP port at host (grippers, poses; 0: none)",
          int, 0, 65535),
    Param("egm_timeout_ms", 50.0, "ms", "no datagram for this long: communication (realtime)", float, 5.0,
          10000.0),
    Param("egm_max_misses_per_100", 10, "", "more missed ticks than this in the last 100: communication", int,
          0, 100),
    Param("egm_connect_timeout_s", 10.0, "s", "no ready EGM session within this long: one line, exit 2", float,
          0.5, 600.0),
    Param("egm_echo", "auto", "", "check the reference the robot reports tracking (auto: on with the fake, whose "
          "echo is exact; off on a real controller until verified)", str, choices=("auto", "on", "off")),
)
DRIVER_KEYS = frozenset(p.key for p in (HOST, *LOOP_KEYS, *FRANKA_KEYS, *EGM_KEYS))
#: the keys of the fake controller (robot=egm-fake only)
_FAKE_KEYS = ("egm_mode", "egm_clock", "egm_loss", "egm_outage_ticks", "egm_link_down_ticks", "egm_outage_start_s",
              "egm_lag_ticks", "egm_gain", "egm_look_delay_ticks")
_DEFAULTS = {p.key: p.default for p in (HOST, *LOOP_KEYS, *FRANKA_KEYS, *EGM_KEYS)}


def driver_params(scenario: str) -> tuple[Param, ...]:
    """The ``--set`` keys of the drivers for a YuMi scenario (the Franka keys only for the peg-in-hole)."""
    return (HOST, *LOOP_KEYS) + (FRANKA_KEYS if scenario == "peg-in-hole" else ()) + EGM_KEYS


def _loop_options(p: dict[str, Any]) -> RealtimeOptions:
    """The program loop's real-time discipline: the collector held off always, a core and a FIFO priority
    when asked (what the OS refuses is reported, never raised: docs/realtime.md)."""
    cpu, prio = int(p.get("loop_cpu", -1)), int(p.get("loop_priority", 0))
    return RealtimeOptions(cpu=None if cpu < 0 else cpu, priority=prio or None)


def _applied(result: Any) -> str:
    """What the loop's real-time section applied, for the report ("gc freeze, cpu core 1, priority SCHED_FIFO 50")."""
    return ", ".join(f"{k} {v}" for k, v in result.realtime_applied.items())


def _set(p: dict[str, Any], keys: Any) -> list[str]:
    return [k for k in sorted(keys) if k in p and p[k] != _DEFAULTS.get(k, p[k])]


def sim_keys(p: dict[str, Any]) -> dict[str, Any]:
    """``p`` without the driver keys, refusing any of them set for a simulated robot."""
    robot = str(p.get("robot", "yumi"))
    allowed = {"egm-direct": {"egm_torque"}}.get(robot, set())
    bad = [k for k in _set(p, DRIVER_KEYS) if k not in allowed]
    if bad:
        raise ConfigError(f"{', '.join(bad)}: {'does' if len(bad) == 1 else 'do'} not apply to robot={robot}")
    return {k: v for k, v in p.items() if k not in DRIVER_KEYS}


# ================================================================== egm-direct: the reference run
def make_egm_direct_cell(name: str, p: dict[str, Any], cell_keys: dict[str, Any]) -> Any:
    """The YuMi pipette cell of scenario ``name`` at EGM's period, its plant seen through :class:`EgmView`
    (the connect tick done): what the driver would see of the same plant, without the network."""
    from forceskills.drivers.abb_egm.config import ROBOT_PERIOD
    from forceskills.drivers.abb_egm.view import EgmView
    from forceskills.runtime import Cell, NoWrench
    from forceskills.scenarios.assembly_scenarios import PHASES
    from forceskills.scenarios.cells import make_pipette_cell

    _refuse_rate(p)
    sim = make_pipette_cell(PHASES[name], cell_keys, seed=int(p.get("seed", 0)), period=ROBOT_PERIOD)
    view = EgmView(sim.plant)
    c = sim.cell
    wrench = c.wrench if bool(p.get("egm_torque", True)) else NoWrench(c.controller.m)
    sim.cell = Cell(view, c.controller, wrench, c.feedback, grippers=sim.grippers, poses=sim.world)
    view.connect_tick()
    sim.info["robot"] = "egm-direct"
    return sim


def _refuse_rate(p: dict[str, Any]) -> None:
    if float(p.get("rate_hz", 250.0)) != 250.0:
        raise ConfigError("rate_hz does not apply to an EGM robot: the controller runs at the robot's period "
                          "(4.032 ms)")


# ================================================================== the run through a driver
def _refuse_rendering(robot: str, options: RunOptions) -> None:
    if options.video or options.viewer or options.snapshots:
        raise ConfigError(f"--video, --viewer and snapshots need the simulation in this process; robot={robot} "
                          "runs it elsewhere (robot=egm-direct renders)")


def _program(name: str, p: dict[str, Any]) -> tuple[Path, Any]:
    from forceskills.scenarios.assembly_scenarios import _overrides, _program_path
    from forceskills.skills.language import load_program

    path = _program_path(name, p)
    return path, load_program(path, _overrides(name, p))


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


class _Recorder:
    """Per-cycle series of a run through a driver: the estimate and the controller's velocities, the robot
    tick of the sample (for the truth recorded on the other side), the joint positions."""

    def __init__(self, controller: Any, tick: Callable[[], int], keep_q: bool = True) -> None:
        self.c = controller
        self.ix = [controller.axis(f"rel.{k}") for k in ("x", "y", "z")]
        self.itz = controller.axis("rel.psi") if "rel.psi" in controller.axis_names else None
        self.tick = tick
        self.keep_q = keep_q
        self.rows: list[tuple[float, ...]] = []
        self.ticks: list[int] = []
        self.q: list[np.ndarray] = []
        self.states: list[str] = []

    def __call__(self, info: Any) -> None:
        mu, xd, ix, itz = info.mu, self.c.xdot, self.ix, self.itz
        tz = (mu[itz], xd[itz]) if itz is not None else (math.nan, math.nan)
        self.rows.append((info.t, mu[ix[0]], mu[ix[1]], mu[ix[2]], tz[0], xd[ix[0]], xd[ix[1]], xd[ix[2]], tz[1]))
        self.ticks.append(self.tick())
        if self.keep_q:
            self.q.append(np.array(info.q))
        self.states.append(info.state)

    def hook(self, options: RunOptions, max_time: float, ts: float) -> Callable[[Any], None]:
        """The executor's ``on_cycle``: record, and report progress a few times per second."""
        every = max(1, int(round(0.25 / ts)))

        def on_cycle(info: Any) -> None:
            self(info)
            if options.progress is not None and info.cycle % every == 0:
                options.progress(info.t, max_time, info.state)

        return on_cycle

    def series(self, truth: dict[str, Any] | None, joint_names: tuple[str, ...]) -> dict[str, np.ndarray]:
        """The runner's series (``assembly_scenarios._Recorder``'s names); the true columns from ``truth``
        (rows by tick), NaN where there is none."""
        a = np.array(self.rows) if self.rows else np.zeros((0, 9))
        n = a.shape[0]
        out = {"t": a[:, 0].copy()}
        for i, k in enumerate(("Fx_est_N", "Fy_est_N", "Fz_est_N", "Tz_est_Nm")):
            out[k] = a[:, 1 + i].copy()
        true_cols = ("Fx_true_N", "Fy_true_N", "Fz_true_N", "Tz_true_Nm", "F_bayonet_N")
        for k in true_cols:
            out[k] = np.full(n, np.nan)
        if truth is not None and n:
            cols = list(truth["columns"])
            rows = truth["rows"]
            by_tick = {int(r[cols.index("tick")]): j for j, r in enumerate(rows)}
            for i, tick in enumerate(self.ticks):
                j = by_tick.get(tick)
                if j is not None:
                    for c in true_cols:
                        out[c][i] = rows[j, cols.index(c)]
        for i, k in enumerate(("vx_mm_s", "vy_mm_s", "vz_mm_s")):
            out[k] = a[:, 5 + i] * 1000.0
        out["wz_rad_s"] = a[:, 8].copy()
        out["robot_tick"] = np.array(self.ticks, dtype=float)
        if self.keep_q and self.q:
            q = np.array(self.q)
            for j, jn in enumerate(joint_names):
                out[f"q_{jn}"] = q[:, j].copy()
        return out


class RemoteWorld:
    """The fake's scene at the end of the run, as the scenario metrics read a world (``part_pose``,
    ``cap_angle_deg``, ``scene.geometry``)."""

    def __init__(self, final: dict[str, Any], scene: Any) -> None:
        import pinocchio as pin

        self._poses = {k: pin.SE3(np.asarray(v, dtype=float)) for k, v in final.get("part_poses", {}).items()}
        angle = final.get("cap_angle_deg")
        self._angle = math.nan if angle is None else float(angle)
        self.scene = scene
        self.info = dict(final.get("world_info", {}))

    def part_pose(self, part: str) -> Any:
        return self._poses[part]

    def cap_angle_deg(self) -> float:
        return self._angle


def _yumi_metrics(name: str, path: Path, result: Any, s: dict[str, np.ndarray], states: list[str], world: Any,
                  scene: Any, ts: float) -> tuple[dict[str, Any], bool]:
    """The YuMi scenarios' metrics and success (as ``assembly_scenarios._run`` judges a simulated run)."""
    from forceskills.scenarios.assembly_scenarios import _cap_metrics, _insertion_depth_mm, _insertion_metrics

    trace = result.trace
    metrics: dict[str, Any] = {"program": str(path), "final_state": result.final_state}
    if name in ("peg-in-hole", "pipette"):
        metrics.update(_insertion_metrics(trace, s, states, result.success))
        where = _insertion_depth_mm(world) if world is not None else None
        if where is not None:
            depth, lateral = where
            metrics["insertion_depth_mm"] = depth
            metrics["insertion_lateral_mm"] = lateral
            bore = float(scene.geometry.bore_depth)
            metrics["inserted"] = bool(metrics["inserted"] and depth >= bore - 5.0 and lateral <= 1.0)
    if name in ("cap-rotation", "pipette"):
        metrics.update(_cap_metrics(trace, s, states, result.success, SimpleNamespace(world=world, ts=ts), 0.2, 0.5))
    if name == "pipette":
        metrics["assembled"] = bool(result.success and metrics.get("inserted") and metrics.get("fastened"))
    success = bool(result.success) and bool(metrics.get({"peg-in-hole": "inserted", "cap-rotation": "fastened",
                                                          "pipette": "assembled"}[name]))
    return metrics, success


def _needs_ports(program: Any) -> bool:
    """The program opens or closes a gripper, or asks the cell for a pose it has no fallback for."""
    from forceskills.skills import CloseGripper, OpenGripper

    for s in program.states:
        if s.skill is not None and any(isinstance(k, (OpenGripper, CloseGripper)) for k in s.skill.parts()):
            return True
    return any(pose.from_cell and not pose.values for pose in program.poses)


class _SidePorts:
    """The side channel as the cell's gripper and pose ports. A side channel that stops answering latches
    the driver's fault ``communication`` (a refused request: ``side_channel``) instead of raising in the
    loop: the driver then only holds, and the program ends in its failure state at the next read."""

    def __init__(self, client: Any, robot: Any) -> None:
        self.client, self.robot = client, robot

    def _lost(self, exc: Exception) -> None:
        from forceskills.drivers.abb_egm.side_channel import SideChannelError

        self.robot.report_fault("side_channel" if isinstance(exc, SideChannelError) else "communication",
                                f"side channel: {exc}")

    def set_gripper(self, name: str, closed: bool) -> None:
        try:
            self.client.set_gripper(name, closed)
        except LinkFailure as exc:
            self._lost(exc)

    def gripper_refusal(self, name: str) -> str | None:
        """Asked before motion: the robot's own answer (through the side channel); a side channel that
        does not answer raises LinkFailure (the run is refused, nothing has moved)."""
        return self.client.gripper_refusal(name)

    def gripper_busy(self, name: str) -> bool:
        try:
            return bool(self.client.gripper_busy(name))
        except LinkFailure as exc:
            self._lost(exc)
            return True

    def named_pose(self, name: str) -> dict[str, float] | None | PosePending:
        try:
            return self.client.named_pose(name)  # a pose, None, or POSE_PENDING (asked again next cycle)
        except LinkFailure as exc:
            self._lost(exc)
            return POSE_PENDING  # the fault ends the program at the next read; nothing moves meanwhile

    def cancel_looks(self) -> None:
        self.client.cancel_looks()


def _ports(text: str) -> tuple[int, int]:
    try:
        a, b = (int(x) for x in str(text).split(","))
    except ValueError:
        raise ConfigError(f"egm_ports: expected LEFT,RIGHT (two UDP ports), got '{text}'") from None
    if not (1 <= a <= 65535 and 1 <= b <= 65535):  # 0 would bind a port the robot's UdpUc devices cannot know
        raise ConfigError(f"egm_ports: the robot's UdpUc devices send to fixed ports in 1..65535, got '{text}'")
    return a, b


def _fake_args(name: str, p: dict[str, Any], cell_keys: dict[str, Any], robot: Any, period: float) -> list[str]:
    """The fake controller's command line for this run (ports the driver bound, plant, law, faults)."""
    import json

    from forceskills.scenarios.assembly_scenarios import PHASES

    lock = p["egm_clock"] == "lockstep"
    args = ["--host", "127.0.0.1", "--ports", *(str(x) for x in robot.ports), "--side-port", "0",
            "--plant", "pipette", "--phase", PHASES[name], "--seed", str(int(p.get("seed", 0))),
            "--period", repr(period), "--mode", p["egm_mode"], "--clock", p["egm_clock"],
            "--lag-ticks", str(int(p["egm_lag_ticks"])), "--gain", repr(float(p["egm_gain"])),
            "--loss", repr(float(p["egm_loss"])), "--lockstep-timeout", "10"]
    if robot.torque_port is not None:
        args += ["--torque-port", str(robot.torque_port)]
        if not lock:  # a real controller's torque task has a clock of its own: the driver estimates the offset
            args += ["--torque-clock-offset-us", "123456789"]
    for k, v in cell_keys.items():
        args += ["--cell", f"{k}={json.dumps(v)}"]
    start = 1 + int(round(float(p["egm_outage_start_s"]) / period))  # tick 0 is the connect tick
    if int(p["egm_outage_ticks"]):
        args += ["--burst-to-robot", f"{start}:{int(p['egm_outage_ticks'])}"]
    if int(p["egm_link_down_ticks"]):
        args += ["--outage", f"{start}:{int(p['egm_link_down_ticks'])}"]
    if int(p["egm_look_delay_ticks"]):
        args += ["--look-delay-ticks", str(int(p["egm_look_delay_ticks"]))]
    return args


def _run_egm(name: str, p: dict[str, Any], options: RunOptions, cell_keys: dict[str, Any]) -> ScenarioOutcome:
    from forceskills.drivers.abb_egm import EgmConfig, EgmYuMi, SideChannelClient
    from forceskills.drivers.abb_egm.config import ROBOT_PERIOD
    from forceskills.drivers.abb_egm.fake.controller import EPOCH_US
    from forceskills.drivers.abb_egm.fake.process import FakeProcess
    from forceskills.runtime import Cell, NoWrench
    from forceskills.scenarios.assembly_scenarios import MAX_TIME, PHASES, _plot_factory
    from forceskills.scenarios.cells import make_pipette_cell
    from forceskills.skills.executor import Executor, bind

    robot_kind = str(p["robot"])
    fake_run = robot_kind == "egm-fake"
    _refuse_rate(p)
    host = str(p.get("host") or "127.0.0.1")
    if fake_run and not host.startswith("127."):
        raise ConfigError(f"robot=egm-fake runs on loopback: host must be a 127.x.x.x address, got '{host}'")
    bad = _set(p, _FAKE_KEYS if not fake_run else ("egm_ports", "egm_torque_port", "egm_side_port"))
    if bad:
        raise ConfigError(f"{', '.join(bad)}: {'does' if len(bad) == 1 else 'do'} not apply to robot={robot_kind}")
    path, program = _program(name, p)
    lock = fake_run and p["egm_clock"] == "lockstep"
    torque = bool(p["egm_torque"])
    echo = p["egm_echo"] == "on" or (p["egm_echo"] == "auto" and fake_run)
    if fake_run:
        ports, torque_port = (0, 0), 0 if torque else None
    else:
        ports, torque_port = _ports(p["egm_ports"]), int(p["egm_torque_port"]) if torque else None
    link_kw: dict[str, Any] = {}
    if lock:
        # no wall clock in lockstep: the timeouts only bound a fake that died. The fake sends both arms'
        # datagrams back to back, each arm's torques before its EGM datagram: without loss a generous pair
        # wait never splits a pair (the run repeats exactly); with loss each lost datagram costs one pair
        # wait, and a lost torque datagram one torque wait
        link_kw = {"timeout_s": 2.0, "reply_deadline_s": 2.0, "torque_clock": "egm", "torque_wait_s": 0.005,
                   "pair_wait_s": 0.5 if float(p["egm_loss"]) == 0.0 else 0.02}
    else:
        link_kw = {"timeout_s": float(p["egm_timeout_ms"]) * 1e-3}
    cfg = EgmConfig(host="127.0.0.1" if host.startswith("127.") else "0.0.0.0", ports=ports,
                    torque_port=torque_port, connect_timeout_s=float(p["egm_connect_timeout_s"]),
                    max_misses_per_100=int(p["egm_max_misses_per_100"]),
                    echo_max_age=8 if echo else None, **link_kw)
    local = make_pipette_cell(PHASES[name], cell_keys, seed=int(p.get("seed", 0)), period=ROBOT_PERIOD)
    controller = local.controller
    side_port = None if fake_run else (int(p["egm_side_port"]) or None)
    if not fake_run and side_port is None and _needs_ports(program):
        local.close()
        raise ConfigError(f"program '{program.name}' opens grippers or asks the cell for poses: robot=egm needs "
                          "egm_side_port=PORT of a side-channel server at host (docs/egm.md)")
    load_before = _load()
    fake = side = None
    try:
        try:
            robot = EgmYuMi(cfg, controller.robot, connect=False)
        except LinkFailure as exc:
            raise DriverLinkError(str(exc)) from None
        try:
            if fake_run:
                fake = FakeProcess(_fake_args(name, p, cell_keys, robot, cfg.period), truth=True)
                try:
                    fake.start()
                except LinkFailure as exc:
                    raise DriverLinkError(str(exc)) from None
                side_port = fake.side_port
            if side_port is not None:
                side = SideChannelClient(host, side_port, timeout_s=0.2 if not lock else 2.0)
            ports_ = _SidePorts(side, robot) if side is not None else None
            wrench = local.cell.wrench if torque else NoWrench(controller.m)
            cell = Cell(robot, controller, wrench, local.cell.feedback, grippers=ports_, poses=ports_)
            period_us = cfg.period * 1e6

            def tick() -> int:
                t = robot.sample_time_us
                return -1 if t is None else int(round((t - EPOCH_US) / period_us))

            rec = _Recorder(controller, tick)
            max_time = float(p.get("max_time_s") or MAX_TIME[name])
            # the loop's real-time discipline: the collector held off, a core and a priority if asked
            realtime = _loop_options(p)
            try:  # the executor refuses a program this cell cannot run before anything moves
                executor = Executor(bind(program, controller), cell, rec.hook(options, max_time, cfg.period),
                                    realtime=realtime)
            except LinkFailure as exc:  # the side channel did not answer the grippers' check
                raise DriverLinkError(str(exc)) from None
            try:
                robot.connect()
            except LinkFailure as exc:
                raise DriverLinkError(str(exc)) from None
            t0, taken0 = time.perf_counter(), CpuTaken.now(realtime.cpu)
            result = executor.run(max_time)
            wall, taken = time.perf_counter() - t0, CpuTaken.now(realtime.cpu).since(taken0)
            link = robot.stats()  # the program's link figures (before the holds that follow)
            end_tick = None
            if fake_run and side is not None:
                try:  # the scene as the program left it (the fake ticks on until it is stopped)
                    end_tick = int(side.call("mark_end")["tick"])
                except (LinkFailure, KeyError, ValueError):
                    pass
            if result.fault and robot.health.fault:
                # the safe stop goes on after the program: every datagram answered with the hold, so that a
                # robot whose replies came back after an outage receives it
                robot.hold(FAULT_HOLD_S)
        finally:
            robot.close()
            if side is not None:
                side.close()
            if fake is not None:
                fake.stop()
        fake_stats = fake.stats() if fake is not None else None
        truth = fake.truth() if fake is not None else None
    finally:
        if fake is not None:
            fake.cleanup()
        local.close()
    load_after = _load()
    s = rec.series(truth, tuple(controller.robot.joint_names))
    world = RemoteWorld(truth["final"], local.scene) if truth is not None else None
    metrics, success = _yumi_metrics(name, path, result, s, rec.states, world, local.scene, cfg.period)
    metrics.update(_link_figures(link, fake_stats))
    if truth is not None and len(truth["rows"]):
        rows, cols = truth["rows"], list(truth["columns"])
        after = rows[rows[:, 0] >= end_tick] if end_tick is not None else rows[-1:]
        # the robot after the program (the hold, and after a fault the safe stop): its fastest joint at the end
        metrics["ticks_after_program"] = int(len(after))
        metrics["final_joint_speed_rad_s"] = float(rows[-1, cols.index("speed_max_rad_s")])
    metrics["real_time_factor"] = float(result.time / wall) if wall > 0 else math.inf
    metrics["loop_realtime"] = _applied(result)
    metrics.update(taken)  # what took the CPU from the loop over the program: the host's steal, preemption
    metrics["qp_failure_reasons"] = dict(result.failure_reasons)
    # the side channel never waits more than its poll_wait_s in a cycle: what came later, and what was re-sent
    metrics["pose_wait_cycles"] = int(result.pose_wait_cycles)
    if side is not None:
        metrics["side_channel_late"] = {"polls": side.polls_late, "commands": side.commands_late,
                                        "looks": side.looks_late, "resent": side.resent}
    extra: dict[str, Any] = {
        "_plot": _plot_factory(name, p), "link": link, "fake": fake_stats,
        "truth": None if truth is None else {"ticks": len(truth["rows"]), **truth["final"]},
        "look_and_move": None if truth is None else truth["final"].get("world_info", {}).get("look_and_move"),
        "load_average": {"before": load_before, "after": load_after},
        "robot": {"kind": robot_kind, "period_s": cfg.period, "ports": list(robot.ports),
                  "torque_port": robot.torque_port, "side_port": side_port, "echo_check": echo},
    }
    return _outcome(success, metrics, result, cell, s, extra)


def _outcome(success: bool, metrics: dict[str, Any], result: Any, cell: Any, series: dict[str, np.ndarray],
             extra: dict[str, Any]) -> ScenarioOutcome:
    """The runner's outcome of a run through a driver (the cell's safety report added to ``extra``)."""
    safety = dict(cell.safety_report())
    safety.update({"final_state": result.final_state, "held_cycles_executor": result.held_cycles})
    return ScenarioOutcome(success, metrics, result.trace, result.cycle_times_s, result.failures, result.time,
                           extra={"safety": safety, **extra}, series=series,
                           failure_reasons=dict(result.failure_reasons),
                           infeasible_groups=dict(result.infeasible_groups),
                           kernels_compiled_in_loop=result.kernels_compiled_in_loop)


def _link_figures(link: dict[str, Any], fake: dict[str, Any] | None) -> dict[str, Any]:
    """The link's figures, flat for the summary (per arm summed)."""
    arms = [link[a] for a in ("left", "right")]
    reply = link.get("reply_ms") or {}
    out: dict[str, Any] = {
        "fault": link.get("fault", ""),
        "reply_ms_median": reply.get("median", math.nan), "reply_ms_p99": reply.get("p99", math.nan),
        "reply_ms_max": reply.get("max", math.nan), "replies": reply.get("n", 0),
        "replies_late": sum(a["late"] for a in arms),
        # a gap in seqno is a datagram lost on the way or superseded in the socket's queue (a late read)
        "datagrams_lost": max(0, sum(a["gaps"] - a["superseded"] for a in arms)),
        "datagrams_superseded": sum(a["superseded"] for a in arms),
        "datagrams_stale": sum(a["stale"] for a in arms),
        "datagrams_bad": sum(sum(a["bad"].values()) for a in arms),
        # over the link's life (the set-up after the session opened included), and from the first command on
        "max_consecutive_misses": max(a["max_consecutive_misses"] for a in arms),
        "max_consecutive_misses_armed": max(a["max_consecutive_misses_armed"] for a in arms),
        "max_echo_age": max(a["max_echo_age"] for a in arms),
        "references_clamped": link.get("clamped", 0),
    }
    if fake is not None:
        fa = [fake[a] for a in ("left", "right")]
        out.update({"fake_ticks": fake.get("ticks", 0), "fake_late_ticks": fake.get("late_ticks", 0),
                    "fake_lockstep_timeouts": fake.get("lockstep_timeouts", 0),
                    "fake_replies_dropped": sum(a["replies_dropped"] for a in fa),
                    "fake_nonfinite_received": sum(a["nonfinite_received"] for a in fa),
                    "fake_replies_bad": sum(a["replies_bad"] for a in fa)})
    return out


# ------------------------------------------------------------------ Franka
#: runner keys -> build_peg_cell's keys
_FRANKA_MAP = {"franka_realtime": "realtime", "franka_min_success_rate": "min_success_rate",
               "franka_link_timeout_s": "link_timeout_s", "franka_latency_ticks": "latency_ticks",
               "franka_sim_servo": "sim_servo", "franka_sim_tau_j": "sim_tau_j"}
#: pipette-cell keys that have no meaning on the Franka cell
_NOT_FRANKA = ("psi_offset_deg", "stiffness_N_m", "torque_noise_Nm", "seed")


def _franka_params(p: dict[str, Any]) -> dict[str, Any]:
    from forceskills.scenarios.assembly_scenarios import _COMMON

    defaults = {q.key: q.default for q in _COMMON}
    bad = [k for k in _NOT_FRANKA if k in p and p[k] != defaults.get(k)]
    bad += [k for k in _set(p, (q.key for q in EGM_KEYS))]
    if bad:
        raise ConfigError(f"{', '.join(sorted(bad))}: {'does' if len(bad) == 1 else 'do'} not apply to "
                          f"robot={p['robot']}")
    if p.get("wrench", "sensorless") == "none":
        raise ConfigError("robot=franka|franky-sim: wrench must be sensorless (tau_J through the observer) or "
                          "robot_estimate (Franka's own estimate)")
    fp: dict[str, Any] = {"robot": p["robot"], "wrench": p.get("wrench", "sensorless")}
    host = str(p.get("host") or "")
    if p["robot"] == "franka":
        if not host:
            raise ConfigError("robot=franka needs host=ADDRESS (the arm's FCI address)")
        fp["host"] = host
    else:
        if host and not host.startswith("127."):
            raise ConfigError(f"robot=franky-sim runs on loopback: host must be a 127.x.x.x address, got '{host}'")
        fp["host"] = host or "auto"
    for k in ("rate_hz", "x_offset_mm", "y_offset_mm", "phi_offset_deg", "theta_offset_deg", "clearance_mm"):
        if k in p:
            fp[k] = p[k]
    for k, v in _FRANKA_MAP.items():
        val = p.get(k, _DEFAULTS[k])
        if k == "franka_realtime":
            if val != "auto":
                fp[v] = val
        elif k in ("franka_link_timeout_s", "franka_latency_ticks"):
            if val:
                fp[v] = val
        else:
            fp[v] = val
    return fp


def _run_franka(name: str, p: dict[str, Any], options: RunOptions) -> ScenarioOutcome:
    from forceskills.drivers.franka.setup import build_peg_cell, run_program
    from forceskills.scenarios.assembly_scenarios import MAX_TIME, _plot_factory

    if name != "peg-in-hole":
        raise ConfigError(f"robot={p['robot']} runs the peg-in-hole only")
    fp = _franka_params(p)
    path, program = _program(name, p)
    load_before = _load()
    try:
        setup = build_peg_cell(fp)
    except LinkFailure as exc:
        raise DriverLinkError(str(exc)) from None
    truth = None
    try:
        cell = setup.cell()
        controller = setup.controller
        rec = _Recorder(controller, lambda: -1, keep_q=True)
        max_time = float(p.get("max_time_s") or MAX_TIME[name])
        realtime = _loop_options(p)
        t0, taken0 = time.perf_counter(), CpuTaken.now(realtime.cpu)
        result, fault = run_program(program, cell, max_time, rec.hook(options, max_time, cell.ts),
                                    realtime=realtime)
        wall, taken = time.perf_counter() - t0, CpuTaken.now(realtime.cpu).since(taken0)
        if setup.truth is not None and setup.server is not None and setup.server.alive():
            try:
                truth = setup.truth.truth()
            except Exception:  # noqa: BLE001 - a dead server has no truth; the run's outcome stands
                truth = None
    finally:
        setup.robot.close()
        stats = setup.robot.stats().to_dict()
        setup.close()
    load_after = _load()
    metrics: dict[str, Any] = {"program": str(path), "final_state": result.final_state}
    if truth is not None:
        for k in ("inserted", "insertion_depth_mm", "depth_at_release_mm", "peak_force_N", "lateral_offset_mm"):
            metrics[k] = truth.get(k)
    tw, cw = stats.get("tick_work") or {}, stats.get("controller_work") or {}
    metrics.update({
        "fault": fault,
        "tick_work_median_ms": tw.get("median_ms"), "tick_work_p99_ms": tw.get("p99_ms"),
        "tick_work_p99_9_ms": tw.get("p99_9_ms"), "tick_work_max_ms": tw.get("max_ms"),
        "ticks": stats.get("ticks"), "ticks_missed": stats.get("missed_ticks"),
        "lowest_success_rate": stats.get("lowest_success_rate"),
        "controller_work_median_ms": cw.get("median_ms"), "controller_work_p99_ms": cw.get("p99_ms"),
        "controller_work_max_ms": cw.get("max_ms"),
        "late_periods": stats.get("late_periods"), "overdue": stats.get("overdue"),
        "limiter_ticks": stats.get("limiter_ticks"),
        "real_time_factor": float(result.time / wall) if wall > 0 else math.inf,
        "qp_failure_reasons": dict(result.failure_reasons),
        "loop_realtime": _applied(result),
        **taken,  # what took the CPU from the loop over the program: the host's steal, preemption
    })
    s = rec.series(None, tuple(controller.robot.joint_names))
    # franky-sim: the truth must agree that the peg is in; a real arm has only the program's word
    inserted = bool(truth.get("inserted")) if truth is not None else p["robot"] == "franka"
    success = bool(result.success) and inserted
    extra = {"_plot": _plot_factory(name, p), "driver": stats, "truth": truth,
             "load_average": {"before": load_before, "after": load_after},
             "robot": {"kind": p["robot"], "host": setup.robot.host, "period_s": cell.ts}}
    return _outcome(success, metrics, result, cell, s, extra)


def run_on_driver(name: str, p: dict[str, Any], options: RunOptions) -> ScenarioOutcome:
    """Run scenario ``name`` on the driver ``p["robot"]`` names (one of :data:`LINKED_ROBOTS`)."""
    robot = str(p["robot"])
    _refuse_rendering(robot, options)
    if robot in FRANKA_ROBOTS:
        return _run_franka(name, p, options)
    from forceskills.scenarios.assembly_scenarios import _COMMON

    runner = ("program", "speed_mm_s", "switch_force_N", "robot", "max_time_s")
    common = {q.key for q in _COMMON}
    cell_keys = {k: v for k, v in p.items() if k in common and k not in runner and k not in DRIVER_KEYS}
    return _run_egm(name, p, options, cell_keys)


__all__ = ["DRIVER_KEYS", "DRIVER_ROBOTS", "DriverLinkError", "EGM_ROBOTS", "FRANKA_ROBOTS", "LINKED_ROBOTS",
           "RemoteWorld", "driver_params", "make_egm_direct_cell", "run_on_driver", "sim_keys"]
