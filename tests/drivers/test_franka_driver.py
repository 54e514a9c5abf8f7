"""The Franka driver's session and fault handling, on the stand-in robot (``drivers.franka.fake``).

Each test starts the driver's real I/O process (a child process, pipes) with
the fake in place of pylibfranka: an ideal robot at 1 kHz of the wall clock.
"""

from __future__ import annotations

import math
import os
import re
import time
from pathlib import Path

import numpy as np
import pytest

from forceskills.drivers.franka.robot import FrankaConfig, FrankaRobot
from forceskills.errors import ConfigError
from forceskills.hal import LinkFailure, RobotInterface

FAKE = "forceskills.drivers.franka.fake"
JOINTS = tuple(f"fr3_joint{i}" for i in range(1, 8))


def _robot(host: str = "fake", **kw: object) -> FrankaRobot:
    return FrankaRobot(host, JOINTS, FrankaConfig(backend=FAKE, realtime="ignore", **kw))  # type: ignore[arg-type]


def _sine(r: FrankaRobot, periods: int, amp: float = 0.02, w: float = 3.0, stop_on_fault: bool = True,
          refs: list | None = None):
    m = r.read()
    q0 = m.q.copy()
    T = r.period
    for k in range(1, periods + 1):
        m = r.read()
        q, v = q0.copy(), np.zeros(7)
        q[0] += amp * (1 - math.cos(w * k * T))
        v[0] = amp * w * math.sin(w * k * T)
        r.write(q, v)
        if refs is not None:
            refs.append((m.q[0], q[0]))
        if stop_on_fault and m.health.fault:
            break
    return m, q


def test_follows_references_and_reports_its_figures() -> None:
    r = _robot()
    assert isinstance(r, RobotInterface) and r.period == pytest.approx(0.004)
    try:
        refs: list = []
        m, q = _sine(r, 150, refs=refs)
        assert not m.health.fault and m.health.connected
        # the ideal robot follows the references two periods late (L = N ticks, then the segment)
        meas = np.array([a for a, _ in refs])
        ref = np.array([b for _, b in refs])
        err = np.abs(meas[20:] - ref[18:-2])
        assert err.max() < 2e-5 and np.abs(meas[20:] - ref[20:]).max() > 10 * err.max()
        assert m.tau is not None and m.tau[1] == pytest.approx(-30.0)
    finally:
        r.close()
    s = r.stats()
    assert s.ticks > 500 and s.tick_work["n"] == s.ticks and s.controller_work["n"] >= 150
    assert s.lowest_success_rate == 1.0 and not s.fault


def test_refused_connection_is_one_line_link_failure() -> None:
    t0 = time.monotonic()
    with pytest.raises(LinkFailure) as e:
        _robot("fake:refuse")
    assert time.monotonic() - t0 < 10.0
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("cannot reach the Franka robot at fake:refuse") and "FCI" in msg


def test_control_exception_names_the_reflex() -> None:
    r = _robot("fake:reflex@200")
    try:
        m, _ = _sine(r, 200)
    finally:
        r.close()
    assert m.health.fault == "cartesian_reflex"
    assert "motion aborted by reflex" in m.health.detail and "\n" not in m.health.detail


def test_silent_robot_is_communication_within_the_link_timeout() -> None:
    r = _robot("fake:silent@200", link_timeout_s=0.1)
    try:
        t_fault = None
        m = r.read()
        q0 = m.q.copy()
        t0 = time.monotonic()
        while time.monotonic() - t0 < 3.0:
            m = r.read()
            r.write(q0, np.zeros(7))
            if m.health.fault:
                t_fault = time.monotonic()
                break
        assert m.health.fault == "communication" and not m.health.connected
        assert t_fault is not None
        # reads after the loss return at once (no second timeout), and never raise
        t1 = time.monotonic()
        for _ in range(3):
            r.read()
            r.write(q0, np.zeros(7))
        assert time.monotonic() - t1 < 0.05
    finally:
        r.close()


def test_low_success_rate_aborts_at_the_threshold() -> None:
    r = _robot("fake:rate@200", min_success_rate=0.9)
    try:
        m, _ = _sine(r, 200)
    finally:
        r.close()
    assert m.health.fault == "communication" and "0.50 under the threshold 0.90" in m.health.detail


