"""Reading a URDF file: Pinocchio's model with continuous joints made revolute,
the file's speed and effort limits, and MuJoCo's own import for the check.

Pinocchio reads a URDF ``continuous`` joint as a two-coordinate
(cos, sin) joint; the controller works on one angle per joint, so the
text handed to Pinocchio declares such a joint ``revolute`` with unbounded
position limits (:data:`UNBOUNDED_Q`) and keeps its ``effort``/``velocity``.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from forceskills.errors import RobotModelError
from forceskills.robots.model import UNBOUNDED_Q


@dataclass
class UrdfDescription:
    """What the loader takes from a URDF file."""

    model: pin.Model
    #: names of the file's continuous joints (revolute, unbounded, in the model)
    continuous: tuple[str, ...] = ()
    #: revolute/prismatic joints whose lower and upper limits are equal (or
    #: absent): unbounded, as MuJoCo's URDF import reads them
    equal_limits: tuple[str, ...] = ()
    #: ``<limit velocity>`` and ``<limit effort>`` per movable joint, where positive and finite
    velocity: dict[str, float] = field(default_factory=dict)
    effort: dict[str, float] = field(default_factory=dict)
    #: joints a ``<mimic>`` couples (the follower and its leader) -> how
    couplings: dict[str, str] = field(default_factory=dict)


def one_line(text: object) -> str:
    """A library's (often multi-line) message as one line."""
    return re.sub(r"\s+", " ", str(text)).strip()


class _Captured:
    text = ""


@contextlib.contextmanager
def _stderr_captured() -> Iterator[_Captured]:
    """What C++ code prints on file descriptor 2 meanwhile (urdfdom's reasons
    for refusing a file), kept instead of printed."""
    out = _Captured()
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield out
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            out.text = tmp.read().decode("utf-8", "replace")


def urdfdom_errors(printed: str) -> str:
    """urdfdom's ``Error: ...`` lines as one line, without their source locations."""
    found = re.findall(r"Error:\s*(.*?)\s*(?:at line \d+ in \S+)?\s*(?=Error:|$)", printed, flags=re.S)
    return "; ".join(one_line(f) for f in found if f.strip())


def _positive(text: str | None) -> float | None:
    try:
        v = float(text) if text is not None else math.nan
    except ValueError:
        return None
    return v if math.isfinite(v) and v > 0 else None


