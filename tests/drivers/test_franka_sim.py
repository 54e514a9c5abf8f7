"""The Franka driver end to end against franky-sim over loopback (the real libfranka protocol).

franky-sim is a third-party FR3 simulator (MuJoCo at 1 kHz of the wall clock,
in its own process); pylibfranka is Franka's own client. The long insertion
run is marked ``franky_e2e``.
"""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pylibfranka")
pytest.importorskip("franky_sim")

from forceskills.drivers.franka.frankysim.launcher import free_loopback_host  # noqa: E402
from forceskills.drivers.franka.robot import FrankaConfig, FrankaRobot  # noqa: E402
from forceskills.drivers.franka.setup import build_peg_cell, run_program  # noqa: E402
from forceskills.hal import LinkFailure  # noqa: E402
from forceskills.skills import load_program, parse_program  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.mujoco
APPROACH = """
program approach_only
task rel
pose appr_ins from cell default { x = 0 mm, y = 0 mm, z = -30 mm, phi = 0 deg, theta = 0 deg }
state approach:
    MoveTo appr_ins [v_max = 50 mm/s]
    timeout 10 s goto failed
success done
failure failed
"""


GRASP = """
program grasp_only
task rel
state grasp:
    CloseGripper follower
    timeout 8 s goto failed
success done
failure failed
"""


def _no_process_left(pid: int | None) -> bool:
    if pid is None:
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    out = subprocess.run(["ps", "-o", "stat=", "-p", str(pid)], capture_output=True, text=True).stdout.strip()
    return out.startswith("Z") or out == ""


@pytest.fixture(scope="module")
def peg():
    setup = build_peg_cell({"robot": "franky-sim", "host": "auto"})
    yield setup
    setup.close()


def test_state_torques_and_truth(peg) -> None:
    m = peg.robot.read()
    # tau_J carries gravity (joints 2 and 4 hold the arm), the hand holds the peg above the hole
    assert abs(m.tau[1]) > 10.0 and abs(m.tau[3]) > 10.0
    assert m.health.ok() and m.time > 0
    truth = peg.truth.truth()
    assert truth is not None and truth["grasped"] and not truth["inserted"]
    assert truth["insertion_depth_mm"] < -20.0


def test_task_motion_through_the_driver_with_a_quiet_observer(peg) -> None:
    """The controller moves the peg ~60 mm and 7° to 30 mm above the hole in task space; in free
    motion the momentum observer on tau_J reports no force; the truth agrees on where the peg is."""
    cell = peg.cell()
    mus = []
    res, fault = run_program(parse_program(APPROACH), cell, 12.0, lambda info: mus.append(info.mu.copy()))
    assert res.success and not fault, res.trace
    mu = np.abs(np.array(mus))
    assert np.nanmax(mu[:, :3]) < 0.5  # N, free motion
    for _ in range(100):  # hold the last command while the servo settles
        q, _, _ = cell.read()
        cell.write(q.copy(), np.zeros(7))
    truth = peg.truth.truth()
    assert truth["lateral_offset_mm"] < 0.3 and abs(truth["insertion_depth_mm"] + 30.0) < 0.5
    h = peg.robot.health
    assert h.ok() and h.command_success_rate > 0.9


def test_gripper_opens_without_blocking_and_releases_the_peg(peg) -> None:
    g = peg.gripper
    t0 = time.monotonic()
    g.set_gripper("follower", False)
    assert time.monotonic() - t0 < 0.05
    assert g.gripper_busy("follower")
    while g.gripper_busy("follower") and time.monotonic() - t0 < 5.0:
        time.sleep(0.01)
    assert not g.gripper_busy("follower") and g.last.get("ok") is True
    assert g.last["width"] > 0.07
    truth = peg.truth.truth()
    assert not truth["grasped"] and truth["hand_width_m"] > 0.07