def test_after_a_low_success_rate_close_brakes_to_rest_on_the_live_link() -> None:
    """The link is alive: close() lets the session brake to rest and finish the motion. It gave the
    session 50 ms, meant for a lost link, and killed it braking from 0.8 rad/s (its figures lost)."""
    r = _robot("fake:rate@200", min_success_rate=0.9)
    try:
        m, _ = _sine(r, 60, amp=0.1, w=8.0)  # 0.8 rad/s on joint 1 at the fault
        assert m.health.fault == "communication"
    finally:
        r.close()
    s = r.stats()
    assert s.ticks > 300 and s.tick_work.get("n", 0) == s.ticks  # braking from 0.8 rad/s takes > 0.1 s


def test_a_garbled_first_state_starts_no_motion() -> None:
    """The first state's q_d is where the stream starts and holds: a NaN there went on the wire."""
    with pytest.raises(LinkFailure, match="first state is not finite") as e:
        _robot("fake:nan_qd")
    assert "\n" not in str(e.value)


def test_a_reference_of_the_wrong_shape_is_a_fault_not_an_exception() -> None:
    r = _robot()
    try:
        m = r.read()
        r.write(m.q[:6].copy(), np.zeros(6))
        assert r.health.fault == "reference" and "wrong shape" in r.health.detail
    finally:
        r.close()


@pytest.mark.parametrize("kw, needle", [
    ({"joint_impedance": (math.nan,) * 7}, "joint_impedance"),
    ({"joint_impedance": (-1.0,) + (3000.0,) * 6}, "joint_impedance"),
    ({"joint_impedance": (3000.0,) * 6}, "joint_impedance"),
    ({"collision_thresholds": ((20.0,) * 7, (math.inf,) * 6)}, "collision_thresholds"),
    ({"link_timeout_s": math.inf}, "link_timeout_s"),
    ({"link_timeout_s": 1e10}, "link_timeout_s"),
    ({"latency_ticks": 1.9}, "latency_ticks"),
    ({"min_success_rate": math.nan}, "min_success_rate"),
    ({"max_coast_s": -1.0}, "max_coast_s"),
])
def test_a_configuration_that_could_reach_the_wire_wrong_is_refused(kw: dict[str, object], needle: str) -> None:
    """A NaN joint impedance went to set_joint_impedance (seven NaN doubles in the UDP packet); an
    infinite link timeout raised OverflowError inside read(); 1.9 latency ticks ran as 1."""
    with pytest.raises(ConfigError, match=needle):
        FrankaConfig(backend=FAKE, **kw).check()  # type: ignore[arg-type]


@pytest.mark.parametrize("bad", ["nan", "limit", "speed"])
def test_bad_reference_is_never_sent_and_the_arm_holds(bad: str) -> None:
    r = _robot()
    try:
        m = r.read()
        q0 = m.q.copy()
        for _ in range(5):
            r.read()
            r.write(q0, np.zeros(7))
        q = q0.copy()
        v = np.zeros(7)
        if bad == "nan":
            q[2] = math.nan
        elif bad == "limit":
            q[3] = 0.5  # joint 4 must stay below -0.15 rad
        else:
            v[0] = 10.0
        r.read()
        r.write(q, v)
        assert r.health.fault == "reference"
        for _ in range(20):  # further references are not sent either
            r.read()
            r.write(q0 + 0.1, np.zeros(7))
        m = r.read()
        assert np.all(np.isfinite(m.q)) and np.abs(m.q - q0).max() < 1e-6
    finally:
        r.close()


def test_bad_configuration_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="rate_hz must divide"):
        FrankaRobot("fake", JOINTS, FrankaConfig(rate_hz=300, backend=FAKE))
    with pytest.raises(ConfigError, match="7 joints"):
        FrankaRobot("fake", JOINTS[:6], FrankaConfig(backend=FAKE))


def test_close_twice_and_nothing_left_running() -> None:
    r = _robot()
    _sine(r, 10)
    r.close()
    r.close()
    assert r._proc.poll() is not None  # the I/O process has ended