def read_urdf(path: Path) -> UrdfDescription:
    """Pinocchio model and limits of a URDF file (errors name the file and the element)."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise RobotModelError(f"cannot load '{path}': not well-formed XML ({exc}); fix the file "
                              "(a .xacro must be expanded to URDF first)") from None
    if root.tag != "robot":
        raise RobotModelError(f"cannot load '{path}': the root element is <{root.tag}>, not <robot>: not a URDF file")
    xacro = next((e.tag for e in root.iter() if isinstance(e.tag, str) and "wiki/xacro}" in e.tag), None)
    if xacro is not None:
        raise RobotModelError(f"cannot load '{path}': an unexpanded xacro file (element <xacro:"
                              f"{xacro.split('}')[1]}>); expand it to URDF first (xacro FILE > robot.urdf)")
    if not root.get("name"):
        raise RobotModelError(f"cannot load '{path}': the <robot> element has no name attribute (URDF requires "
                              "one); add name=\"...\" to it")
    continuous: list[str] = []
    equal: list[str] = []
    couplings: dict[str, str] = {}
    velocity: dict[str, float] = {}
    effort: dict[str, float] = {}
    for j in root.iter("joint"):
        if j.get("type") is None:  # a transmission's <joint> reference, not a joint
            continue
        name = j.get("name", "")
        limit = j.find("limit")
        if j.get("type") in ("revolute", "prismatic", "continuous") and limit is not None:
            for key in ("velocity", "effort"):
                try:
                    negative = float(limit.get(key, "0")) < 0
                except ValueError:
                    negative = False  # urdfdom names what it cannot parse
                if negative:
                    raise RobotModelError(f"cannot load '{path}': joint '{name}' has a negative <limit {key}="
                                          f"\"{limit.get(key)}\">; a limit is a magnitude: fix the element")
            if (v := _positive(limit.get("velocity"))) is not None:
                velocity[name] = v
            if (e := _positive(limit.get("effort"))) is not None:
                effort[name] = e
        if j.get("type") in ("revolute", "prismatic"):
            try:
                lo = float(limit.get("lower", "0")) if limit is not None else 0.0
                hi = float(limit.get("upper", "0")) if limit is not None else 0.0
            except ValueError:
                raise RobotModelError(f"cannot load '{path}': joint '{name}' has a <limit> whose lower/upper is "
                                      "not a number; fix the element") from None
            if lo == hi:
                equal.append(name)
        if j.get("type") == "continuous":
            continuous.append(name)
            j.set("type", "revolute")
            if limit is None:
                limit = ET.SubElement(j, "limit", {"effort": "0", "velocity": "0"})
            limit.set("lower", repr(-UNBOUNDED_Q))
            limit.set("upper", repr(UNBOUNDED_Q))
    for j in root.iter("joint"):
        mimic = j.find("mimic") if j.get("type") is not None else None
        if mimic is not None:
            name, leader = j.get("name", ""), mimic.get("joint", "")
            how = (f"multiplier {mimic.get('multiplier', '1')}, offset {mimic.get('offset', '0')}, URDF <mimic>")
            couplings.setdefault(name, f"mimics '{leader}' ({how})")
            couplings.setdefault(leader, f"is mimicked by '{name}' ({how})")
    try:
        with _stderr_captured() as printed:
            model = (pin.buildModelFromXML(ET.tostring(root, encoding="unicode")) if continuous
                     else pin.buildModelFromUrdf(str(path)))
    except Exception as exc:  # Pinocchio raises plain RuntimeError/ValueError; urdfdom prints why
        why = urdfdom_errors(printed.text) or one_line(exc)
        raise RobotModelError(f"cannot load '{path}': Pinocchio cannot read the URDF: {why}") from None
    if printed.text:  # what urdfdom printed on a file it read: passed on, not lost
        sys.stderr.write(printed.text)
    for name in continuous + equal:
        if model.existJointName(name):
            iq = model.joints[model.getJointId(name)].idx_q
            lo, hi = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
            lo[iq], hi[iq] = -UNBOUNDED_Q, UNBOUNDED_Q
            model.lowerPositionLimit, model.upperPositionLimit = lo, hi
    return UrdfDescription(model, tuple(continuous), tuple(equal), velocity, effort, couplings)


def mujoco_kinematics_of_urdf(path: Path) -> mujoco.MjModel:
    """MuJoCo's own import of a URDF file, for comparing kinematics only.

    Every link stays a body (``fusestatic`` off, as Pinocchio keeps every
    link as a frame); geometry is dropped (meshes behind ``package://`` URIs
    are not needed for kinematics) and every link gets a unit inertia, so
    that MuJoCo compiles files whose inertias it would refuse (massless
    moving links, inertias violating the triangle inequality): kinematics
    only, not a model to simulate."""
    previous = mujoco.get_mju_user_warning()
    # MuJoCo's warnings on its import (a <mimic> it ignores) concern this
    # check-only model, not the controller's
    mujoco.set_mju_user_warning(lambda _msg: None)
    try:
        # MuJoCo picks its reader by the suffix, in lower case only (a .URDF is
        # not a URDF to it); the text itself is then handed over
        spec = (mujoco.MjSpec.from_file(str(path)) if path.suffix in (".urdf", ".xml")
                else mujoco.MjSpec.from_string(path.read_text(encoding="utf-8")))
        spec.compiler.fusestatic = False
        for g in list(spec.geoms):
            spec.delete(g)
        for m in list(spec.meshes):
            spec.delete(m)
        for b in spec.bodies:
            if b.name == "world":
                continue
            b.explicitinertial = True
            b.mass = 1.0
            b.ipos = [0.0, 0.0, 0.0]
            b.iquat = [1.0, 0.0, 0.0, 0.0]
            b.inertia = [1.0, 1.0, 1.0]
            b.fullinertia = [np.nan, 0.0, 0.0, 0.0, 0.0, 0.0]
        return spec.compile()
    except Exception as exc:  # mujoco raises ValueError with a multi-line message
        raise RobotModelError(f"cannot load '{path}': MuJoCo cannot import the URDF to check its kinematics: "
                              f"{one_line(exc)}; load it with check=False to skip the check") from None
    finally:
        mujoco.set_mju_user_warning(previous)
