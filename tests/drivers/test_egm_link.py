"""The EGM driver against the fake YuMi controller over 127.0.0.1: lockstep runs of the reactive controller
equal the direct run, loss, outage, session restart, bad datagrams, torques, side channel, traps.

Every test binds ports chosen by the OS, bounds its ticks, and closes the fake and the driver."""

from __future__ import annotations

import contextlib
import json
import math
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("google.protobuf")

from forceskills.control import AxisCommand, Mode, ReactiveForceController
from forceskills.drivers.abb_egm import DifferencedVelocity, EgmConfig, EgmYuMi, SideChannelClient
from forceskills.drivers.abb_egm.config import ROBOT_PERIOD
from forceskills.drivers.abb_egm.fake import FakeConfig, FakeYuMi, FaultPlan, KinematicYuMi
from forceskills.hal import LinkFailure
from forceskills.robots import load_robot
from forceskills.runtime.cell import Cell
from forceskills.runtime.feedback import CommandFeedback
from forceskills.runtime.wrench_source import NoWrench
from forceskills.tasks.pose import PoseTask

ROBOT = load_robot("yumi")
Q0 = np.array([-0.5, -1.2, 1.0, 0.3, 0.0, 0.8, 0.0, 0.5, -1.2, -1.0, 0.3, 0.0, 0.8, 0.0])
#: the controller's move: left TCP 4 cm along x, right TCP 3 cm up
MOVE = {"left.x": 0.04, "right.z": 0.03}


def _controller() -> ReactiveForceController:
    tasks = [PoseTask(ROBOT, "tcp_left", name="left"), PoseTask(ROBOT, "tcp_right", name="right")]
    ctrl = ReactiveForceController(ROBOT, tasks, ts=ROBOT_PERIOD)
    ctrl.evaluate_tasks(Q0, np.zeros(14))
    x0 = ctrl.x.copy()
    for axis, d in MOVE.items():
        i = ctrl.axis(axis)
        ctrl.set_command(axis, AxisCommand(Mode.P, float(x0[i] + d)))
    return ctrl


def _run(cell: Cell, ticks: int) -> tuple[np.ndarray, list]:
    qs, healths = [], []
    for _ in range(ticks):
        q, v, mu = cell.read()
        qs.append(np.array(cell.measurement.q))
        healths.append((cell.measurement.health.fault, cell.measurement.health.ok()))
        res = cell.controller.step(q, v, mu)
        cell.write(res.q_next, res.v_next)
    return np.array(qs), healths


@contextlib.contextmanager
def _link(fake_kw: dict | None = None, drv_kw: dict | None = None, plant=None, connect: bool = True):
    """A driver on free ports and a fake (in a thread) sending to them; both closed at the end."""
    drv_kw = dict(drv_kw or {})
    fake_kw = dict(fake_kw or {})
    torque = fake_kw.pop("torque", False)
    if fake_kw.get("clock", "lockstep") == "lockstep":
        # lockstep has no wall clock: the driver's 50 ms timeout and its reply deadline would only measure
        # this machine's load
        drv_kw.setdefault("timeout_s", 5.0)
        drv_kw.setdefault("reply_deadline_s", 5.0)
    cfg = EgmConfig(host="127.0.0.1", ports=(0, 0), torque_port=0 if torque else None,
                    connect_timeout_s=5.0, **drv_kw)
    drv = EgmYuMi(cfg, ROBOT, connect=False)
    fake = None
    try:
        fcfg = FakeConfig(pc_ports=drv.ports, torque_port=drv.torque_port, **{"clock": "lockstep",
                          "lockstep_timeout_s": 0.5, **fake_kw})
        fake = FakeYuMi(plant or KinematicYuMi(Q0), fcfg, ROBOT).start()
        if connect:
            drv.connect()
        yield drv, fake
    finally:
        if fake is not None:
            fake.stop()
        drv.close()
        if fake is not None:
            fake.close()
            fake.join(5.0)


