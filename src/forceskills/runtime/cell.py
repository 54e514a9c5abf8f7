"""The cell: one robot, its controller, a wrench source, the feedback policy and the ports, in one loop.

One control cycle, as data (``docs/architecture.md``)::

    executor -> cell.read() -> robot.read() -> Measurement (q, q̇, τ, t, health)
                               wrench source -> µ per task axis
                               feedback      -> the (q, q̇) the controller integrates from
             -> controller.step(q, q̇, µ) -> (q_{k+1}, q̇_{k+1})
             -> cell.write()  -> robot.write()

The robot's period is the controller's sampling time: the controller is
built for the robot's clock, not the other way round.

The cell is where the loop fails safe (``runtime/safety.py``,
``docs/safety.md``): every sample is checked as it enters, every command
before it leaves. A bad sample is never integrated from: :attr:`Cell.holding`
tells the executor to :meth:`Cell.hold` (brake from the last command sent)
instead of stepping the controller. An implausible wrench is unknown for the
cycle (:attr:`Cell.wrench_known`). A command outside the robot's limits (or
non-finite) is not sent: the braking fallback from the state it was
integrated from is. A link or robot fault, too many bad samples, or a wrench
unknown for too long set :attr:`Cell.fault`, and the executor ends the
program in its failure state.
"""

from __future__ import annotations

import math
import time as _time

import numpy as np

from forceskills.control.controller import ReactiveForceController
from forceskills.errors import ConfigError
from forceskills.hal import GripperPort, LinkFailure, Measurement, PosePending, PoseSource, RobotInterface
from forceskills.runtime.feedback import CommandFeedback
from forceskills.runtime.safety import (
    CommandCheck,
    FaultKind,
    MeasurementCheck,
    SafetyLimits,
    WrenchCheck,
    braking_from,
)
from forceskills.runtime.wrench_source import WrenchKind, WrenchSource


