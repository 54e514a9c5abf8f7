"""One arm's EGM sample and reference in the project's units and joint order.

The YuMi's arm is a 7-axis robot that EGM carries as a 6-axis robot plus one
external axis: ABB axes 1-6 travel in ``joints`` and axis 7 (kinematically
the third joint) in ``externalJoints[0]``. In the project's chain order
(ABB axes 1, 2, 7, 3, 4, 5, 6)::

    chain = [joints[0], joints[1], externalJoints[0], joints[2], joints[3], joints[4], joints[5]]

EGM speaks degrees and degrees/s; the project radians and rad/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from forceskills.drivers.abb_egm import proto

ARMS = ("left", "right")
#: chain index of each of EGM's six ``joints`` (the seventh, chain index 2, is ``externalJoints[0]``)
CHAIN_OF_JOINT = (0, 1, 3, 4, 5, 6)
CHAIN_OF_EXTERNAL = 2
#: chain index of each ABB axis 1..7 (the torque stream's order)
CHAIN_OF_AXIS = (0, 1, 3, 4, 5, 6, 2)
DEG = 180.0 / math.pi
RAD = math.pi / 180.0


def chain_from_egm(joints, external, out: np.ndarray) -> None:
    """Degrees in EGM's layout -> radians in chain order (into ``out``, 7 values)."""
    for j, c in enumerate(CHAIN_OF_JOINT):
        out[c] = joints[j] * RAD
    out[CHAIN_OF_EXTERNAL] = external[0] * RAD


def egm_from_chain(q: np.ndarray) -> tuple[list[float], list[float]]:
    """Radians in chain order -> (six ``joints``, one ``externalJoints``) in degrees."""
    return [float(q[c]) * DEG for c in CHAIN_OF_JOINT], [float(q[CHAIN_OF_EXTERNAL]) * DEG]


@dataclass
class RobotSample:
    """What one ``EgmRobot`` says, decoded (arrays preallocated and overwritten)."""

    q: np.ndarray = field(default_factory=lambda: np.zeros(7))
    #: the robot's feedback time stamp (µs, integer; from ``feedBack.time`` or else ``header.tm``)
    time_us: int = 0
    seqno: int = 0
    motors_on: bool = False
    #: MCI state (``proto.MCI_*``) and RAPID execution state (``proto.RAPID_*``)
    mci_state: int = 0
    rapid_state: int = 0
    convergence_met: bool = False
    #: the reference the robot is tracking (``planned``), radians; NaN when absent
    planned: np.ndarray = field(default_factory=lambda: np.full(7, np.nan))


#: a joint position beyond this (rad) is not a reading: the YuMi's joints turn at most ±168.5° (2.94 rad)
MAX_JOINT_RAD = 2.0 * math.pi


class BadDatagram(Exception):
    """A datagram that is not a usable EgmRobot (raised inside the decoder only; the driver counts it)."""


def decode_robot(msg, data, out: RobotSample, require_data_type: bool = True) -> None:
    """Parse ``data`` into the reusable ``msg`` and fill ``out``; BadDatagram if unusable.

    Unusable: undecodable bytes, missing required fields, a header whose
    ``mtype`` is not DATA (``require_data_type``), fewer than 6 joints or no
    external joint, or a position that is not finite or beyond ``MAX_JOINT_RAD`` (no YuMi joint turns
    further than ±168.5°: a reading of 1e306 rad is garbage, and its velocity would be infinite).
    """
    try:
        msg.ParseFromString(data)
    except Exception as exc:  # protobuf's DecodeError, or a RuntimeError from upb
        raise BadDatagram("undecodable") from exc
    if not msg.HasField("header") or (require_data_type and msg.header.mtype != proto.MSGTYPE_DATA):
        raise BadDatagram("wrong type")
    fb = msg.feedBack
    joints, ext = fb.joints.joints, fb.externalJoints.joints
    if len(joints) < 6 or len(ext) < 1:
        raise BadDatagram("no 7-axis feedback")
    chain_from_egm(joints, ext, out.q)
    if not np.isfinite(out.q).all():
        raise BadDatagram("non-finite feedback")
    if np.abs(out.q).max() > MAX_JOINT_RAD:
        raise BadDatagram("implausible feedback")
    if fb.HasField("time"):
        out.time_us = int(fb.time.sec) * 1_000_000 + int(fb.time.usec)
    else:
        out.time_us = int(msg.header.tm) * 1000
    out.seqno = int(msg.header.seqno)
    out.motors_on = msg.motorState.state == proto.MOTORS_ON
    out.mci_state = int(msg.mciState.state)
    out.rapid_state = int(msg.rapidExecState.state)
    out.convergence_met = bool(msg.mciConvergenceMet)
    pl = msg.planned
    if len(pl.joints.joints) >= 6 and len(pl.externalJoints.joints) >= 1:
        chain_from_egm(pl.joints.joints, pl.externalJoints.joints, out.planned)
    else:
        out.planned[:] = np.nan