def test_transparent_lockstep_run_through_egm_equals_the_direct_run() -> None:
    """Same controller, same plant: the joint trajectory through UDP equals the one without the network to
    degree/radian round-off (EGM speaks degrees; velocities are position differences on both paths)."""
    ticks = 250
    direct = Cell(DifferencedVelocity(KinematicYuMi(Q0)), _controller(), NoWrench(12))
    q_direct, _ = _run(direct, ticks)
    with _link({"mode": "transparent"}, {"pair_wait_s": 0.5}) as (drv, fake):
        q_net, health = _run(Cell(drv, _controller(), NoWrench(12)), ticks)
        stats = drv.stats()
    assert all(ok for _, ok in health), ([(i, h) for i, h in enumerate(health) if not h[1]][:3], stats["detail"])
    moved = np.abs(q_direct[-1] - q_direct[0]).max()
    assert moved > 0.02  # the arms really moved
    err = np.abs(q_net - q_direct).max()
    assert err < 1e-9, f"through EGM differs from the direct run by {err:.3g} rad"
    assert stats["left"]["gaps"] == 0 and stats["right"]["answered"] >= ticks
    assert fake.stats()["lockstep_timeouts"] == 0


def test_transparent_lockstep_with_command_feedback_equals_the_direct_run() -> None:
    ticks = 150
    direct = Cell(DifferencedVelocity(KinematicYuMi(Q0)), _controller(), NoWrench(12), CommandFeedback("command"))
    q_direct, _ = _run(direct, ticks)
    with _link({"mode": "transparent"}, {"pair_wait_s": 0.5}) as (drv, _fake):
        q_net, _ = _run(Cell(drv, _controller(), NoWrench(12), CommandFeedback("command")), ticks)
    assert np.abs(q_net - q_direct).max() < 1e-9


def test_torques_arrive_aligned_to_their_egm_sample() -> None:
    """The torque stream (float32 on the wire) carries the plant's inverse-dynamics torques of each tick."""
    ticks = 120
    direct = DifferencedVelocity(KinematicYuMi(Q0))
    ctrl_d = _controller()
    taus_d = []
    for _ in range(ticks):
        m = direct.read()
        taus_d.append(np.array(m.tau))
        r = ctrl_d.step(m.q, m.v, np.full(ctrl_d.m, np.nan))
        direct.write(r.q_next, r.v_next)
    with _link({"mode": "transparent", "torque": True}, {"pair_wait_s": 0.5, "torque_clock": "egm",
                                                          "torque_wait_s": 0.2}) as (drv, _fake):
        ctrl = _controller()
        taus = []
        for _ in range(ticks):
            m = drv.read()
            taus.append(np.array(m.tau))
            r = ctrl.step(m.q, m.v, np.full(ctrl.m, np.nan))
            drv.write(r.q_next, r.v_next)
    taus, taus_d = np.array(taus), np.array(taus_d)
    assert np.abs(taus_d).max() > 1.0  # gravity torques are there
    np.testing.assert_allclose(taus, taus_d, rtol=2e-6, atol=1e-5)


def test_one_percent_loss_each_way_keeps_working_with_the_robot_side_law() -> None:
    ticks = 600
    with _link({"mode": "law", "faults": FaultPlan(seed=3, loss_to_pc=0.01, loss_to_robot=0.01)}) as (drv, fake):
        cell = Cell(drv, _controller(), NoWrench(12))
        _q, health = _run(cell, ticks)
        stats, fstats = drv.stats(), fake.stats()
        cell.controller.evaluate_tasks(cell.measurement.q, np.zeros(14))
        x = cell.controller.x.copy()
    assert all(ok for _, ok in health), stats["detail"]
    lost_to_pc = stats["left"]["gaps"] + stats["right"]["gaps"]
    dropped = fstats["left"]["replies_dropped"] + fstats["right"]["replies_dropped"]
    assert lost_to_pc > 0 and dropped > 0  # the faults really happened
    ctrl = _controller()
    for axis in MOVE:
        i = ctrl.axis(axis)
        assert abs(x[i] - _target(axis)) < 2e-3
    assert fstats["left"]["nonfinite_received"] == fstats["right"]["nonfinite_received"] == 0


def _target(axis: str) -> float:
    ctrl = _controller()
    ctrl.evaluate_tasks(Q0, np.zeros(14))
    return float(ctrl.x[ctrl.axis(axis)] + MOVE[axis])


