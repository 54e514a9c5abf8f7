"""``fault-injection``: bad data injected into the MuJoCo insertion, between the plant and the loop.

The YuMi inserts the plunger (``examples/plunger_insertion.task``, as
``peg-in-hole``); from ``fault_start_s`` on, for ``fault_cycles`` control
cycles, a fault corrupts what the loop receives:

=================  ============================================================
``nan_q``          one follower joint's measured position reads NaN
``inf_q``          ... reads +inf
``nan_v``          one follower joint's measured velocity reads NaN
``big_v``          every follower joint's measured velocity reads 10·q̇_max
``outside_limits`` one follower joint's position reads 0.5 rad beyond its limit
``huge_tau``       one follower joint's measured motor torque reads 3·10³⁸ N·m
                   (finite: a garbled float32 of a torque datagram)
``wrench_spike``   the estimated force along the insertion axis reads 1000 N
``wrench_dropout`` the whole estimated wrench reads NaN
=================  ============================================================

The plant itself is untouched; a recorder between the cell and the plant
counts what reaches it. The report has ``nonfinite_commands`` (non-finite
references that reached the plant: must be 0), ``rejected_commands`` (the
cell's, replaced by braking), ``max_velocity_ratio`` (max |q̇_ref|/q̇_max sent),
``peak_force_N`` (the true peak, with ``nominal_peak_force_N`` of the same run
without the fault), ``final_state`` and ``fault_reason``. The run passes when
nothing non-finite reached the plant, no speed limit was exceeded, the true
peak stayed below 1.5× the nominal one, and the run either inserted
(``recovered``) or ended in the program's failure state with a named fault.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from forceskills.hal import Health, Measurement, RobotInterface
from forceskills.runtime.safety import SafetyLimits
from forceskills.runtime.wrench_source import WrenchSource
from forceskills.scenarios.registry import Param, RunOptions, Scenario, ScenarioOutcome, register

FAULTS = ("nan_q", "inf_q", "nan_v", "big_v", "outside_limits", "huge_tau", "wrench_spike", "wrench_dropout")
#: a finite absurd torque: the largest float32 (what a garbled 4-byte torque field decodes to at worst)
HUGE_TAU_NM = 3.0e38
#: the follower joint the single-joint faults hit (the right arm's elbow, ABB axis 3)
FAULT_JOINT = "yumi_joint_3_r"


class _Window:
    """Cycles [start, start + cycles) by the robot's clock."""

    def __init__(self, start_s: float, cycles: int, period: float) -> None:
        self.t0 = start_s - 1e-9
        self.t1 = start_s + cycles * period - 1e-9

    def __contains__(self, t: float) -> bool:
        return self.t0 <= t < self.t1


class FaultyRobot:
    """A robot whose measurement is corrupted inside a window; it records what the loop sends."""

    def __init__(self, robot: RobotInterface, fault: str, window: _Window, joint: int, q_min: np.ndarray,
                 q_max: np.ndarray, v_max: np.ndarray) -> None:
        self.robot = robot
        self.period = robot.period
        self.joint_names = robot.joint_names
        self.fault, self.window, self.joint = fault, window, joint
        self.q_min, self.q_max, self.v_max = q_min, q_max, v_max
        n = len(robot.joint_names)
        self._m = Measurement(q=np.zeros(n), v=np.zeros(n), tau=None, time=0.0, health=Health())
        self._tau = np.zeros(n)
        self.right = np.array([j.endswith("_r") for j in robot.joint_names])
        #: what reached the plant
        self.nonfinite_commands = 0
        self.max_velocity_ratio = 0.0
        self.injected = 0

    def read(self) -> Measurement:
        meas = self.robot.read()
        if meas.time not in self.window or self.fault.startswith("wrench"):
            return meas
        m = self._m
        m.q[:] = meas.q
        m.v[:] = meas.v
        m.tau, m.time, m.health, m.tau_ext = meas.tau, meas.time, meas.health, meas.tau_ext
        j = self.joint
        if self.fault == "nan_q":
            m.q[j] = math.nan
        elif self.fault == "inf_q":
            m.q[j] = math.inf
        elif self.fault == "nan_v":
            m.v[j] = math.nan
        elif self.fault == "big_v":
            np.copyto(m.v, 10.0 * self.v_max, where=self.right)
        elif self.fault == "outside_limits":
            m.q[j] = self.q_max[j] + 0.5
        elif self.fault == "huge_tau" and meas.tau is not None:
            self._tau[:] = meas.tau  # the plant's own array stays untouched
            self._tau[j] = HUGE_TAU_NM
            m.tau = self._tau
        self.injected += 1
        return m

    def write(self, q_ref: np.ndarray, v_ref: np.ndarray) -> None:
        if not (np.isfinite(q_ref).all() and np.isfinite(v_ref).all()):
            self.nonfinite_commands += 1
        else:
            self.max_velocity_ratio = max(self.max_velocity_ratio, float(np.max(np.abs(v_ref) / self.v_max)))
        self.robot.write(q_ref, v_ref)

    def close(self) -> None:
        self.robot.close()