def encode_sensor(msg, seqno: int, tm_ms: int, q: np.ndarray, v: np.ndarray) -> bytes:
    """An ``EgmSensor`` (CORRECTION) with joint references q (rad) and speeds v (rad/s), chain order.

    The caller guarantees finite values: nothing non-finite is serialised
    (checked again here; a ValueError is a programming error upstream)."""
    if not (np.isfinite(q).all() and np.isfinite(v).all()):
        raise ValueError("refusing to serialise a non-finite EGM reference")
    msg.Clear()
    h = msg.header
    h.seqno = seqno & 0xFFFFFFFF
    h.tm = tm_ms & 0xFFFFFFFF
    h.mtype = proto.MSGTYPE_CORRECTION
    jq, eq = egm_from_chain(q)
    jv, ev = egm_from_chain(v)
    msg.planned.joints.joints.extend(jq)
    msg.planned.externalJoints.joints.extend(eq)
    msg.speedRef.joints.joints.extend(jv)
    msg.speedRef.externalJoints.joints.extend(ev)
    return msg.SerializeToString()


def encode_robot(msg, seqno: int, time_us: int, q: np.ndarray, *, planned: np.ndarray | None = None,
                 motors_on: bool = True, mci_state: int = proto.MCI_RUNNING,
                 rapid_state: int = proto.RAPID_RUNNING, convergence_met: bool = False) -> bytes:
    """An ``EgmRobot`` (DATA) as the controller sends it: feedback q (rad, chain order, may be non-finite
    when a fault is injected), time stamp, states. The fake controller's encoder."""
    msg.Clear()
    h = msg.header
    h.seqno = seqno & 0xFFFFFFFF
    h.tm = (time_us // 1000) & 0xFFFFFFFF
    h.mtype = proto.MSGTYPE_DATA
    jq, eq = egm_from_chain(q)
    fb = msg.feedBack
    fb.joints.joints.extend(jq)
    fb.externalJoints.joints.extend(eq)
    fb.time.sec = time_us // 1_000_000
    fb.time.usec = time_us % 1_000_000
    if planned is not None:
        pj, pe = egm_from_chain(planned)
        msg.planned.joints.joints.extend(pj)
        msg.planned.externalJoints.joints.extend(pe)
    msg.motorState.state = proto.MOTORS_ON if motors_on else proto.MOTORS_OFF
    msg.mciState.state = mci_state
    msg.rapidExecState.state = rapid_state
    msg.mciConvergenceMet = convergence_met
    return msg.SerializeToString()


@dataclass
class SensorReference:
    """What one ``EgmSensor`` says, decoded (the fake controller's side)."""

    q: np.ndarray = field(default_factory=lambda: np.zeros(7))
    v: np.ndarray = field(default_factory=lambda: np.zeros(7))
    seqno: int = 0
    has_speed: bool = False
    #: a non-finite value arrived on the wire (the driver must never send one)
    nonfinite: bool = False


def decode_sensor(msg, data, out: SensorReference) -> None:
    """Parse an ``EgmSensor`` (CORRECTION) into ``out``; BadDatagram if unusable."""
    try:
        msg.ParseFromString(data)
    except Exception as exc:
        raise BadDatagram("undecodable") from exc
    if not msg.HasField("header") or msg.header.mtype != proto.MSGTYPE_CORRECTION:
        raise BadDatagram("wrong type")
    pl = msg.planned
    if len(pl.joints.joints) < 6 or len(pl.externalJoints.joints) < 1:
        raise BadDatagram("no 7-axis reference")
    chain_from_egm(pl.joints.joints, pl.externalJoints.joints, out.q)
    sr = msg.speedRef
    out.has_speed = len(sr.joints.joints) >= 6 and len(sr.externalJoints.joints) >= 1
    if out.has_speed:
        chain_from_egm(sr.joints.joints, sr.externalJoints.joints, out.v)
    else:
        out.v[:] = 0.0
    out.seqno = int(msg.header.seqno)
    out.nonfinite = not (np.isfinite(out.q).all() and np.isfinite(out.v).all())