def test_twenty_tick_outage_ends_in_communication_and_holds_with_nothing_non_finite() -> None:
    start, n = 100, 20
    with _link({"mode": "transparent", "record": True, "faults": FaultPlan(outages=((start, n),))},
               {"pair_wait_s": 0.5}) as (drv, fake):
        cell = Cell(drv, _controller(), NoWrench(12))
        _q, health = _run(cell, 200)
        fstats = fake.stats()
        fault_tick = drv.fault_tick
        q_log = np.array(fake.q_log)
    faults = [f for f, _ in health]
    assert faults[-1] == "communication"
    first = faults.index("communication")
    # the read that gets the first datagram after the outage sees 20 missed ticks in a row (read k is tick
    # k + 1: connect() answered tick 0)
    assert first == start - 1
    assert fault_tick is not None
    # after the fault every reply is the hold: the robot stays where it was when the link came back
    after = q_log[start + n:]
    assert after.size and np.abs(after - after[0]).max() < 1e-12
    assert fstats["left"]["nonfinite_received"] == fstats["right"]["nonfinite_received"] == 0


def test_realtime_outage_trips_the_timeout() -> None:
    """Real time: 20 ticks (80 ms) without datagrams exceed the 50 ms timeout inside read()."""
    # the miss budget is opened wide so that only the timeout can trip (this machine's load would otherwise
    # decide the outcome; timing is measured in drivers/abb_egm/bench.py, not asserted here)
    with _link({"mode": "transparent", "clock": "realtime", "faults": FaultPlan(outages=((150, 20),))},
               {"max_misses_per_100": 100, "max_consecutive_misses": 10_000}) as (drv, _f):
        faults = []
        for _ in range(230):
            m = drv.read()
            faults.append(m.health.fault)
            drv.write(m.q, np.zeros(14))
            if m.health.fault:
                break
        timeouts, detail = drv.timeouts, drv.health.detail
    assert faults[-1] == "communication" and timeouts == 1 and "no EGM datagram for 50 ms" in detail
    assert len(faults) >= 140  # not before the outage


def test_session_restart_resynchronises_before_any_motion() -> None:
    """Motors off, RAPID stopped, silence, then a new session (seqno 0, new source port) with the robot jogged
    by 0.05 rad: the driver faults, answers only holds at the *new* measured position (no jump back to the
    old command), and a new program starts from there after clear_fault()."""
    jog = 0.05
    plan = FaultPlan(restarts=((80, 10),), jog_on_restart=jog)
    with _link({"mode": "transparent", "record": True, "faults": plan}, {"pair_wait_s": 0.5}) as (drv, fake):
        cell = Cell(drv, _controller(), NoWrench(12))
        _q, health = _run(cell, 130)
        faults = [f for f, _ in health]
        assert "motors_off" in faults
        q_log = np.array(fake.q_log)
        i_new = 80 + 3 + 10 + 1  # the first tick of the new session
        # the jogged position is held from the new session on: nothing pulls it back
        assert np.allclose(q_log[i_new] - q_log[i_new - 2], jog, atol=1e-12)
        assert np.abs(q_log[i_new:] - q_log[i_new]).max() < 1e-12
        assert drv.stats()["left"]["restarts"] == 1 and fake.stats()["left"]["sessions"] == 2
        # a new program from the measured state moves smoothly
        assert drv.clear_fault()
        ctrl = _controller()
        cell2 = Cell(drv, ctrl, NoWrench(12))
        q2, health2 = _run(cell2, 40)
    assert all(ok for _, ok in health2)
    assert np.abs(np.diff(q2, axis=0)).max() < 0.01


def test_garbage_nan_duplicates_reordering_and_corruption_are_dropped_and_counted() -> None:
    plan = FaultPlan(seed=5, garbage=(40, 90), nan_feedback=(60,), duplicate=0.05, reorder=0.02, corrupt=0.01)
    # every dropped datagram is a missed tick: this many faults need a looser miss budget than the default 10
    with _link({"mode": "transparent", "faults": plan}, {"max_misses_per_100": 30}) as (drv, fake):
        cell = Cell(drv, _controller(), NoWrench(12))
        _q, health = _run(cell, 300)
        st, fst = drv.stats(), fake.stats()
    assert all(ok for _, ok in health), st["detail"]
    # a datagram the PC does not answer is either decoded and counted, or superseded in the queue by the next
    # tick's before the PC read it (the fake settles a few ms after it; a loaded machine can be slower)
    left, right = st["left"], st["right"]
    assert left["bad"]["undecodable"] >= 1 and left["bad"]["undecodable"] + left["superseded"] >= 2
    assert right["bad"]["wrong type"] >= 1 and right["bad"]["wrong type"] + right["superseded"] >= 2
    assert left["bad"]["non-finite feedback"] + left["superseded"] >= 1
    assert st["left"]["stale"] + st["right"]["stale"] + st["left"]["superseded"] + st["right"]["superseded"] > 0
    assert fst["lockstep_timeouts"] == 0
    assert fst["left"]["nonfinite_received"] == fst["right"]["nonfinite_received"] == 0