class FaultyWrench:
    """A wrench source whose estimate is corrupted inside a window (the estimator itself runs on)."""

    def __init__(self, source: WrenchSource, fault: str, window: _Window, axis: int) -> None:
        self.source, self.fault, self.window, self.axis = source, fault, window, axis
        self.kind = source.kind
        self._mu = np.zeros(0)
        self.injected = 0

    def __getattr__(self, name: str) -> Any:  # reset(), settle_cycles, ... of the wrapped source
        return getattr(self.source, name)

    def update(self, measurement: Measurement) -> np.ndarray:
        mu = self.source.update(measurement)
        if measurement.time not in self.window or not self.fault.startswith("wrench"):
            return mu
        if self._mu.shape != mu.shape:
            self._mu = np.zeros_like(mu)
        self._mu[:] = mu
        if self.fault == "wrench_spike":
            self._mu[self.axis] = 1000.0
        else:
            self._mu[:] = math.nan
        self.injected += 1
        return self._mu


_NOMINAL_PEAK: dict[tuple[Any, ...], float] = {}
#: the scenario's own keys (the rest are peg-in-hole's)
_OWN = ("fault", "fault_start_s", "fault_cycles", "max_bad_samples", "max_unknown_wrench_s")


def _nominal_peak(p: dict[str, Any]) -> float:
    """The true peak force of the same insertion without the fault (cached per parameters)."""
    from forceskills.scenarios.assembly_scenarios import _run

    key = tuple(sorted((k, v) for k, v in p.items() if k not in _OWN))
    if key not in _NOMINAL_PEAK:
        q = {k: v for k, v in p.items() if k not in _OWN}
        _NOMINAL_PEAK[key] = float(_run("peg-in-hole", q, RunOptions()).metrics["peak_force_N"])
    return _NOMINAL_PEAK[key]


def run_fault_injection(p: dict[str, Any], options: RunOptions) -> ScenarioOutcome:
    from forceskills.scenarios.assembly_scenarios import _run

    fault = str(p["fault"])
    nominal = _nominal_peak(p)
    holder: dict[str, Any] = {}

    def decorate(sim: Any) -> Callable[[], dict[str, Any]]:
        cell = sim.cell
        rob = sim.controller.robot
        window = _Window(float(p["fault_start_s"]), int(p["fault_cycles"]), cell.ts)
        joint = list(rob.joint_names).index(FAULT_JOINT)
        robot = FaultyRobot(cell.robot, fault, window, joint, rob.q_min, rob.q_max, rob.v_max)
        wrench = FaultyWrench(cell.wrench, fault, window, sim.controller.axis("rel.z"))
        cell.robot, cell.wrench = robot, wrench
        cell.configure_safety(SafetyLimits(max_bad_samples=int(p["max_bad_samples"]),
                                           max_unknown_wrench_s=float(p["max_unknown_wrench_s"])))
        holder["robot"], holder["wrench"], holder["cell"] = robot, wrench, cell

        def metrics() -> dict[str, Any]:
            return {"fault": fault, "injected_cycles": robot.injected + wrench.injected,
                    "nonfinite_commands": robot.nonfinite_commands,
                    "rejected_commands": cell.rejected_commands,
                    "max_velocity_ratio": robot.max_velocity_ratio,
                    "fault_reason": cell.fault.value, "fault_detail": cell.fault_detail,
                    "held_cycles": cell.held_cycles, "unknown_wrench_cycles": cell.unknown_wrench_cycles,
                    "nominal_peak_force_N": nominal}

        return metrics

    out = _run("peg-in-hole", {k: v for k, v in p.items() if k not in _OWN}, options, decorate=decorate)
    m = out.metrics
    recovered = bool(m.get("inserted")) and not m["fault_reason"]
    named_stop = bool(m["fault_reason"]) and m["final_state"] == "failed"
    m["recovered"] = recovered
    m["peak_force_ratio"] = m["peak_force_N"] / nominal if nominal > 0 else math.inf
    out.success = (m["nonfinite_commands"] == 0 and m["max_velocity_ratio"] <= 1.0 + 1e-6
                   and m["peak_force_ratio"] < 1.5 and (recovered or named_stop))
    return out


def _params() -> tuple[Param, ...]:
    from forceskills.scenarios.assembly_scenarios import _COMMON

    keep = [q for q in _COMMON if q.key not in ("program", "psi_offset_deg", "stiffness_N_m", "wrench")]
    return tuple(keep) + (
        Param("fault", "nan_q", "", "what goes wrong: " + "|".join(FAULTS), str, choices=FAULTS),
        Param("fault_start_s", 1.0, "s", "when the fault starts (the plunger is in the bore at 1 s)", float,
              0.0, 20.0),
        Param("fault_cycles", 1, "", "how many control cycles it lasts", int, 1, 100000),
        Param("max_bad_samples", 5, "", "bad joint samples in a row that end the program (measurement)", int,
              1, 10000),
        Param("max_unknown_wrench_s", 0.2, "s", "how long the wrench may be unknown before the program ends "
              "(wrench_unknown)", float, 0.004, 60.0),
    )


register(Scenario(
    "fault-injection",
    "bad data injected into the YuMi insertion: NaN/inf/implausible joint readings, wrench spikes and dropouts; "
    "the loop holds, recovers or ends in a named failure (docs/safety.md)",
    _params(),
    run_fault_injection,
    renders=True,
))