class Cell:
    """A robot interface composed with a controller (what the skill executor runs programs on).

    ``grippers`` and ``poses`` are optional ports: a program that commands a
    gripper or asks for a named pose the cell lacks fails when that state is
    entered (before anything of that state moves)."""

    def __init__(self, robot: RobotInterface, controller: ReactiveForceController, wrench: WrenchSource,
                 feedback: CommandFeedback | None = None, grippers: GripperPort | None = None,
                 poses: PoseSource | None = None, limits: SafetyLimits | None = None) -> None:
        if not math.isclose(float(robot.period), controller.ts, rel_tol=1e-9, abs_tol=1e-12):
            raise ConfigError(f"the controller's sampling time {controller.ts} s differs from the robot's period "
                              f"{robot.period} s: build the controller for the robot's clock")
        if tuple(robot.joint_names) != tuple(controller.robot.joint_names):
            raise ConfigError("the robot's joints differ from the controller model's: "
                              f"{list(robot.joint_names)} vs {list(controller.robot.joint_names)}")
        self.robot = robot
        self.controller = controller
        self.wrench = wrench
        self.feedback = feedback or CommandFeedback()
        self.grippers = grippers
        self.poses = poses
        self.ts = float(controller.ts)
        #: the cell's clock (s): advanced by one period per write
        self.time = 0.0
        self.cycles = 0
        #: the last sample read (the robot's own arrays)
        self.measurement: Measurement | None = None
        #: wall time spent inside read() and write() (s): the robot's, the wrench source's, the policy's
        self.wall_time = 0.0
        #: the wrench µ of the last read (the source's own array)
        self.mu: np.ndarray = np.full(controller.m, np.nan)
        # ---- fail safe (runtime/safety.py)
        rob = controller.robot
        self.configure_safety(limits or SafetyLimits())
        self._dv_max = np.asarray(rob.a_max, dtype=float) * self.ts
        #: the fault that ends the program (``FaultKind.NONE`` while there is none) and what it was
        self.fault = FaultKind.NONE
        self.fault_detail = ""
        #: this cycle's sample was bad: the executor holds (:meth:`hold`) instead of stepping
        self.holding = False
        #: this cycle's wrench is plausible (an unknown one must not move compliant or bounded axes)
        self.wrench_known = True
        n = rob.nq
        self._q_from, self._v_from = np.zeros(n), np.zeros(n)  # what the controller integrates from
        self._q_sent, self._v_sent = np.zeros(n), np.zeros(n)  # the last command sent
        self._q_out, self._v_out = np.zeros(n), np.zeros(n)
        self._have_state = False  # a valid state exists to hold from
        self._bad_run = 0
        self._unknown_run = 0
        self._settle = 0
        #: counters over the run (the report's)
        self.bad_samples = 0
        self.held_cycles = 0
        self.unknown_wrench_cycles = 0
        self.rejected_commands = 0
        self.nonfinite_commands = 0
        #: the first bad sample, implausible wrench and rejected command, for the report ('' when none)
        self.first_bad_sample = ""
        self.first_unknown_wrench = ""
        self.first_rejected_command = ""

    def configure_safety(self, limits: SafetyLimits) -> None:
        """Set the plausibility limits (before the run: the checks start afresh)."""
        c, rob = self.controller, self.controller.robot
        self.limits = limits
        self.measurement_check = MeasurementCheck(tuple(rob.joint_names), rob.q_min, rob.q_max, rob.v_max,
                                                  self.ts, limits, rob.tau_max)
        self.wrench_check = WrenchCheck(c.axis_names, np.array([c.axis_angular(i) for i in range(c.m)]), limits)
        self.command_check = CommandCheck(rob.q_min, rob.q_max, rob.v_max, rob.a_max, self.ts, limits)
        self._max_unknown = max(1, int(math.ceil(limits.max_unknown_wrench_s / self.ts - 1e-9)))

    @property
    def has_wrench(self) -> bool:
        return self.wrench.kind is not WrenchKind.NONE

    def read(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q̇) to integrate from and µ per controller axis, for this cycle.

        Check :attr:`fault` and :attr:`holding` first: when either is set the returned
        arrays are not this cycle's to use."""
        t0 = _time.perf_counter()
        try:
            meas = self.robot.read()
        except Exception as exc:  # noqa: BLE001 - a driver must not raise; if it does, the program ends
            self._driver_raised("read", exc)
            self.holding = True
            self.wall_time += _time.perf_counter() - t0
            return self._q_from, self._v_from, self.mu
        self.measurement = meas
        self.holding = False
        h = meas.health
        if (h.fault or not h.connected or not h.motors_on) and self.fault is FaultKind.NONE:
            if not h.connected or h.fault == "communication":
                self._set_fault(FaultKind.COMMUNICATION, h.detail or h.fault or "disconnected")
            else:  # the robot's own fault (a reflex by its name, and what it says) or its motors off
                name = h.fault or "motors off"
                self._set_fault(FaultKind.ROBOT, name if not h.detail or h.detail.startswith(name)
                                else f"{name}: {h.detail}")
        if not self.measurement_check.check(meas.q, meas.v, meas.tau, meas.time):
            self._bad_sample()
            self.wall_time += _time.perf_counter() - t0
            return self._q_from, self._v_from, self.mu
        if self._bad_run:  # a run of bad samples ended: the estimators restart from this one
            self._bad_run = 0
            self._restart_wrench()
        mu = self.wrench.update(meas)
        self.mu = mu
        self._judge_wrench(mu)
        q, v = self.feedback.state(meas.q, meas.v)
        self._q_from[:] = q
        self._v_from[:] = v
        if not self._have_state:
            self._q_sent[:] = q
            self._v_sent[:] = v
            self._have_state = True
        self.wall_time += _time.perf_counter() - t0
        return q, v, mu

    def write(self, q_next: np.ndarray, v_next: np.ndarray) -> None:
        """Send the joint references (q_{k+1}, q̇_{k+1}) and advance the cell's clock by one period.

        A command outside the robot's limits, or non-finite, is not sent: the braking
        fallback from the state it was integrated from is (finite by construction)."""
        t0 = _time.perf_counter()
        if not self.command_check.check(q_next, v_next, self._q_from, self._v_from):
            self.rejected_commands += 1
            if self.command_check.problem == "non-finite":
                self.nonfinite_commands += 1
            if not self.first_rejected_command:
                self.first_rejected_command = f"{self.command_check.problem} at t = {self.time:.3f} s"
            braking_from(self._q_from, self._v_from, self._dv_max, self.ts, self._q_out, self._v_out)
            q_next, v_next = self._q_out, self._v_out
        self._send(q_next, v_next)
        self.wall_time += _time.perf_counter() - t0

    def begin_run(self) -> None:
        """A program starts on this cell. After an earlier run the robot may have moved in between (by
        hand, another program): the next sample has no predecessor to be consistent with, the command
        integrates from it afresh and the wrench estimate restarts. Faults and counters stay."""
        if self.cycles == 0:
            return
        self.measurement_check.forget()
        self.feedback.reset()
        self._have_state = False
        self._bad_run = 0
        self._unknown_run = 0
        self._restart_wrench()

    def sync_velocity(self, rows: np.ndarray | None = None) -> None:
        """Integrate this cycle from the measured velocity (a Stop: no wind-up of the command); with
        ``rows`` (task Jacobian rows) only along those task directions
        (:meth:`CommandFeedback.sync_velocity`)."""
        if not self.feedback.integrates_command or self.measurement is None or self.holding:
            return
        v = self.feedback.sync_velocity(rows)
        if v is not None:
            self._v_from[:] = v

    def hold(self) -> bool:
        """This cycle's command when its sample was bad: brake from the last command sent, at most at
        the joints' acceleration limits. False (nothing sent) before any valid sample."""
        if not self._have_state:
            return False
        braking_from(self._q_sent, self._v_sent, self._dv_max, self.ts, self._q_out, self._v_out)
        self.held_cycles += 1
        self._send(self._q_out, self._v_out)
        return True

    def _send(self, q: np.ndarray, v: np.ndarray) -> None:
        self.feedback.commanded(q, v)
        try:
            self.robot.write(q, v)
        except Exception as exc:  # noqa: BLE001 - as in read(): the next read() ends the program
            self._driver_raised("write", exc)
        self._q_sent[:] = q
        self._v_sent[:] = v
        self.time += self.ts
        self.cycles += 1

    # ------------------------------------------------------------ the checks' bookkeeping
    def _driver_raised(self, call: str, exc: Exception) -> None:
        """A driver's read() or write() raised (``hal``: they must not): the link is not to be trusted,
        the program ends in its failure state with ``communication`` and the exception in one line."""
        msg = " ".join(str(exc).split())
        self._set_fault(FaultKind.COMMUNICATION, f"the driver's {call}() raised {type(exc).__name__}"
                                                 + (f": {msg}" if msg else ""))

    def _set_fault(self, kind: FaultKind, detail: str) -> None:
        if self.fault is FaultKind.NONE:
            self.fault, self.fault_detail = kind, detail

    def _bad_sample(self) -> None:
        self.holding = True
        self.bad_samples += 1
        self._bad_run += 1
        if not self.first_bad_sample:
            self.first_bad_sample = f"{self.measurement_check.problem} at t = {self.time:.3f} s"
        if self._bad_run >= self.limits.max_bad_samples:
            self._set_fault(FaultKind.MEASUREMENT, f"{self._bad_run} bad samples in a row; the last: "
                                                   f"{self.measurement_check.problem}")

    def _restart_wrench(self) -> None:
        """After a gap in the samples: restart the wrench source (an observer re-initialises) and
        judge the wrench unknown while it settles."""
        reset = getattr(self.wrench, "reset", None)
        if callable(reset):
            reset()
        self._settle = int(getattr(self.wrench, "settle_cycles", 0))
        self.wrench_check.forget()

    def _judge_wrench(self, mu: np.ndarray) -> None:
        if self.wrench.kind is WrenchKind.NONE:
            self.wrench_known = True  # nothing may read it: programs that would are refused
            return
        if self._settle > 0:
            self._settle -= 1
            known, why = False, "the estimate settling after a gap in the samples"
        else:
            known = self.wrench_check.check(mu)
            why = self.wrench_check.problem
        self.wrench_known = known
        if known:
            self._unknown_run = 0
            return
        self.unknown_wrench_cycles += 1
        self._unknown_run += 1
        if not self.first_unknown_wrench:
            self.first_unknown_wrench = f"{why} at t = {self.time:.3f} s"
        if self._unknown_run >= self._max_unknown:
            self._set_fault(FaultKind.WRENCH_UNKNOWN, f"unknown for {self._unknown_run * self.ts:.3f} s; the last: "
                                                      f"{why}")

    def safety_report(self) -> dict[str, object]:
        """What the checks saw over the run (for the scenario report)."""
        return {"fault_reason": self.fault.value, "fault_detail": self.fault_detail,
                "bad_samples": self.bad_samples, "held_cycles": self.held_cycles,
                "unknown_wrench_cycles": self.unknown_wrench_cycles, "rejected_commands": self.rejected_commands,
                "nonfinite_commands": self.nonfinite_commands, "first_bad_sample": self.first_bad_sample,
                "first_unknown_wrench": self.first_unknown_wrench,
                "first_rejected_command": self.first_rejected_command}

    # ------------------------------------------------------------ ports
    def set_gripper(self, name: str, closed: bool) -> None:
        """Start a gripper's motion. A port that fails (LinkFailure: the motion failed, its link was
        lost) latches the fault ``gripper``: the program ends in its failure state at the next read."""
        if self.grippers is None:
            raise ConfigError("this cell has no gripper")
        if self.fault is FaultKind.GRIPPER:
            return
        try:
            self.grippers.set_gripper(name, closed)
        except LinkFailure as exc:
            self._set_fault(FaultKind.GRIPPER, f"gripper '{name}': {exc}")

    def gripper_busy(self, name: str) -> bool:
        """True while the gripper moves; True too once it failed (fault ``gripper``), so that the state
        waiting for it never takes a failed motion for a finished one."""
        if self.grippers is None:
            return False
        if self.fault is FaultKind.GRIPPER:
            return True
        try:
            return self.grippers.gripper_busy(name)
        except LinkFailure as exc:
            self._set_fault(FaultKind.GRIPPER, f"gripper '{name}': {exc}")
            return True

    def gripper_refusal(self, name: str) -> str | None:
        """Why this cell cannot command gripper ``name`` (None: it can, or only the robot knows). The
        executor asks before motion, so a program naming a gripper the cell lacks is refused in a line
        instead of failing in its loop."""
        if self.grippers is None:
            return f"gripper '{name}': this cell has no gripper"
        ask = getattr(self.grippers, "gripper_refusal", None)
        return ask(name) if callable(ask) else None

    def named_pose(self, name: str) -> dict[str, float] | None | PosePending:
        return None if self.poses is None else self.poses.named_pose(name)

    def cancel_looks(self) -> None:
        """Forget the looks asked and not answered yet (the state that asked was left): a later ask
        of the same name is a new look. A no-op for poses that answer at once."""
        cancel = getattr(self.poses, "cancel_looks", None)
        if callable(cancel):
            cancel()

    def close(self) -> None:
        self.robot.close()