def test_a_non_finite_reference_is_never_sent() -> None:
    with _link({"mode": "transparent", "record": True}) as (drv, fake):
        m = drv.read()
        q = m.q.copy()
        bad = q.copy()
        bad[3] = math.nan
        drv.write(bad, np.zeros(14))
        for _ in range(5):
            m = drv.read()
            drv.write(m.q + 0.01, np.ones(14))  # ignored: the fault holds
        assert drv.health.fault == "nonfinite_reference"
        fst = fake.stats()
        q_log = np.array(fake.q_log)
    assert fst["left"]["nonfinite_received"] == fst["right"]["nonfinite_received"] == 0
    assert np.abs(q_log[-1] - q).max() < 1e-12


def test_speeds_and_deviations_are_clamped_to_the_robot_limits() -> None:
    with _link({"mode": "transparent", "record": True}, {"max_deviation_rad": 0.01}) as (drv, fake):
        m = drv.read()
        q = m.q.copy()
        drv.write(q + 1.0, np.full(14, 100.0))
        drv.read()
        drv.write(q, np.zeros(14))
        drv.read()
        q_log = np.array(fake.q_log)
        clamped = drv.clamped
    step = q_log[-1] - q
    assert np.allclose(step, 0.01) or np.all(step <= 0.01 + 1e-12)
    assert clamped >= 1


def test_side_channel_grippers_and_poses() -> None:
    plant = KinematicYuMi(Q0, poses={"hole": {"right.x": 0.4, "right.y": -0.2}}, gripper_ticks=10)
    with _link({"mode": "transparent", "side_port": 0}, plant=plant) as (drv, fake):
        side = SideChannelClient("127.0.0.1", fake.side_port)
        try:
            assert side.named_pose("hole") == {"right.x": 0.4, "right.y": -0.2}
            assert side.named_pose("nowhere") is None
            side.set_gripper("left", True)
            busy = []
            for _ in range(15):
                m = drv.read()
                busy.append(side.gripper_busy("left"))
                drv.write(m.q, np.zeros(14))
            with pytest.raises(LinkFailure, match="no gripper"):
                side.set_gripper("middle", True)
        finally:
            side.close()
    assert busy[0] and not busy[-1]
    assert plant.grippers.closed["left"] and plant.grippers.commands == [("left", True)]


def test_the_fake_applies_gripper_commands_in_the_clients_order() -> None:
    """A copy of an old 'close' that the network delivers after the 'open' that replaced it is
    acknowledged and not applied: the gripper stays open, as the program believes."""
    plant = KinematicYuMi(Q0, gripper_ticks=2)
    with _link({"mode": "transparent", "side_port": 0}, plant=plant) as (drv, fake):
        side = SideChannelClient("127.0.0.1", fake.side_port, poll_wait_s=0.2)
        late = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            side.set_gripper("left", True)
            old_id = side._id
            side.set_gripper("left", False)
            late.bind(("127.0.0.1", 0))
            late.settimeout(2.0)
            late.sendto(json.dumps({"id": old_id, "op": "set_gripper", "name": "left", "closed": True,
                                    "session": side.session}).encode(), ("127.0.0.1", fake.side_port))
            reply = json.loads(late.recvfrom(8192)[0])
        finally:
            late.close()
            side.close()
        stats = fake.stats()
    assert reply == {"ok": True, "stale": True, "id": old_id}
    assert plant.grippers.closed["left"] is False
    assert plant.grippers.commands == [("left", True), ("left", False)]
    assert stats["gripper_commands_stale"] == 1


def test_no_robot_is_a_one_line_link_failure() -> None:
    cfg = EgmConfig(host="127.0.0.1", ports=(0, 0), connect_timeout_s=0.2)
    t = time.monotonic()
    with pytest.raises(LinkFailure, match="no EGM datagram from the YuMi") as exc:
        EgmYuMi(cfg, ROBOT)
    assert "\n" not in str(exc.value) and time.monotonic() - t < 2.0


