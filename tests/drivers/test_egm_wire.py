"""EGM on the wire: the project's messages against abb-robot-client's generated classes, the 7th-axis map,
the torque datagrams, sequence supervision, velocity estimation (no sockets)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forceskills.drivers.abb_egm import proto
from forceskills.drivers.abb_egm import torque_stream as tq
from forceskills.drivers.abb_egm.codec import (
    BadDatagram,
    RobotSample,
    SensorReference,
    chain_from_egm,
    decode_robot,
    decode_sensor,
    egm_from_chain,
    encode_robot,
    encode_sensor,
)
from forceskills.drivers.abb_egm.supervision import LinkSupervisor, Verdict
from forceskills.drivers.abb_egm.velocity import VelocityFromPositions

egm_pb2 = pytest.importorskip("abb_robot_client._egm_protobuf.egm_pb2")

FINITE = st.floats(-3.0, 3.0, allow_nan=False)
Q7 = st.lists(FINITE, min_size=7, max_size=7).map(np.array)


def test_descriptor_matches_abb_robot_client_field_for_field() -> None:
    from google.protobuf import descriptor_pb2

    theirs = descriptor_pb2.FileDescriptorProto()
    egm_pb2.DESCRIPTOR.CopyToProto(theirs)
    ours = proto.file_descriptor_proto()
    for d in (theirs, ours):
        d.ClearField("name")
        d.ClearField("syntax")
    assert ours.SerializeToString(deterministic=True) == theirs.SerializeToString(deterministic=True)


def test_measured_force_variant_is_robotware_6_v11() -> None:
    f = proto.EgmMeasuredForce.DESCRIPTOR.fields_by_name
    assert (f["fcActive"].number, f["force"].number) == (1, 2)


@settings(max_examples=40, deadline=None)
@given(q=Q7, v=Q7, seq=st.integers(0, 2**32 - 1), tm=st.integers(0, 2**40))
def test_sensor_message_ours_to_theirs(q: np.ndarray, v: np.ndarray, seq: int, tm: int) -> None:
    data = encode_sensor(proto.EgmSensor(), seq, tm, q, v)
    m = egm_pb2.EgmSensor()
    m.ParseFromString(data)
    assert m.header.seqno == seq and m.header.tm == tm % 2**32
    assert m.header.mtype == egm_pb2.EgmHeader.MessageType.Value("MSGTYPE_CORRECTION")
    deg = np.degrees(q)
    assert list(m.planned.joints.joints) == pytest.approx([deg[0], deg[1], deg[3], deg[4], deg[5], deg[6]],
                                                          rel=1e-15, abs=1e-12)
    assert list(m.planned.externalJoints.joints) == pytest.approx([deg[2]], rel=1e-15, abs=1e-12)
    dv = np.degrees(v)
    assert list(m.speedRef.joints.joints) == pytest.approx([dv[0], dv[1], dv[3], dv[4], dv[5], dv[6]],
                                                           rel=1e-15, abs=1e-12)
    assert list(m.speedRef.externalJoints.joints) == pytest.approx([dv[2]], rel=1e-15, abs=1e-12)
    # and back through our decoder
    ref = SensorReference()
    decode_sensor(proto.EgmSensor(), m.SerializeToString(), ref)
    np.testing.assert_allclose(ref.q, q, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(ref.v, v, rtol=1e-14, atol=1e-14)


@settings(max_examples=40, deadline=None)
@given(q=Q7, seq=st.integers(0, 2**32 - 1), sec=st.integers(0, 2**40), usec=st.integers(0, 999_999))
def test_robot_message_theirs_to_ours(q: np.ndarray, seq: int, sec: int, usec: int) -> None:
    m = egm_pb2.EgmRobot()
    m.header.seqno = seq
    m.header.tm = 1234
    m.header.mtype = egm_pb2.EgmHeader.MessageType.Value("MSGTYPE_DATA")
    deg = np.degrees(q)
    m.feedBack.joints.joints.extend([deg[0], deg[1], deg[3], deg[4], deg[5], deg[6]])
    m.feedBack.externalJoints.joints.append(deg[2])
    m.feedBack.time.sec = sec
    m.feedBack.time.usec = usec
    m.motorState.state = egm_pb2.EgmMotorState.MotorStateType.Value("MOTORS_ON")
    m.mciState.state = egm_pb2.EgmMCIState.MCIStateType.Value("MCI_RUNNING")
    m.rapidExecState.state = egm_pb2.EgmRapidCtrlExecState.RapidCtrlExecStateType.Value("RAPID_RUNNING")
    m.measuredForce.fcActive = False
    m.measuredForce.force.extend([1.0, 2.0])
    m.moveIndex = 3
    out = RobotSample()
    decode_robot(proto.EgmRobot(), m.SerializeToString(), out)
    np.testing.assert_allclose(out.q, q, rtol=1e-14, atol=1e-14)
    assert out.seqno == seq and out.time_us == sec * 1_000_000 + usec
    assert out.motors_on and out.mci_state == proto.MCI_RUNNING and out.rapid_state == proto.RAPID_RUNNING


def test_robot_message_ours_to_theirs_is_what_abb_robot_client_reads() -> None:
    q = np.radians([10.0, -20.0, 30.0, -40.0, 50.0, -60.0, 70.0])
    data = encode_robot(proto.EgmRobot(), 41, 5_000_123, q, planned=q, motors_on=False,
                        mci_state=proto.MCI_STOPPED, rapid_state=proto.RAPID_STOPPED)
    m = egm_pb2.EgmRobot()
    m.ParseFromString(data)
    # abb-robot-client's own view: joints are ABB axes 1-6, the 7th axis in externalJoints
    assert list(m.feedBack.joints.joints) == pytest.approx([10.0, -20.0, -40.0, 50.0, -60.0, 70.0])
    assert list(m.feedBack.externalJoints.joints) == pytest.approx([30.0])
    assert (m.feedBack.time.sec, m.feedBack.time.usec, m.header.tm) == (5, 123, 5000)
    assert m.motorState.state == egm_pb2.EgmMotorState.MotorStateType.Value("MOTORS_OFF")
    assert m.rapidExecState.state == egm_pb2.EgmRapidCtrlExecState.RapidCtrlExecStateType.Value("RAPID_STOPPED")


def test_seventh_axis_is_the_third_chain_joint() -> None:
    joints, ext = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0], [7.0]
    out = np.zeros(7)
    chain_from_egm(joints, ext, out)
    assert list(np.degrees(out).round(12)) == [1.0, 2.0, 7.0, 3.0, 4.0, 5.0, 6.0]
    j, e = egm_from_chain(out)
    assert np.allclose(j, joints) and np.allclose(e, ext)


def test_non_finite_reference_is_never_serialised() -> None:
    q = np.zeros(7)
    q[4] = math.nan
    with pytest.raises(ValueError):
        encode_sensor(proto.EgmSensor(), 1, 1, q, np.zeros(7))
    with pytest.raises(ValueError):
        encode_sensor(proto.EgmSensor(), 1, 1, np.zeros(7), np.full(7, math.inf))


@pytest.mark.parametrize("data, why", [
    (b"\x00\x01\x02", "undecodable"),
    (b"", "wrong type"),  # an empty message has no header
])
def test_bad_robot_datagrams_are_refused(data: bytes, why: str) -> None:
    with pytest.raises(BadDatagram, match=why):
        decode_robot(proto.EgmRobot(), data, RobotSample())


def test_wrong_type_and_nan_feedback_are_refused() -> None:
    sensor = encode_sensor(proto.EgmSensor(), 1, 1, np.zeros(7), np.zeros(7))
    with pytest.raises(BadDatagram, match="wrong type"):
        decode_robot(proto.EgmRobot(), sensor, RobotSample())
    q = np.zeros(7)
    q[2] = math.nan
    with pytest.raises(BadDatagram, match="non-finite"):
        decode_robot(proto.EgmRobot(), encode_robot(proto.EgmRobot(), 1, 0, q), RobotSample())
    q[2] = 1e306  # finite, but no joint turns that far: its velocity was inf, its reply clamped to q_max
    with pytest.raises(BadDatagram, match="implausible"):
        decode_robot(proto.EgmRobot(), encode_robot(proto.EgmRobot(), 1, 0, q), RobotSample())
    six = egm_pb2.EgmRobot()
    six.header.mtype = 2
    six.feedBack.joints.joints.extend([0.0] * 6)  # a 6-axis robot: no 7th axis
    with pytest.raises(BadDatagram, match="7-axis"):
        decode_robot(proto.EgmRobot(), six.SerializeToString(), RobotSample())


# ----------------------------------------------------------------------------- torque datagrams
@settings(max_examples=30, deadline=None)
@given(tau=st.lists(st.floats(-50, 50, width=32), min_size=7, max_size=7), seq=st.integers(0, 2**32 - 1),
       t=st.integers(0, 2**40))
def test_torque_datagram_round_trip(tau: list[float], seq: int, t: int) -> None:
    data = tq.encode("right", seq, t, np.array(tau))
    assert len(data) == tq.SIZE == 48
    arm, s, t32, axes = tq.decode(data)
    assert (arm, s, t32) == (2, seq, t % 2**32)
    chain = np.zeros(7)
    for a in range(7):
        chain[(0, 1, 3, 4, 5, 6, 2)[a]] = axes[a]
    assert list(chain) == pytest.approx(tau, rel=1e-6, abs=1e-6)  # float32 on the wire


def test_torque_datagram_rejects_garbage() -> None:
    good = tq.encode("left", 1, 1, np.zeros(7))
    assert tq.decode(good[:-1]) is None
    assert tq.decode(b"XXXX" + good[4:]) is None
    nan = bytearray(good)
    nan[16:20] = b"\x7f\xc0\x00\x00"  # a float32 NaN
    assert tq.decode(bytes(nan)) is None


def test_torque_alignment_interpolates_at_egm_time_with_an_estimated_clock_offset() -> None:
    """Sender clock = EGM clock + 7.3 s; both streams arrive with jitter; the minimum offsets recover the
    shift, and the torque at an EGM sample time is the linear interpolation between its neighbours."""
    rng = np.random.default_rng(1)
    al = tq.TorqueAligner("estimate")
    shift_us = 7_300_000
    t_egm0 = 1_000_000
    for k in range(200):
        t = t_egm0 + 4032 * k
        base_rx_ns = (t + 50_000_000) * 1000  # PC clock = EGM clock + 50 s
        al.egm_sample(t, base_rx_ns + int(rng.uniform(100, 400) * 1000))
        if k % 2 == 0:  # torques at half the EGM rate
            tau = tuple(float(k + a) for a in range(7))
            al.push((t + shift_us) % 2**32, tau, base_rx_ns + int(rng.uniform(100, 400) * 1000))
    out = np.zeros(7)
    t_query = t_egm0 + 4032 * 197  # between samples 196 and 198
    age = al.at(t_query, out)
    assert age == 0.0
    # the offset error is the difference of the two minimum jitters (< 0.3 ms here): compare loosely
    expected = np.array([197.0 + a for a in (0, 1, 6, 2, 3, 4, 5)])  # samples 196 and 198 hold 196+a, 198+a
    np.testing.assert_allclose(out, expected, atol=0.1)
    # past the newest sample: the newest, with its age
    age = al.at(t_egm0 + 4032 * 210, out)
    assert age == pytest.approx(4032 * 12, abs=400)


def test_torque_alignment_with_the_egm_clock_is_exact_and_unwraps() -> None:
    al = tq.TorqueAligner("egm")
    t0 = 1_700_000_000_000_000
    for k in range(5):
        al.egm_sample(t0 + 4032 * k, 0)
        al.push((t0 + 4032 * k) % 2**32, tuple([float(k)] * 7), 0)
    out = np.zeros(7)
    assert al.at(t0 + 4032 * 3, out) == 0.0 and np.all(out == 3.0)
    assert al.at(t0 + 4032 * 3 + 2016, out) == 0.0 and np.allclose(out, 3.5)
    al.push((t0 + 4032 * 2) % 2**32, tuple([9.0] * 7), 0)  # reordered: ignored
    assert al.reordered == 1


@pytest.mark.parametrize("clock", ["egm", "estimate"])
def test_one_torque_datagram_stamped_far_ahead_is_dropped_not_the_stream_after_it(clock: str) -> None:
    """A single stamp 5 s ahead (a corrupted datagram) made every genuine one after it 'reordered': the
    torques froze for 5 s (lockstep: silently, the run passed; a real controller: torque_stream faults
    until the forged offset aged out of the estimate). Now it is held as a candidate and dropped when
    the next datagram continues the stream; a real gap (two datagrams agreeing on it) is taken."""
    al = tq.TorqueAligner(clock)
    t0 = 1_700_000_000_000_000
    out = np.zeros(7)
    for k in range(60):
        t = t0 + 4032 * k
        al.egm_sample(t, (t + 50_000_000) * 1000)
        stamp = t + (5_000_000 if k == 20 else 0)
        al.push(stamp % 2**32, tuple([float(k)] * 7), (t + 50_000_000) * 1000)
    assert al.jumps == 1 and al.reordered == 0 and al.received == 59
    assert al.at(t0 + 4032 * 59, out) == 0.0 and np.all(out == 59.0)
    # a real gap of 1 s: the first datagram after it is held, the second confirms it
    for k in range(60, 63):
        t = t0 + 4032 * k + 1_000_000
        al.egm_sample(t, (t + 50_000_000) * 1000)
        al.push(t % 2**32, tuple([float(k)] * 7), (t + 50_000_000) * 1000)
    assert al.jumps == 2 and al.received == 61
    assert al.at(t0 + 4032 * 62 + 1_000_000, out) == 0.0 and np.all(out == 62.0)


# ----------------------------------------------------------------------------- supervision
def test_supervisor_sequence_classes() -> None:
    s = LinkSupervisor()
    a, b = ("127.0.0.1", 5000), ("127.0.0.1", 5001)
    assert s.classify(10, a) is Verdict.ACCEPT
    s.accept(10, a)
    assert s.classify(10, a) is Verdict.STALE  # duplicate
    assert s.classify(7, a) is Verdict.STALE  # reordered
    assert s.classify(11, b) is Verdict.RESTART  # new source port
    assert s.classify(0, a) is Verdict.RESTART  # seqno reset
    assert s.accept(14, a) == 3 and s.gaps == 3 and s.window_misses == 3 and s.consecutive == 3
    s.answered_tick(late=False)
    assert s.consecutive == 0
    s.accept(40, a)
    assert s.classify(0, a) is Verdict.RESTART  # seqno 0 is a new session (abb_libegm's rule too)
    assert s.classify(3, a) is Verdict.RESTART  # far behind: a new session
    s.accept(2**32 - 1, a)
    assert s.classify(0, a) is Verdict.ACCEPT  # ... except right after 2^32 - 1: the counter wrapped
    assert s.classify(3, a) is Verdict.ACCEPT


def test_supervisor_window_counts_the_last_100_ticks() -> None:
    s = LinkSupervisor()
    for i in range(100):
        s.answered_tick(late=(i % 10 == 0))
    assert s.window_misses == 10 and s.success_rate == pytest.approx(0.9)
    for _ in range(100):
        s.answered_tick(late=False)
    assert s.window_misses == 0 and s.late == 10


def test_supervisor_keeps_the_longest_run_of_misses_over_its_life_and_since_the_window_reset() -> None:
    """The set-up's misses (before the first command resets the window) stay in the life-long maximum but
    not in the one the consecutive-miss limit is held to."""
    s = LinkSupervisor()
    for _ in range(20):  # the program is still being set up: nobody answers
        s.unanswered_tick()
    assert s.max_consecutive == 20 and s.max_consecutive_since_reset == 20
    s.reset_window()  # the first command
    assert s.max_consecutive == 20 and s.max_consecutive_since_reset == 0
    for late in (True, True, False, True, True, True, False):
        s.answered_tick(late=late)
    assert s.max_consecutive == 20 and s.max_consecutive_since_reset == 3 and s.consecutive == 0


def test_velocity_from_positions_uses_the_time_stamps() -> None:
    est = VelocityFromPositions(2, max_step_s=0.05)
    assert np.all(est.update(np.array([0.0, 1.0]), 0.0) == 0.0)
    np.testing.assert_allclose(est.update(np.array([0.004, 1.0]), 0.004), [1.0, 0.0])
    np.testing.assert_allclose(est.update(np.array([0.012, 1.0]), 0.012), [1.0, 0.0])  # a lost sample: 2 periods
    assert np.all(est.update(np.array([5.0, 1.0]), 1.0) == 0.0)  # a session gap: no velocity


# ----------------------------------------------------------------------------- RAPID templates
def test_rapid_templates_ship_and_carry_the_settings_that_keep_a_session() -> None:
    import re
    from importlib import resources

    from forceskills.drivers.abb_egm.config import DEFAULT_PORTS

    rapid = resources.files("forceskills.drivers.abb_egm") / "rapid"
    for side, unit, port in (("L", "ROB_L", DEFAULT_PORTS[0]), ("R", "ROB_R", DEFAULT_PORTS[1])):
        text = (rapid / f"FsEgm{side}.mod").read_text()
        for needed in ("\\Joint", "\\J7:=egm_band", "\\J7", "\\MaxSpeedDeviation:=egm_max_speed_dev",
                       "\\CondTime:=egm_cond_time", "\\CommTimeout:=egm_comm_timeout", "ERR_UDPUC_COMM",
                       f'"{unit}"', str(port)):
            assert needed in text, (side, needed)
        cond = float(re.search(r"egm_cond_time := ([0-9.E+]+);", text).group(1))
        assert cond >= 3600  # a robot holding still keeps its session
    torque = (rapid / "FsTorqueStream.mod").read_text()
    assert "4002" in torque and "\\Network" in torque
    # the template packs at the byte offsets (1-based in RAPID) of torque_stream.FORMAT
    offsets = sorted({int(m) - 1 for m in re.findall(r"PackRawBytes [^,]+, raw, (\d+)", torque)})
    assert offsets == [0, 4, 5, 6, 8, 12, 16, 44]
    assert "17 + 4 * (a - 1)" in torque and tq.FORMAT.size == 48 and tq.FORMAT.format == "!4sBBHII7fI"
    sio = (rapid / "SIO_fragment.cfg").read_text()
    assert all(str(p) in sio for p in DEFAULT_PORTS)


# ----------------------------------------------------------------------------- bad settings
@pytest.mark.parametrize("kwargs", [
    {"ports": (6511, 6511)}, {"ports": (6511, 70000)}, {"torque_port": 6511}, {"timeout_s": 0.0},
    {"period": float("nan")}, {"max_misses_per_100": 101}, {"torque_clock": "gps"}, {"torque_wait_s": -1.0},
    # a NaN pair wait spun read() for ever once an arm went silent; the clamps may be tightened, not opened
    {"pair_wait_s": float("nan")}, {"pair_wait_s": -1.0}, {"pair_wait_s": 1e9}, {"torque_wait_s": float("nan")},
    {"reply_deadline_s": float("nan")}, {"reply_deadline_s": -1.0}, {"speed_limit_scale": 50.0},
    {"max_deviation_rad": 100.0},
])
def test_bad_driver_settings_are_config_errors(kwargs: dict) -> None:
    from forceskills.drivers.abb_egm.config import EgmConfig
    from forceskills.errors import ConfigError

    with pytest.raises(ConfigError):
        EgmConfig(**kwargs)


def test_bad_fake_settings_are_one_line_errors(capsys) -> None:
    from forceskills.drivers.abb_egm import cli
    from forceskills.drivers.abb_egm.fake import FakeConfig, FaultPlan
    from forceskills.errors import ConfigError

    with pytest.raises(ConfigError):
        FakeConfig(mode="magic")
    with pytest.raises(ConfigError):
        FaultPlan(loss_to_pc=1.5)
    with pytest.raises(ConfigError):
        FaultPlan(outages=((10, 0),))
    assert cli.main(["--duration", "-1", "--ports", "1", "2"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("egm-fake: error:") and "\n" not in err


@pytest.mark.parametrize(("args", "needle"), [
    (["--ports", "70000", "1"], "the left arm's port must be in [1, 65535], got 70000"),
    (["--ports", "6511", "6511"], "the right arm's port and the left arm's port are both 6511"),
    (["--torque-port", "6512"], "the torque port and the right arm's port are both 6512"),
    (["--torque-port", "70000"], "the torque port must be in [1, 65535]"),
    (["--side-port", "-1"], "the side-channel port must be in [0, 65535], got -1"),
    (["--host", "no-such-host.invalid"], "cannot use the host 'no-such-host.invalid'"),
    (["--ticks", "0"], "ticks must be at least 1, got 0"),
    (["--seed", "-1"], "seed must be a whole number >= 0, got -1"),
    (["--nan-feedback", "-5"], "nan_feedback ticks must be >= 0"),
    (["--q0", *["0"] * 13, "nan"], "--q0 must be finite"),
    (["--stats", "stats.txt"], "--stats: '.txt' is not a known extension"),
    (["--stats", "/no/such/dir/stats.json"], "--stats: directory '/no/such/dir' does not exist"),
])
def test_bad_fake_arguments_are_refused_before_a_socket_opens(args: list[str], needle: str, capsys, tmp_path,
                                                              monkeypatch) -> None:
    """Before, each of these was a traceback (OverflowError, gaierror, FileNotFoundError after the run) or a
    silent exit 0 (--ticks 0, the same port for both arms)."""
    from forceskills.drivers.abb_egm import cli

    monkeypatch.chdir(tmp_path)  # where a refused --stats would have been written
    assert cli.main(["--ticks", "3", *args, "--clock", "lockstep", "--lockstep-timeout", "0.01"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("egm-fake: error: ") and needle in err and err.count("\n") == 1, err