def test_a_grasp_that_does_not_settle_where_asked_ends_the_program_in_gripper_not_done() -> None:
    """A grasp that must settle at 70 ± 1 mm, from the open hand (80 mm) holding the peg: the fingers
    stop on the peg, far inside 70 mm. franky-sim answers the grasp as failed, as a real hand would,
    and libfranka raises. Before, the program read the failed grasp as a finished one and went on to
    'done' as if the part were held as asked. (Its own session: the module's arm has been left
    unread by the test above, and would start with a backlog.)"""
    from dataclasses import replace

    setup = build_peg_cell({"robot": "franky-sim", "host": "auto"})
    try:
        g = setup.gripper
        g.config = replace(g.config, grasp_width=0.07, epsilon=0.001)
        res, fault = run_program(parse_program(GRASP), setup.cell(), 10.0)
        healthy = setup.robot.health.ok()
    finally:
        setup.close()
    assert not res.success and res.final_state == "failed", res.trace
    reason = res.trace[-1]["reason"]
    assert fault == "gripper" and reason.startswith("gripper: gripper 'follower': Franka Hand at "), reason
    assert "grasp" in reason and "error" in g.last and res.trace[-1]["t"] < 8.0  # not the state's timeout
    assert healthy  # the arm's link is fine: only the hand failed


def test_unreachable_host_is_one_line_within_10_s() -> None:
    host = free_loopback_host(2, 64)  # nothing listens on libfranka's ports there
    t0 = time.monotonic()
    with pytest.raises(LinkFailure) as e:
        FrankaRobot(host, tuple(f"fr3_joint{i}" for i in range(1, 8)), FrankaConfig(realtime="ignore"))
    assert time.monotonic() - t0 < 10.0
    assert "\n" not in str(e.value) and host in str(e.value)


def test_killing_the_server_mid_run_is_communication_within_1_s() -> None:
    setup = build_peg_cell({"robot": "franky-sim", "host": "auto"})
    pid = setup.server.pid
    io_proc = setup.robot._proc
    try:
        cell = setup.cell()
        killed: list[float] = []

        def kill(info) -> None:
            if info.t > 0.3 and not killed:
                setup.server.kill()
                killed.append(time.monotonic())

        res, fault = run_program(load_program(ROOT / "examples" / "plunger_insertion.task"), cell, 10.0, kill)
        t_end = time.monotonic()
        assert killed and fault == "communication"
        assert t_end - killed[0] < 1.0
        assert res.final_state == "failed" and not res.success
        assert res.trace[-1]["reason"].startswith("communication")
    finally:
        setup.close()
    assert _no_process_left(pid) and io_proc.poll() is not None


@pytest.mark.franky_e2e
def test_peg_insertion_with_the_shipped_program() -> None:
    """examples/plunger_insertion.task on the FR3 through libfranka: the peg is in (truth from the
    simulator), the wrench estimated from tau_J; the driver's figures are printed for the report."""
    with build_peg_cell({"robot": "franky-sim", "host": "auto"}) as setup:
        cell = setup.cell()
        res, fault = run_program(load_program(ROOT / "examples" / "plunger_insertion.task"), cell, 20.0)
        truth = setup.truth.truth()
        setup.robot.close()
        stats = setup.robot.stats()
    print("\nfranky-sim insertion:", res.final_state, [e["state"] for e in res.trace])
    print("truth:", {k: truth[k] for k in ("inserted", "depth_at_release_mm", "peak_force_N", "lateral_offset_mm")})
    print("driver:", stats.to_dict())
    assert res.success and not fault, res.trace
    assert truth["inserted"] and truth["depth_at_release_mm"] > 36.0
    assert stats.ticks > 2000 and not stats.fault


def test_sigterm_to_the_example_closes_the_driver_and_says_so(tmp_path: Path) -> None:
    """SIGTERM ended the example with rc -15, no message and no failure state. Now it is handled as
    Ctrl-C: the driver is closed on the way out (it brakes the arm) and franky-sim stops."""
    import signal
    import sys

    proc = subprocess.Popen([sys.executable, str(ROOT / "examples" / "franka_peg_in_hole.py")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                            start_new_session=True)
    try:
        time.sleep(7.0)  # franky-sim up (about 3 s), the program running (about 9 s of wall time here)
        proc.send_signal(signal.SIGTERM)
        _out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1].startswith("forceskills: interrupted or terminated"), err
    assert "Traceback" not in err
    time.sleep(2.0)
    left = subprocess.run(["pgrep", "-s", str(proc.pid)], capture_output=True, text=True).stdout.split()
    assert not left, left  # franky-sim, the I/O loop and the hand's process ended