def test_a_robot_holding_still_keeps_its_session_only_with_a_long_cond_time() -> None:
    """The convergence trap: with ABB's default \\CondTime (1 s) a robot that holds still inside the 0.5°
    band ends its session; with the template's setting it keeps it."""
    hold_ticks = int(1.3 / ROBOT_PERIOD)
    for cond_time, expect in ((1.0, "egm_stopped"), (1.0e6, "")):
        with _link({"mode": "law", "cond_time_s": cond_time}) as (drv, fake):
            for _ in range(hold_ticks):
                m = drv.read()
                drv.write(m.q, np.zeros(14))
            assert drv.health.fault == expect
            if expect:
                assert fake.stats()["left"]["ended_by"] == "convergence"


def test_replies_lost_beyond_comm_timeout_end_the_session() -> None:
    """Replies that stop reaching the robot are invisible to the PC until the robot's \\CommTimeout ends the
    EGM session (MCI state STOPPED): then the driver faults."""
    plan = FaultPlan(bursts_to_robot=((50, 100),))
    with _link({"mode": "transparent", "comm_timeout_s": 0.2, "faults": plan}) as (drv, fake):
        faults = []
        for _ in range(160):
            m = drv.read()
            faults.append(m.health.fault)
            drv.write(m.q, np.zeros(14))
        ended = fake.stats()["left"]["ended_by"]
    assert ended == "comm_timeout"
    first = next(i for i, f in enumerate(faults) if f)
    assert faults[first] == "egm_stopped" and first > 50 + int(0.2 / ROBOT_PERIOD) - 2


def test_egm_fake_cli_realtime_with_the_robot_side_law(tmp_path) -> None:
    """The fake as its own process (``python -m ...cli``), real time, robot-side law with lag: the controller
    reaches its targets through the driver; the fake's counters are written at the end."""
    # a loaded 2-core machine misses more than 10 % of the 4 ms windows at times: the miss budget is opened
    # wide, this test is about the real-time path working (timing figures: drivers/abb_egm/bench.py)
    drv = EgmYuMi(EgmConfig(host="127.0.0.1", ports=(0, 0), connect_timeout_s=20.0, max_misses_per_100=80,
                            max_consecutive_misses=60), ROBOT, connect=False)
    stats_file = tmp_path / "fake.json"
    cmd = [sys.executable, "-m", "forceskills.drivers.abb_egm.cli", "--ports", str(drv.ports[0]),
           str(drv.ports[1]), "--duration", "8", "--stats", str(stats_file),
           "--q0", *[f"{math.degrees(x):.12f}" for x in Q0]]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        ctrl = _controller()  # everything built before the link is up: the robot does not wait
        drv.connect()
        # a position-controlled robot with lag: the controller integrates from its own command
        cell = Cell(drv, ctrl, NoWrench(12), CommandFeedback("command"))
        _q, health = _run(cell, int(1.5 / ROBOT_PERIOD))
        cell.controller.evaluate_tasks(cell.measurement.q, np.zeros(14))
        x = cell.controller.x.copy()
        st = drv.stats()
    finally:
        drv.close()
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
    assert proc.returncode == 0, proc.stderr.read().decode() if proc.stderr else ""
    if proc.stderr:
        proc.stderr.close()
    faults = {f for f, _ in health}
    assert faults == {""}, st["detail"]
    ctrl = _controller()
    for axis in MOVE:
        assert abs(x[ctrl.axis(axis)] - _target(axis)) < 3e-3
    fst = json.loads(stats_file.read_text())
    assert fst["left"]["nonfinite_received"] == 0 and fst["left"]["replies"] > 300


def test_sensorless_wrench_runs_on_the_streamed_torques_as_on_the_direct_ones() -> None:
    """The momentum observer (42)-(44) on Measurement.tau from the torque stream gives the residual and µ of
    the direct run (float32 torques on the wire)."""
    from forceskills.estimation import MomentumObserver, WrenchBlock, WrenchEstimator
    from forceskills.estimation.sources import SensorlessWrench

    def wrench(ctrl):
        blocks = [WrenchBlock(tuple(range(6)), tuple(range(7))), WrenchBlock(tuple(range(6, 12)), tuple(range(7, 14)))]
        return SensorlessWrench(ctrl.stack, MomentumObserver(ROBOT, gain=50.0), WrenchEstimator(12, 14, blocks),
                                ctrl.ts)

    def run(cell, ticks):
        rs, mus = [], []
        for _ in range(ticks):
            q, v, mu = cell.read()
            assert cell.measurement.tau is not None
            rs.append(np.array(cell.wrench.residual))
            mus.append(np.array(mu))
            res = cell.controller.step(q, v, np.full(12, np.nan))  # µ observed, not fed back
            cell.write(res.q_next, res.v_next)
        return np.array(rs), np.array(mus)

    ticks = 150
    c1 = _controller()
    r_d, mu_d = run(Cell(DifferencedVelocity(KinematicYuMi(Q0)), c1, wrench(c1)), ticks)
    with _link({"mode": "transparent", "torque": True}, {"pair_wait_s": 0.5, "torque_clock": "egm",
                                                          "torque_wait_s": 0.2}) as (drv, _fake):
        c2 = _controller()
        r_n, mu_n = run(Cell(drv, c2, wrench(c2)), ticks)
    assert np.isfinite(r_n).all() and np.isfinite(mu_n).all()
    np.testing.assert_allclose(r_n, r_d, atol=1e-4)
    np.testing.assert_allclose(mu_n, mu_d, atol=1e-3)


