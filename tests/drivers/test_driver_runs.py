"""The shipped programs through the real-robot drivers from the scenario runner (``forceskills run``).

EGM: the fake YuMi controller in a subprocess whose plant is the MuJoCo pipette cell, over 127.0.0.1
(ports chosen by the OS); Franka: franky-sim on a free loopback address. Every run stops what it started.
The full pipette runs are marked ``egm_e2e``; the Franka insertion ``franky_e2e``. No timing is asserted:
the figures are printed (``-s``) for the notes.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("google.protobuf")

from forceskills.cli import main  # noqa: E402
from forceskills.drivers.abb_egm import EgmConfig, EgmYuMi  # noqa: E402
from forceskills.drivers.abb_egm.fake import FakeConfig, FakeYuMi, FaultPlan, KinematicYuMi  # noqa: E402
from forceskills.robots import load_robot  # noqa: E402
from forceskills.scenarios.assembly_scenarios import _make_cell  # noqa: E402
from forceskills.scenarios.driver_cells import _program  # noqa: E402
from forceskills.scenarios.registry import get_scenario, run_scenario  # noqa: E402
from forceskills.skills.executor import run as run_program  # noqa: E402

pytestmark = pytest.mark.mujoco
ROOT = Path(__file__).resolve().parents[2]
CLI = [sys.executable, "-m", "forceskills.cli"]
LOCKSTEP = {"robot": "egm-fake", "egm_clock": "lockstep"}


def _run(scenario: str, params: dict) -> tuple[dict, dict]:
    sink: list = []
    report = run_scenario(scenario, params, outcome_sink=sink)
    return report, sink[0].series


def _direct(scenario: str) -> tuple[list, np.ndarray]:
    """The runner's egm-direct cell and program for ``scenario`` (its defaults), run with the joint positions
    of every cycle recorded (the runner's series has none)."""
    p = {**get_scenario(scenario).defaults(), "robot": "egm-direct"}
    _path, program = _program(scenario, p)
    sim = _make_cell(scenario, p)
    qs: list[np.ndarray] = []
    try:
        res = run_program(program, sim.cell, 150.0, on_cycle=lambda info: qs.append(np.array(info.q)))
    finally:
        sim.close()
    return res.trace, np.array(qs)


def _q_series(series: dict) -> np.ndarray:
    names = load_robot("yumi").joint_names
    return np.stack([series[f"q_{n}"] for n in names], axis=1)


def _compare(trace_direct, q_direct, report, series) -> float:
    """The same state timeline; the largest joint difference (rad)."""
    assert [(e["t"], e["state"], e["reason"]) for e in report["trace"]] == \
        [(e["t"], e["state"], e["reason"]) for e in trace_direct]
    q_net = _q_series(series)
    assert q_net.shape == q_direct.shape
    assert np.abs(q_direct[-1] - q_direct[0]).max() > 0.05  # the arms moved
    return float(np.abs(q_net - q_direct).max())


# ------------------------------------------------------------------ EGM: the fake with the MuJoCo plant
def test_transparent_lockstep_insertion_through_egm_reproduces_the_direct_run() -> None:
    """The shipped insertion through the driver, UDP and the fake (transparent, lockstep) against the same
    cell seen as through EGM without the network: same state timeline, joint trajectories and metrics."""
    trace_d, q_d = _direct("peg-in-hole")
    report, series = _run("peg-in-hole", {**LOCKSTEP, "egm_mode": "transparent"})
    err = _compare(trace_d, q_d, report, series)
    print(f"\ninsertion through EGM vs direct: max |dq| = {err:.3g} rad over {len(q_d)} cycles")
    assert err <= 1e-9
    m = report["metrics"]
    assert report["success"] and m["inserted"] and m["fault"] == ""
    assert m["datagrams_lost"] == m["datagrams_stale"] == m["datagrams_bad"] == 0
    assert m["fake_nonfinite_received"] == 0 and m["fake_lockstep_timeouts"] == 0
    assert m["max_echo_age"] == 1


def test_the_egm_direct_reference_is_the_cell_at_egms_period() -> None:
    report, _ = _run("peg-in-hole", {"robot": "egm-direct"})
    assert report["success"] and report["metrics"]["inserted"]
    assert abs(report["controller"]["cycles"] * 0.004032 - report["sim_time_s"]) < 1e-6


def test_one_percent_loss_each_way_with_the_robot_side_law_inserts() -> None:
    report, _ = _run("peg-in-hole", {**LOCKSTEP, "egm_loss": 0.01, "seed": 3})
    m = report["metrics"]
    print("\n1 % loss:", {k: m[k] for k in ("datagrams_lost", "fake_replies_dropped", "max_consecutive_misses",
                                             "insertion_time_s", "peak_force_N")})
    assert report["success"] and m["inserted"], report["trace"]
    assert m["datagrams_lost"] > 0 and m["fake_replies_dropped"] > 0  # the loss was there, both ways


@pytest.mark.parametrize("key", ["egm_outage_ticks", "egm_link_down_ticks"])
def test_a_twenty_tick_outage_is_a_safe_stop_with_reason_communication(tmp_path, key: str) -> None:
    """Replies not reaching the robot for 20 ticks (the reference echo), or the link down both ways (a gap):
    the program ends in 'failed' with reason communication, exit 1, no traceback; the robot holds (at rest
    after the outage, from the fake's truth); nothing non-finite reached it."""
    rep = tmp_path / "r.json"
    out = subprocess.run([*CLI, "run", "peg-in-hole", "--set", "robot=egm-fake", "--set", "egm_clock=lockstep",
                          "--set", f"{key}=20", "--report", str(rep)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 1, out.stderr
    assert "Traceback" not in out.stderr
    r = json.loads(rep.read_text())
    assert r["trace"][-1]["state"] == "failed" and r["trace"][-1]["reason"].startswith("communication")
    m = r["metrics"]
    assert m["fault"] == "communication" and not m["inserted"]
    assert m["fake_nonfinite_received"] == 0 and m["fake_replies_bad"] == 0
    assert m["ticks_after_program"] > 20 and m["final_joint_speed_rad_s"] < 1e-3
    print(f"\n{key}=20: {r['trace'][-1]['reason']} at {r['trace'][-1]['t']:.3f} s; final joint speed "
          f"{m['final_joint_speed_rad_s']:.2g} rad/s")


def test_no_torque_stream_refuses_the_force_guarded_program_before_motion(capsys) -> None:
    assert main(["run", "peg-in-hole", "--set", "robot=egm-fake", "--set", "egm_torque=false"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("forceskills: error:") and "needs a wrench" in err and "\n" not in err


def test_port_0_for_a_real_yumi_is_refused(capsys) -> None:
    """It bound ports the OS chose, which no UdpUc device could know, waited, then said 'ports 0 and 0'."""
    assert main(["run", "pipette", "--set", "robot=egm", "--set", "host=127.0.0.2", "--set", "egm_ports=0,0"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("forceskills: error: egm_ports:") and "\n" not in err


def test_no_yumi_at_the_address_is_one_line_and_exit_2(capsys) -> None:
    import socket

    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(3)]
    for s in socks:
        s.bind(("127.0.0.1", 0))
    a, b, t = (s.getsockname()[1] for s in socks)
    for s in socks:  # free again: the driver binds them, nobody sends to them
        s.close()
    t0 = time.monotonic()
    code = main(["run", "pipette", "--set", "robot=egm", "--set", "host=127.0.0.2", "--set", f"egm_ports={a},{b}",
                 "--set", f"egm_torque_port={t}", "--set", "egm_side_port=9", "--set", "egm_connect_timeout_s=0.5"])
    err = capsys.readouterr().err.strip()
    print(f"\nno YuMi: exit {code} after {time.monotonic() - t0:.2f} s: {err}")
    # the first link the run needs, before anything moves: the side channel (the program's grippers)
    assert code == 2 and "\n" not in err
    assert err == "forceskills: error: side channel at 127.0.0.2:9: no reply to gripper_refusal after 5 tries"


def test_no_yumi_but_a_side_channel_is_one_line_and_exit_2(capsys) -> None:
    """The side channel answers (the grippers are known), the EGM ports stay silent."""
    import socket

    from forceskills.drivers.abb_egm.fake.plant import TrivialGrippers
    from forceskills.drivers.abb_egm.side_channel import handle

    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(3)]
    for s in socks:
        s.bind(("127.0.0.1", 0))
    a, b, t = (s.getsockname()[1] for s in socks)
    for s in socks:
        s.close()
    server = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    server.bind(("127.0.0.1", 0))
    server.settimeout(0.05)
    stop = threading.Event()
    grippers = TrivialGrippers(("left", "right", "leader", "follower"))

    def serve() -> None:
        while not stop.is_set():
            try:
                data, addr = server.recvfrom(8192)
            except (TimeoutError, OSError):
                continue
            server.sendto(handle(data, grippers, None), addr)

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    try:
        code = main(["run", "pipette", "--set", "robot=egm", "--set", f"egm_ports={a},{b}",
                     "--set", f"egm_torque_port={t}", "--set", f"egm_side_port={server.getsockname()[1]}",
                     "--set", "egm_connect_timeout_s=0.5"])
    finally:
        stop.set()
        th.join(timeout=2.0)
        server.close()
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.startswith("forceskills: error: no EGM datagram") and "\n" not in err
    assert grippers.commands == []  # asked about, never commanded


def test_driver_keys_are_refused_for_a_simulated_robot(capsys) -> None:
    assert main(["run", "pipette", "--set", "egm_loss=0.01"]) == 2
    assert "egm_loss: does not apply to robot=yumi" in capsys.readouterr().err


def _assert_cpu_taken(m: dict) -> None:
    """What took the CPU from the loop over the program (docs/realtime.md): the host's steal (null in
    the strict JSON where /proc/stat has none) and this process's involuntary switches."""
    steal = m["host_steal_ms"]
    assert steal is None or math.isnan(steal) or steal >= 0.0
    assert isinstance(m["involuntary_switches"], int) and m["involuntary_switches"] >= 0


def test_the_loop_can_be_pinned_to_a_core_through_a_driver_and_the_core_is_given_back(capsys) -> None:
    """``loop_cpu`` pins the program's loop (the report says what took effect); the process's cores are
    restored after the run. The priority is asked for only where the process may have it."""
    before = os.sched_getaffinity(0)
    core = min(before)
    prio = 10 if os.geteuid() == 0 else 0
    report, _ = _run("peg-in-hole", {**LOCKSTEP, "max_time_s": 0.2, "loop_cpu": core, "loop_priority": prio})
    applied = report["metrics"]["loop_realtime"]
    assert f"core {core}" in applied and ("SCHED_FIFO 10" in applied if prio else "priority" not in applied)
    _assert_cpu_taken(report["metrics"])
    assert os.sched_getaffinity(0) == before
    assert main(["run", "pipette", "--set", "loop_cpu=0"]) == 2
    assert "loop_cpu: does not apply to robot=yumi" in capsys.readouterr().err
    assert main(["run", "peg-in-hole", "--set", "robot=egm-fake", "--set", "loop_priority=100"]) == 2
    assert "loop_priority: 100 is out of range" in capsys.readouterr().err


@pytest.mark.egm_e2e
def test_the_pipette_through_egm_transparent_lockstep_reproduces_the_direct_run() -> None:
    """Section 8 in full (insertion, cap grasp, look-and-move over the side channel, rotation) through UDP."""
    trace_d, q_d = _direct("pipette")
    report, series = _run("pipette", {**LOCKSTEP, "egm_mode": "transparent"})
    err = _compare(trace_d, q_d, report, series)
    print(f"\npipette through EGM vs direct: max |dq| = {err:.3g} rad over {len(q_d)} cycles")
    assert err <= 1e-9 and report["success"] and report["metrics"]["assembled"]


@pytest.mark.egm_e2e
def test_the_pipette_through_egm_with_the_robot_side_law_and_loss_assembles() -> None:
    report, _ = _run("pipette", {**LOCKSTEP, "egm_loss": 0.01})
    m = report["metrics"]
    print("\npipette, law, 1 % loss:", {k: m[k] for k in ("insertion_time_s", "force_min_N", "force_max_N",
                                                          "force_max_settled_N", "datagrams_lost")})
    assert report["success"] and m["assembled"], report["trace"]


# ------------------------------------------------------------------ EGM: the reference echo
@contextlib.contextmanager
def _kinematic_link(plan: FaultPlan, echo: int | None):
    robot = load_robot("yumi")
    q0 = np.array([-0.5, -1.2, 1.0, 0.3, 0.0, 0.8, 0.0, 0.5, -1.2, -1.0, 0.3, 0.0, 0.8, 0.0])
    drv = EgmYuMi(EgmConfig(host="127.0.0.1", ports=(0, 0), connect_timeout_s=5.0, timeout_s=5.0,
                            reply_deadline_s=5.0, pair_wait_s=0.5, echo_max_age=echo), robot, connect=False)
    fake = FakeYuMi(KinematicYuMi(q0), FakeConfig(pc_ports=drv.ports, clock="lockstep", mode="transparent",
                                                  lockstep_timeout_s=0.5, faults=plan), robot).start()
    try:
        drv.connect()
        yield drv, fake
    finally:
        fake.stop()
        drv.close()
        fake.close()
        fake.join(5.0)


def _hold_ticks(drv: EgmYuMi, n: int) -> list[str]:
    faults = []
    for k in range(n):
        m = drv.read()
        faults.append(m.health.fault)
        q = m.q.copy()
        q[0] += 1e-4 * k  # a reference that changes every tick, as a moving controller's does
        drv.write(q, np.zeros(14))
    return faults


def test_the_reference_echo_sees_replies_that_do_not_reach_the_robot() -> None:
    plan = FaultPlan(bursts_to_robot=((60, 20),))
    with _kinematic_link(plan, echo=8) as (drv, _fake):
        faults = _hold_ticks(drv, 120)
        stats = drv.stats()
    first = next(i for i, f in enumerate(faults) if f)
    assert faults[first] == "communication" and "not reaching the robot" in stats["detail"]
    assert 60 + 8 <= first + 1 <= 60 + 10  # the 9th tick without its reply (the first read is tick 1)
    assert stats["left"]["max_echo_age"] == 9


def test_without_the_echo_a_one_way_outage_is_invisible_to_the_pc() -> None:
    """What a real controller's link gives until its ``planned`` is verified: 20 replies lost go unseen."""
    plan = FaultPlan(bursts_to_robot=((60, 20),))
    with _kinematic_link(plan, echo=None) as (drv, fake):
        faults = _hold_ticks(drv, 120)
        dropped = fake.stats()["left"]["replies_dropped"]
    assert not any(faults) and dropped == 20


def test_the_echo_does_not_trip_on_a_clean_link_or_on_single_losses() -> None:
    plan = FaultPlan(seed=5, loss_to_robot=0.02)
    with _kinematic_link(plan, echo=8) as (drv, fake):
        faults = _hold_ticks(drv, 300)
        stats = drv.stats()
        dropped = fake.stats()["left"]["replies_dropped"]
    assert not any(faults) and dropped > 0 and 2 <= stats["left"]["max_echo_age"] <= 4


# ------------------------------------------------------------------ Franka: franky-sim
def _children(pid: int) -> list[tuple[int, str]]:
    out = subprocess.run(["ps", "-ww", "-o", "pid=,args=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return [(int(ln.split(None, 1)[0]), ln.split(None, 1)[1]) for ln in out.splitlines() if ln.strip()]


def test_franka_with_nothing_at_the_address_is_one_line_and_exit_2() -> None:
    """In a child process: the FR3 model with its meshes would stay in this one's memory."""
    pytest.importorskip("pylibfranka")
    from forceskills.drivers.franka.frankysim.launcher import free_loopback_host

    host = free_loopback_host(2, 64)
    out = subprocess.run([*CLI, "run", "peg-in-hole", "--set", "robot=franka", "--set", f"host={host}"],
                         capture_output=True, text=True, timeout=120)
    err = out.stderr.strip()
    assert out.returncode == 2, err
    assert err.startswith(f"forceskills: error: cannot reach the Franka robot at {host}") and "\n" not in err


def test_killing_franky_sim_mid_run_ends_in_communication_exit_1_without_a_traceback(tmp_path) -> None:
    pytest.importorskip("pylibfranka")
    pytest.importorskip("franky_sim")
    import threading

    rep = tmp_path / "r.json"
    p = subprocess.Popen([*CLI, "run", "peg-in-hole", "--set", "robot=franky-sim", "--report", str(rep)],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(p.stderr), daemon=True)  # type: ignore[arg-type]
    reader.start()
    try:
        t_end = time.monotonic() + 120.0
        while time.monotonic() < t_end and p.poll() is None and not any(" t = " in ln for ln in lines):
            time.sleep(0.05)  # the runner's progress line: the program runs (for about 3 s of robot time)
        server = next((pid for pid, args in _children(p.pid) if "frankysim.server" in args), None)
        assert server is not None, "".join(lines)
        time.sleep(0.5)
        t_kill = time.monotonic()
        os.kill(server, signal.SIGKILL)
        p.wait(60)
        print(f"\nkilled franky-sim: exit {p.returncode} {time.monotonic() - t_kill:.2f} s after the kill")
        reader.join(10)
        err = "".join(lines)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(10)
    assert p.returncode == 1 and "Traceback" not in err, err
    r = json.loads(rep.read_text())
    assert r["trace"][-1]["state"] == "failed" and r["trace"][-1]["reason"].startswith("communication")
    assert r["metrics"]["fault"] == "communication"
    assert not _children(p.pid)


@pytest.mark.franky_e2e
def test_franky_sim_peg_in_hole_from_the_command_line(tmp_path) -> None:
    """``forceskills run peg-in-hole --set robot=franky-sim``: the shipped program through libfranka, the wrench
    from tau_J, the driver's figures and franky-sim's truth in the report, the exit status the truth's.

    Whether the peg goes in depends on real time on a shared machine (a descheduled I/O process misses ticks
    and can release the peg early: docs/franka.md), so it is printed here, not asserted; test_franka_sim.py
    asserts the insertion of the same program in process. For the same reason the link can fault on real time:
    the loop's own success rate under 0.9 (``communication``; CI, stop 23: 0.89 once) or the controller behind
    the robot (``timing``; three CPU burners beside it). Then the run must end the fail-safe way, in the failure
    state with that named fault and exit status 1, which is asserted instead; any other fault fails the test."""
    pytest.importorskip("pylibfranka")
    pytest.importorskip("franky_sim")
    rep = tmp_path / "r.json"
    out = subprocess.run([*CLI, "run", "peg-in-hole", "--set", "robot=franky-sim", "--report", str(rep)],
                         capture_output=True, text=True, timeout=300)
    r = json.loads(rep.read_text())
    m = r["metrics"]
    print("\nfranky-sim:", {k: m[k] for k in ("inserted", "insertion_depth_mm", "peak_force_N", "tick_work_median_ms",
                                              "tick_work_p99_ms", "tick_work_p99_9_ms", "tick_work_max_ms",
                                              "ticks_missed", "lowest_success_rate", "host_steal_ms",
                                              "involuntary_switches")}, r["load_average"])
    log = out.stdout[-2000:] + out.stderr[-2000:]
    assert "Traceback" not in out.stderr and r["params"]["wrench"] == "sensorless"
    if m["fault"]:  # the link's real time failed on this machine: the fail-safe path, named
        print("franky-sim fault:", m["fault"])
        assert m["fault"] in ("communication", "timing") and out.returncode == 1, log
        assert r["trace"][-1]["state"] == "failed" and r["trace"][-1]["reason"].startswith("robot: "), log
        assert r["safety"]["fault_reason"] == "robot" and "fault: robot: " in out.stdout, log
    for k in ("tick_work_median_ms", "tick_work_p99_ms", "tick_work_p99_9_ms", "tick_work_max_ms", "ticks_missed",
              "lowest_success_rate", "insertion_depth_mm", "peak_force_N"):
        assert isinstance(m[k], (int, float)), k
    _assert_cpu_taken(m)
    assert r["truth"]["inserted"] == m["inserted"]
    if not m["fault"]:
        assert out.returncode == (0 if m["inserted"] else 1), log
        assert r["trace"][-1]["state"] in ("done", "failed") and r["driver"]["ticks"] > 2000
        assert m["insertion_depth_mm"] > 0.0  # the program ran into the bore: the insertion moved the peg


def _bad_gripper_program(tmp_path: Path) -> Path:
    program = tmp_path / "bad_gripper.task"
    text = (ROOT / "examples" / "plunger_insertion.task").read_text()
    assert "OpenGripper follower" in text
    program.write_text(text.replace("OpenGripper follower", "OpenGripper middle"))
    return program


def test_a_slow_look_through_egm_holds_the_state_and_the_insertion_goes_on(tmp_path) -> None:
    """The fake answers the look (``named_pose appr_ins``) 30 ticks (121 ms) after it came, over twice
    EGM's 50 ms timeout. The state that needs the pose holds, the link runs on, and the insertion
    succeeds. Before issue 15's stop 26 the look waited for its reply inside the loop; in lockstep the
    fake then never reached the tick of its answer, and the look failed after its tries."""
    rep = tmp_path / "r.json"
    out = subprocess.run([*CLI, "run", "peg-in-hole", "--set", "robot=egm-fake", "--set", "egm_clock=lockstep",
                          "--set", "egm_look_delay_ticks=30", "--report", str(rep)],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    r = json.loads(rep.read_text())
    m = r["metrics"]
    assert r["success"] and m["inserted"] and m["fault"] == ""
    assert r["fake"]["looks_delayed"] >= 1
    assert m["pose_wait_cycles"] >= 30 and m["side_channel_late"]["looks"] == m["pose_wait_cycles"]
    print(f"\nlook 30 ticks late: {m['pose_wait_cycles']} cycles held, insertion {m['insertion_time_s']:.3f} s")


LOOK_TWICE = """
program look_twice
task rel
pose appr_ins from cell
state first_look:
    MoveTo appr_ins [v_max = 50 mm/s]
    timeout 0.2 s goto second_look
state second_look:
    MoveTo appr_ins [v_max = 50 mm/s]
    timeout 10 s goto failed
success done
failure failed
"""


def test_a_state_left_while_its_look_is_pending_cancels_it_through_egm(tmp_path) -> None:
    """Every look is answered 100 ticks (0.4 s) after it came. The first state gives up after 0.2 s;
    the second asks for the same pose and must wait for its own look (the fake answers two), not take
    the first one's answer, which is 0.2 s older. Before, the second state took it: one look answered,
    about 100 cycles held in all instead of 150."""
    program = tmp_path / "look_twice.task"
    program.write_text(LOOK_TWICE)
    rep = tmp_path / "r.json"
    out = subprocess.run([*CLI, "run", "peg-in-hole", "--set", "robot=egm-fake", "--set", "egm_clock=lockstep",
                          "--set", "egm_look_delay_ticks=100", "--set", f"program={program}",
                          "--report", str(rep)], capture_output=True, text=True, timeout=300)
    assert "Traceback" not in out.stderr, out.stderr
    r = json.loads(rep.read_text())
    m = r["metrics"]
    assert [e["state"] for e in r["trace"]] == ["first_look", "second_look", "done"], r["trace"]
    assert m["fault"] == "" and m["fake_nonfinite_received"] == 0
    assert r["fake"]["looks_delayed"] == 2
    # the first state's 0.2 s (50 cycles, and the one that timed out) and the second look's 100 ticks
    assert 145 <= m["pose_wait_cycles"] <= 155, m["pose_wait_cycles"]


def test_a_look_never_answered_through_egm_ends_the_program_failed_with_the_arms_held(tmp_path) -> None:
    """The fake holds every look back for good. The state holds while the side channel re-sends the look;
    the program then ends in 'failed', exit 1, the arms at rest, nothing non-finite sent. Which ends it
    first is a race of two clocks: the side channel's tries (5 × 2 s of wall time in lockstep, then the
    fault ``communication``) or the state's own 10 s guard on robot time (lockstep runs at about real
    time here). Both are asserted as what they are."""
    rep = tmp_path / "r.json"
    out = subprocess.run([*CLI, "run", "peg-in-hole", "--set", "robot=egm-fake", "--set", "egm_clock=lockstep",
                          "--set", "egm_look_delay_ticks=100000", "--report", str(rep)],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 1, out.stdout + out.stderr
    assert "Traceback" not in out.stderr
    r = json.loads(rep.read_text())
    m = r["metrics"]
    assert [e["state"] for e in r["trace"]] == ["approach", "failed"], r["trace"]
    reason = r["trace"][-1]["reason"]
    if m["fault"]:
        assert m["fault"] == "communication" and "no reply to named_pose after 5 tries" in reason
        assert m["side_channel_late"]["resent"] == 4
    else:
        assert reason == "timeout 10 s" and m["side_channel_late"]["resent"] >= 1
    print(f"\na look never answered: {reason!r} after {m['pose_wait_cycles']} cycles held")
    assert m["pose_wait_cycles"] > 100 and m["fake_nonfinite_received"] == 0
    assert m["final_joint_speed_rad_s"] < 1e-3


@pytest.mark.parametrize("robot", ["sim", "franky-sim", "egm-fake"])
def test_a_gripper_the_cell_does_not_have_is_refused_before_motion(tmp_path, robot: str) -> None:
    """A cell that knows its grippers (the simulated pipette cell's, the Franka Hand's, the YuMi's
    through the side channel's ``gripper_refusal``) refuses a program naming another in one line, exit
    2, before the first cycle. Before, the simulation ran to the state that opens the gripper and raised
    there, in its loop (5.7 s of motion through franky-sim); through EGM the program ran to that state
    and ended there in 'failed' (fault ``side_channel``)."""
    if robot == "franky-sim":
        pytest.importorskip("pylibfranka")
        pytest.importorskip("franky_sim")
    rep = tmp_path / "r.json"
    args = {"sim": [], "franky-sim": ["--set", "robot=franky-sim"],
            "egm-fake": ["--set", "robot=egm-fake", "--set", "egm_clock=lockstep"]}[robot]
    out = subprocess.run([*CLI, "run", "peg-in-hole", *args, "--set", f"program={_bad_gripper_program(tmp_path)}",
                          "--report", str(rep)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 2, out.stdout + out.stderr
    assert "Traceback" not in out.stderr
    line = out.stderr.strip().splitlines()[-1]
    assert line.startswith("forceskills: error: program 'plunger_insertion', state 'release': "), line
    assert "'middle'" in line and "t =" not in out.stdout  # no cycle ran: no progress line
    assert not rep.exists()


def test_sigterm_closes_the_link_and_stops_the_fake(tmp_path: Path) -> None:
    """SIGTERM ended the run with no message and close() never ran: a real controller kept the last
    reference with its speed until its CommTimeout, and the fake's temporary directory was left. Now it
    is raised where the run is, as Ctrl-C: the driver closes (a last hold), the fake stops, one line."""
    env = {**os.environ, "TMPDIR": str(tmp_path)}
    proc = subprocess.Popen([sys.executable, "-m", "forceskills.cli", "run", "peg-in-hole", "--set", "robot=egm-fake",
                             "--set", "egm_clock=lockstep"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, env=env, cwd=tmp_path)
    seen: list[str] = []

    def _read() -> None:  # the progress line is redrawn with \r: read characters, not lines
        assert proc.stderr is not None
        while ch := proc.stderr.read(1):
            seen.append(ch)

    reader = threading.Thread(target=_read, daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + 120.0
        while "t =" not in "".join(seen) and time.monotonic() < deadline:  # the program runs
            time.sleep(0.05)
        assert "t =" in "".join(seen), "".join(seen)
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)
        reader.join(10.0)
        err = "".join(seen)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 143, err
    assert err.strip().splitlines()[-1] == "forceskills: terminated", err
    assert "Traceback" not in err
    deadline = time.monotonic() + 10.0
    while list(tmp_path.glob("egm-fake-*")) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not list(tmp_path.glob("egm-fake-*"))  # the fake stopped and cleaned up