@pytest.mark.parametrize("params, needle", [
    ({"rate_hz": 10}, "rate_hz must be a number in [250, 1000]"),  # the program's admittance needs Ts < 6.7 ms
    ({"rate_hz": "abc"}, "rate_hz"),
    ({"observer_gain": "abc"}, "observer_gain"),
    ({"x_offset_mm": math.nan}, "x_offset_mm"),
    ({"clearance_mm": -1}, "clearance_mm"),
    ({"link_timeout_s": math.inf}, "link_timeout_s"),
    ({"latency_ticks": 1.9}, "latency_ticks"),
    ({"joint_impedance": [math.nan] * 7}, "joint_impedance"),
    ({"joint_impedance": 5}, "joint_impedance"),
    ({"sim_kp": [1]}, "sim_kp"),
    ({"start_offset_deg": [1, 2]}, "start_offset_deg"),
    ({"gripper": "no"}, "gripper must be true or false"),
    ({"realtime": "maybe"}, "realtime"),
    ({"host": "0.0.0.0"}, "loopback"),
    ({"foo": 1}, "unknown keys"),
])
def test_the_peg_cell_s_parameters_are_checked_before_anything_starts(params: dict[str, object],
                                                                        needle: str) -> None:
    """Each was a traceback after franky-sim and the session had started, or ran silently wrong
    (rate_hz=10: the peg ended 490 mm beside the hole; gripper="no" used the gripper)."""
    from forceskills.drivers.franka.setup import build_peg_cell

    with pytest.raises(ConfigError, match=re.escape(needle)):
        build_peg_cell(params)


def test_the_example_refuses_a_key_given_twice_and_a_bare_word(capsys: pytest.CaptureFixture[str]) -> None:
    import runpy

    example = runpy.run_path(str(Path(__file__).parents[2] / "examples" / "franka_peg_in_hole.py"))
    for argv, needle in ((["rate_hz=250", "rate_hz=500"], "rate_hz is given twice"),
                         (["rate_hz"], "arguments are KEY=VALUE"), (["rate_hz=abc"], "rate_hz")):
        assert example["main"](argv) == 2
        err = capsys.readouterr().err
        assert err.startswith("forceskills: error:") and needle in err and err.count("\n") == 1


def test_a_brake_near_a_position_limit_stops_inside_it_without_a_step() -> None:
    """Joint 2 at 1 rad/s toward its lower limit, then a NaN reference 0.1 rad before it. The smoothstep
    brake (half the acceleration limit) needs about 0.15 rad: it ran past the limit, where the tracker's
    check froze the command (a velocity step: accelerations of 270 rad/s², jerks of 277 000 rad/s³ went
    to writeOnce). Now the joint stops alone at a higher deceleration, inside the limit, within the
    jerk limit."""
    from forceskills.drivers.franka.limits import FR3

    r = _robot()
    q_lo = FR3.q_min[1]
    try:
        m = r.read()
        q = m.q.copy()
        v = np.zeros(7)
        for k in range(1, 2000):
            m = r.read()
            if m.health.fault:
                break
            if q[1] < q_lo + 0.1:
                r.write(np.full(7, math.nan), np.zeros(7))
                continue
            v[1] = -min(1.0, 4.0 * r.period * k)
            q = q + v * r.period
            r.write(q, v)
        for _ in range(100):  # the brake's periods
            m = r.read()
        assert r.health.fault == "reference" and m.q[1] >= q_lo
    finally:
        r.close()
    s = r.stats()
    assert s.brake_overrun_rad == 0.0
    assert s.max_jerk <= 0.95 * FR3.j_max[1] * (1 + 1e-6), s.max_jerk


def test_the_lowest_success_rate_survives_a_lost_session() -> None:
    """stats() fell back to the current rate when the session's own figures were lost (its process
    killed): a dip to 0.5 that had recovered read 1.0."""
    r = _robot("fake:dip@200", min_success_rate=0.4)
    try:
        _sine(r, 150)
        r._proc.kill()
        for _ in range(200):
            m = r.read()
            if m.health.fault:
                break
        assert m.health.fault == "communication"
    finally:
        r.close()
    assert r.stats().lowest_success_rate == pytest.approx(0.5)


def test_sigint_to_the_session_process_does_not_end_it() -> None:
    """Ctrl-C reaches the whole process group: the I/O loop died inside readOnce with a traceback and
    without braking. It ignores SIGINT now, and brakes when the driver closes it."""
    import signal

    r = _robot()
    try:
        _sine(r, 20)
        os.kill(r._proc.pid, signal.SIGINT)
        m, _ = _sine(r, 50)
        assert not m.health.fault and m.health.connected and r._proc.poll() is None
    finally:
        r.close()
    assert r.stats().ticks > 250  # the session's own figures came back: it ended by close()