@pytest.mark.parametrize("faults", [{"silent_left": ((100, 150),)}, {"nan_feedback": tuple(range(100, 250))}])
def test_one_arm_silent_while_the_other_goes_on_is_a_communication_fault(faults: dict) -> None:
    """Real time: the left arm sends nothing (or only NaN feedback) from tick 100 while the right arm goes on.
    read() returned on the right arm's samples and the left arm's last q and v were reported for ever
    (a full run passed while the left arm's robot-side session timed out). Now: the left arm is named
    within the 50 ms timeout, and every reply after it is the hold."""
    with _link({"mode": "transparent", "clock": "realtime", "record": True, "faults": FaultPlan(**faults)},
               {"max_misses_per_100": 100, "max_consecutive_misses": 10_000}) as (drv, fake):
        faults_seen, k_fault = [], None
        for k in range(240):
            m = drv.read()
            faults_seen.append(m.health.fault)
            drv.write(m.q, np.zeros(14))
            if m.health.fault and k_fault is None:
                k_fault = k
        detail = drv.health.detail
    assert k_fault is not None and drv.health.fault == "communication" and "left arm" in detail, detail
    assert 100 <= k_fault <= 100 + 60  # 50 ms = 12.4 ticks; a loaded machine reads late
    assert not drv.health.connected


def test_close_answers_the_next_datagram_with_a_hold() -> None:
    """After read-write-close the robot kept the last reference with its speed until its CommTimeout:
    close() answered only a datagram already queued."""
    with _link({"mode": "transparent", "clock": "realtime", "record": True}) as (drv, fake):
        for _ in range(20):
            m = drv.read()
            drv.write(m.q, np.full(14, 0.1))
        drv.close()
        time.sleep(0.05)
        st = fake.stats()
    assert st["left"]["last_ref_speed"] == 0.0 and st["right"]["last_ref_speed"] == 0.0, st


def test_a_position_measured_beyond_the_range_is_held_not_pulled_across_it() -> None:
    """The model's range and the robot's measured position disagree by more than max_deviation_rad: the
    clamp's interval was empty (lo > hi) and np.clip gave hi: a hold became a 0.2 rad step."""
    q0 = Q0.copy()
    q0[1] = ROBOT.q_max[1] + 0.2
    with _link({"mode": "transparent", "record": True}, plant=KinematicYuMi(q0)) as (drv, fake):
        m = drv.read()
        drv.write(m.q.copy(), np.zeros(14))
        drv.read()
        q_log = np.array(fake.q_log)
    assert abs(q_log[-1][1] - q0[1]) < 1e-9


def test_a_port_in_use_is_a_one_line_link_failure() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        with pytest.raises(LinkFailure, match="Address already in use|cannot listen"):
            EgmYuMi(EgmConfig(host="127.0.0.1", ports=(port, 0)), ROBOT, connect=False)


def test_a_session_restart_before_the_first_command_is_a_resync() -> None:
    """docs/egm.md: before the first command a new EGM session is a resync; it was a session_restart fault
    whenever connect() had returned."""
    plan = FaultPlan(restarts=((20, 5),))
    with _link({"mode": "transparent", "clock": "realtime", "faults": plan}) as (drv, fake):
        drv.hold(0.3)  # about 75 ticks answered with holds: the restart at tick 20 comes and goes
        m = drv.read()
        fault, restarts = m.health.fault, drv.stats()["left"]["restarts"]
    assert restarts == 1 and fault == "", fault
