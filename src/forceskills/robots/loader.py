"""Loading robots: the shipped ones by name, any other MJCF or URDF by path.

The shipped robots are data, not code: the YuMi is the project's own MJCF
(``robots/data/yumi.xml``, written from the published kinematics, see
``docs/yumi_model.md``), the Panda comes from the ``example-robot-data``
package. Velocity and acceleration limits that a description file cannot
carry live in :data:`SHIPPED` below, each with its source.

An MJCF file is read as MuJoCo compiles it (:mod:`.mujoco_tree`); a URDF
file by Pinocchio (:mod:`.urdf`). Either way the model is then checked
against MuJoCo's kinematics of the same file (:mod:`.crosscheck`), the
controlled joints are chosen (by an end-effector frame, a group or names),
the others are locked, and the limits are resolved (:mod:`.limits`).
"""

from __future__ import annotations

import math
import os
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import AbstractSet as Set
from typing import Any, Callable, Mapping, Sequence

import mujoco
import numpy as np
import pinocchio as pin

from forceskills.errors import RobotModelError
from forceskills.robots.crosscheck import check_against_mujoco, check_configurations, shared_frames
from forceskills.robots.limits import (
    DEFAULT_A_MAX,
    DEFAULT_V_MAX,
    LimitValue,
    mujoco_file_limits,
    parse_limit,
    resolve_limits,
)
from forceskills.robots.model import UNBOUNDED_Q, ArmGroup, RobotModel
from forceskills.robots.mujoco_tree import joint_couplings, pinocchio_from_mujoco
from forceskills.robots.urdf import mujoco_kinematics_of_urdf, one_line, read_urdf

__all__ = ["DATA_DIR", "DEFAULT_A_MAX", "DEFAULT_V_MAX", "LOAD_KEYS", "SHIPPED", "RobotSpec", "load_options",
           "load_robot"]

DATA_DIR = Path(__file__).parent / "data"


@dataclass(frozen=True)
class RobotSpec:
    """What the loader needs to know of a shipped robot beyond its description file."""

    name: str
    description: str
    path: Callable[[], Path]
    groups: dict[str, ArmGroup]
    #: joints of the description that are never controlled (grippers)
    uncontrolled: Callable[[str], bool]
    #: per-joint limits keyed by joint name (velocity rad/s, acceleration rad/s^2)
    v_max: dict[str, float]
    a_max: dict[str, float]
    limit_notes: str
    #: extra frames (name, parent frame, 4x4 placement) added to the model
    extra_frames: tuple[tuple[str, str, np.ndarray], ...] = ()
    #: read an MJCF description with Pinocchio's own parser instead of from
    #: MuJoCo's compiled tree (see the YuMi below); still checked against MuJoCo
    pinocchio_mjcf: bool = False


def _deg(x: float) -> float:
    return x * math.pi / 180.0


_YUMI_CHAIN = ("1", "2", "7", "3", "4", "5", "6")
_YUMI_SPEED_DEG = {"1": 180.0, "2": 180.0, "7": 180.0, "3": 180.0, "4": 400.0, "5": 400.0, "6": 400.0}


def _yumi_joints(side: str) -> tuple[str, ...]:
    return tuple(f"yumi_joint_{a}_{side}" for a in _YUMI_CHAIN)


def _yumi_limits() -> tuple[dict[str, float], dict[str, float]]:
    v: dict[str, float] = {}
    a: dict[str, float] = {}
    for side in ("l", "r"):
        for axis in _YUMI_CHAIN:
            name = f"yumi_joint_{axis}_{side}"
            v[name] = _deg(_YUMI_SPEED_DEG[axis])
            # ABB publishes no joint acceleration limits: 4 x the speed limit,
            # i.e. full speed in 0.25 s (docs/robots.md derives the choice).
            a[name] = 4.0 * v[name]
    return v, a


def example_robot_data(relative: str = "") -> Path:
    """A file (or, with ``relative`` empty, the ``robots`` directory) of the installed
    example-robot-data package; FileNotFoundError when it is not there."""
    for base in sys.path:
        p = Path(base) / "cmeel.prefix/share/example-robot-data/robots" / relative
        if (p.is_file() if relative else p.is_dir()):
            return p
    raise FileNotFoundError(f"example-robot-data: {relative or 'robots'}")


def _panda_urdf() -> Path:
    try:
        return example_robot_data("panda_description/urdf/panda.urdf")
    except FileNotFoundError:
        raise RobotModelError(
            "the Panda description comes from the 'example-robot-data' package, which is not installed"
        ) from None


_PANDA_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
# Franka's published joint acceleration limits (rad/s^2); velocities come from the URDF.
_PANDA_A_MAX = dict(zip(_PANDA_JOINTS, (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)))
_PANDA_V_MAX = dict(zip(_PANDA_JOINTS, (2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61)))

_yv, _ya = _yumi_limits()
SHIPPED: dict[str, RobotSpec] = {
    "yumi": RobotSpec(
        name="yumi",
        description="ABB YuMi IRB 14000, dual arm, 2 x 7 joints (project MJCF)",
        path=lambda: DATA_DIR / "yumi.xml",
        groups={
            "left": ArmGroup("left", _yumi_joints("l"), "tcp_left"),
            "right": ArmGroup("right", _yumi_joints("r"), "tcp_right"),
        },
        uncontrolled=lambda n: "gripper" in n,
        v_max=_yv,
        a_max=_ya,
        limit_notes="speeds: ABB product specification; accelerations: 4 x speed (ABB publishes none)",
        # The project's published YuMi figures were computed with Pinocchio's
        # reading of this file; the MuJoCo tree gives the same model to 4e-16,
        # and the contact-rich YuMi runs amplify that to about 1 % in the
        # peak forces, so the shipped YuMi keeps its reader. The file is
        # written for both (one top body at the origin, no includes) and the
        # check at load holds it to MuJoCo's kinematics like any other.
        pinocchio_mjcf=True,
    ),
    "panda": RobotSpec(
        name="panda",
        description="Franka Emika Panda, 7 joints (example-robot-data URDF)",
        path=_panda_urdf,
        groups={"arm": ArmGroup("arm", _PANDA_JOINTS, "tcp")},
        uncontrolled=lambda n: "finger" in n,
        v_max=_PANDA_V_MAX,
        a_max=_PANDA_A_MAX,
        limit_notes="speeds: URDF; accelerations: Franka's published limits",
        extra_frames=(("tcp", "panda_hand_tcp", np.eye(4)),),
    ),
}



_MJCF_SUFFIXES = (".xml", ".mjcf")


@dataclass
class _Description:
    """A description file read into a full Pinocchio model, with what the check needs."""

    path: Path
    fmt: str  # "MJCF" or "URDF"
    full: pin.Model
    #: MuJoCo's model of the same file (None: not checked)
    mj: mujoco.MjModel | None
    #: MuJoCo qpos address of each Pinocchio joint
    qpos_of: dict[str, int]
    #: site frames -> MuJoCo site ids (MJCF), None to match sites by name
    site_ids: dict[str, int] | None
    file_limits: dict[str, dict[str, float]]
    #: floating bodies left out (body -> free joint)
    floating: dict[str, str]
    #: what the reader interpreted (for the limit notes)
    notes: str = ""
    #: joints the file couples to others (a URDF <mimic>, an MJCF equality) -> how
    couplings: dict[str, str] = field(default_factory=dict)
    #: BODY frames -> MuJoCo body ids (MJCF), None to match bodies by name
    body_ids: dict[str, int] | None = None
    #: names a body and a site of the file share (MJCF): not an ee
    shared_names: set[str] = field(default_factory=set)


def _read_mjcf(path: Path, pinocchio_parser: bool = False) -> _Description:
    try:
        m = mujoco.MjModel.from_xml_path(str(path))
    except Exception as exc:  # mujoco raises ValueError with the element and line in a multi-line text
        raise RobotModelError(f"cannot load '{path}': MuJoCo cannot compile it: {one_line(exc)}; fix the element named "
                              "(the paths of includes and meshes are relative to the file)") from None
    if pinocchio_parser:
        full = pin.buildModelFromMJCF(str(path))
        qpos_of = {}
        for j in range(1, full.njoints):
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, full.names[j])
            if jid >= 0:
                qpos_of[full.names[j]] = int(m.jnt_qposadr[jid])
        names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}" for j in range(m.njnt)]
        return _Description(path, "MJCF", full, m, qpos_of, None, mujoco_file_limits(m), {},
                            couplings=joint_couplings(m, names))
    tree = pinocchio_from_mujoco(m)
    return _Description(path, "MJCF", tree.model, m, tree.joint_qpos, tree.site_ids, mujoco_file_limits(m),
                        tree.floating, couplings=tree.couplings, body_ids=tree.body_ids,
                        shared_names=tree.shared_names)


def _read_urdf(path: Path, check: bool) -> _Description:
    u = read_urdf(path)
    m = mujoco_kinematics_of_urdf(path) if check else None
    qpos_of: dict[str, int] = {}
    if m is not None:
        for j in range(1, u.model.njoints):
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, u.model.names[j])
            if jid >= 0:
                qpos_of[u.model.names[j]] = int(m.jnt_qposadr[jid])
    notes = (f"position: {', '.join(u.equal_limits)} unbounded (lower = upper in the file, read as MuJoCo "
             "does)" if u.equal_limits else "")
    return _Description(path, "URDF", u.model, m, qpos_of, None, {"v_max": u.velocity, "tau_max": u.effort}, {},
                        notes, couplings=u.couplings)


def _root_element(path: Path) -> str | None:
    """The XML root element's tag, or None where the file does not parse far enough."""
    try:
        with open(path, "rb") as fh:
            for _event, element in ET.iterparse(fh, events=("start",)):
                return str(element.tag)
    except (ET.ParseError, OSError):
        return None
    return None


def _read(path: Path, check: bool, pinocchio_mjcf: bool = False) -> _Description:
    """The file read by its root element (``<robot>``: URDF, ``<mujoco>``: MJCF), whatever its suffix."""
    suffix = path.suffix.lower()
    if suffix not in _MJCF_SUFFIXES + (".urdf",):
        raise RobotModelError(f"cannot load '{path}': unknown description format (expected .xml/.mjcf or .urdf)")
    root = _root_element(path)
    if root == "robot":
        return _read_urdf(path, check)
    if root == "mujoco" or suffix in _MJCF_SUFFIXES:
        return _read_mjcf(path, pinocchio_mjcf)
    return _read_urdf(path, check)  # not parseable, or another root: the URDF reader names what is wrong


def _joint_kind(model: pin.Model, jid: int) -> str:
    return model.joints[jid].shortname().replace("JointModel", "")


def _is_one_dof(model: pin.Model, jid: int) -> bool:
    return model.joints[jid].nq == 1 and model.joints[jid].nv == 1


#: what to do about a floating base, in every refusal that meets one
_WELD_IT = "a floating base cannot be controlled; weld it: remove the free joint"


def _floating_hint(floating: Mapping[str, str]) -> str:
    free = sorted(set(floating.values()))
    if not free:
        return ""
    return f"; the subtrees of free joints ({', '.join(free)}) are left out: {_WELD_IT}"


def _frame(model: pin.Model, where: str, frame: str, floating: Mapping[str, str],
           shared: Set[str] = frozenset()) -> pin.Frame:
    if frame in shared:
        raise RobotModelError(f"{where}: '{frame}' names both a body and a site of the file, so it cannot name the "
                              "ee; rename one of them")
    for f in model.frames:
        if f.name == frame and f.type in (pin.FrameType.BODY, pin.FrameType.OP_FRAME):
            return f
    if frame in floating:
        raise RobotModelError(f"{where}: frame '{frame}' is on a floating body (free joint '{floating[frame]}'): "
                              f"{_WELD_IT}")
    names = sorted({f.name for f in model.frames if f.type in (pin.FrameType.BODY, pin.FrameType.OP_FRAME)})
    raise RobotModelError(f"{where}: no frame '{frame}' to use as ee; frames (bodies and sites): "
                          f"{', '.join(names) or 'none'}{_floating_hint(floating)}")


def _chain(model: pin.Model, where: str, frame: str, floating: Mapping[str, str],
           shared: Set[str] = frozenset()) -> list[str]:
    """The joints from the world to ``frame``, root first (1-DoF joints only, else a clear error)."""
    f = _frame(model, where, frame, floating, shared)
    chain = [int(j) for j in model.supports[f.parentJoint]][1:]
    if not chain:
        raise RobotModelError(f"{where}: frame '{frame}' is fixed to the world: no joint moves it; choose the "
                              "arm's end-effector frame as ee")
    for j in chain:
        if not _is_one_dof(model, j):
            raise RobotModelError(
                f"{where}: the chain to '{frame}' passes through joint '{model.names[j]}' "
                f"({_joint_kind(model, j)}, {model.joints[j].nv} DoF): only 1-DoF joints can be controlled; "
                "name the joints to control with joints=... (the others are locked)")
    return [model.names[j] for j in chain]


def _resolve_selection(
    all_joints: Sequence[str],
    groups: dict[str, ArmGroup],
    joints: str | Sequence[str] | None,
    default_uncontrolled: Callable[[str], bool],
    robot: str,
    floating: Mapping[str, str],
) -> tuple[list[str], dict[str, ArmGroup]]:
    if joints is None:
        selected = [j for j in all_joints if not default_uncontrolled(j)]
        return selected, groups
    if isinstance(joints, str):
        if joints in groups:
            g = groups[joints]
            return list(g.joint_names), {g.name: g}
        if joints in all_joints:
            return [joints], {}
        valid = sorted(groups) + ["a list of joint names"]
        raise RobotModelError(
            f"robot '{robot}' has no joint group '{joints}'; valid selections: {', '.join(valid)}"
        )
    selected = list(joints)
    if not selected:
        raise RobotModelError(f"robot '{robot}': the joint selection is empty; name at least one joint "
                              f"(joints: {', '.join(all_joints) or 'none'})")
    unknown = [j for j in selected if j not in all_joints]
    if unknown:
        gone = [j for j in unknown if j in floating]
        why = (f" ({', '.join(gone)} under free joint {', '.join(sorted({floating[j] for j in gone}))}: "
               f"{_WELD_IT})") if gone else ""
        raise RobotModelError(
            f"robot '{robot}' has no joint(s) {', '.join(unknown)}{why}; joints: {', '.join(all_joints) or 'none'}"
        )
    if len(set(selected)) != len(selected):
        raise RobotModelError(f"joint selection for '{robot}' names a joint twice")
    in_file_order = sorted(selected, key=all_joints.index)
    if selected != in_file_order:
        raise RobotModelError(
            f"robot '{robot}': the joints are controlled in the file's order, and values given one per joint "
            f"(v_max=a,b,...) follow it: list them as {','.join(in_file_order)}")
    kept = {k: g for k, g in groups.items() if set(g.joint_names) <= set(selected)}
    return selected, kept


def _with_ee(groups: dict[str, ArmGroup], selected: list[str], ee: str) -> dict[str, ArmGroup]:
    """The groups with ``ee`` as the TCP of the arm the selection is: a group of
    exactly the selected joints takes ``ee`` as its TCP, else an ``arm`` group is added."""
    for k, g in groups.items():
        if set(g.joint_names) == set(selected):
            return {**groups, k: ArmGroup(g.name, g.joint_names, ee)}
    name = "arm" if "arm" not in groups else "ee"
    return {**groups, name: ArmGroup(name, tuple(selected), ee)}


def _select(full: pin.Model, where: str, name: str, groups: dict[str, ArmGroup], joints: str | Sequence[str] | None,
            ee: str | None, uncontrolled: Callable[[str], bool], desc: _Description,
            shipped: bool) -> tuple[list[str], dict[str, ArmGroup], str]:
    """The controlled joints, the groups that hold (see :func:`load_robot`) and
    a note on the coupled joints a default selection left out."""
    floating, couplings = desc.floating, desc.couplings
    all_joints = [full.names[j] for j in range(1, full.njoints)]
    left_out = ""
    if ee is not None and joints is None:
        selected = _chain(full, where, ee, floating, desc.shared_names)
        groups = {k: g for k, g in groups.items() if set(g.joint_names) <= set(selected)}
    else:
        one_dof = [full.names[j] for j in range(1, full.njoints) if _is_one_dof(full, j)]
        if joints is None:
            coupled = [j for j in one_dof if j in couplings and not uncontrolled(j)]
            selected, groups = _resolve_selection(one_dof, groups, None, lambda n: uncontrolled(n) or n in couplings,
                                                  name, floating)
            if coupled:
                left_out = f"left out: {', '.join(coupled)} (joints the file couples cannot be controlled)"
        else:
            selected, groups = _resolve_selection(all_joints, groups, joints, uncontrolled, name, floating)
            for j in selected:
                jid = full.getJointId(j)
                if not _is_one_dof(full, jid):
                    raise RobotModelError(
                        f"{where}: joint '{j}' is {_joint_kind(full, jid)} ({full.joints[jid].nv} DoF): only "
                        "1-DoF joints can be controlled; leave it out of joints (it is then locked)")
        if ee is not None:
            f = _frame(full, where, ee, floating, desc.shared_names)
            moving = {full.names[int(j)] for j in full.supports[f.parentJoint]}
            if not moving & set(selected):
                raise RobotModelError(f"{where}: none of the selected joints moves ee frame '{ee}'; select the "
                                      "joints of its arm or leave joints out (the chain to ee is then used)")
    if not selected:
        raise RobotModelError(f"{where}: no joint to control (the file has no 1-DoF joint"
                              f"{' outside the grippers' if shipped else ''}"
                              f"{' not coupled to another' if couplings else ''}); a fixed structure cannot be "
                              f"controlled{_floating_hint(floating)}")
    coupled = [j for j in selected if j in couplings]
    if coupled:
        j = coupled[0]
        raise RobotModelError(
            f"{where}: joint '{j}' {couplings[j]}: the controller moves every controlled joint on its own, so a "
            "coupled joint cannot be one; choose an ee or joints without it (it is then locked)")
    if ee is not None:
        groups = _with_ee(groups, selected, ee)
    return selected, groups, left_out


def _lock_others(full: pin.Model, selected: Sequence[str]) -> tuple[pin.Model, list[str], dict[str, float]]:
    """The model reduced to ``selected``: the other 1-DoF joints locked at zero
    clipped into their range, the others at their neutral; the controlled
    joints in configuration order and the locked 1-DoF values."""
    q_ref = pin.neutral(full)
    locked: dict[str, float] = {}
    lock_ids = []
    for j in range(1, full.njoints):
        jn = full.names[j]
        if jn in selected:
            continue
        lock_ids.append(j)
        if _is_one_dof(full, j):
            iq = full.joints[j].idx_q
            lo, hi = full.lowerPositionLimit[iq], full.upperPositionLimit[iq]
            q_ref[iq] = min(max(0.0, lo), hi) if lo <= hi else 0.0
            locked[jn] = float(q_ref[iq])
    reduced = pin.buildReducedModel(full, lock_ids, q_ref) if lock_ids else full
    order = sorted(range(1, reduced.njoints), key=lambda j: reduced.joints[j].idx_q)
    return reduced, [reduced.names[j] for j in order], locked


def _position_limits(reduced: pin.Model, names: Sequence[str], where: str) -> tuple[np.ndarray, np.ndarray]:
    """Position limits of the controlled joints, unbounded ones (continuous,
    MJCF hinges without a range) set to ±UNBOUNDED_Q in the model."""
    lo = np.array(reduced.lowerPositionLimit)
    hi = np.array(reduced.upperPositionLimit)
    bad = np.isfinite(lo) & np.isfinite(hi) & (lo > hi)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise RobotModelError(f"{where}: joint '{names[i]}' has lower limit {lo[i]:g} above its upper limit "
                              f"{hi[i]:g}: fix its range in the file or leave it out of the controlled joints")
    unbounded = ~np.isfinite(lo) | ~np.isfinite(hi)
    if unbounded.any():
        lo[unbounded], hi[unbounded] = -UNBOUNDED_Q, UNBOUNDED_Q
        reduced.lowerPositionLimit = lo
        reduced.upperPositionLimit = hi
    return lo, hi


def _joint_springs(desc: _Description, joints: Sequence[str]) -> str:
    """A note on the controlled joints with an MJCF joint spring (``stiffness``),
    which the model leaves out (it is not gravity, and not a joint's friction)."""
    if desc.mj is None or desc.fmt != "MJCF":
        return ""
    found = []
    for j in joints:
        jid = mujoco.mj_name2id(desc.mj, mujoco.mjtObj.mjOBJ_JOINT, j)
        if jid >= 0 and float(desc.mj.jnt_stiffness[jid]) != 0.0:
            found.append(f"{j} {float(desc.mj.jnt_stiffness[jid]):g}")
    if not found:
        return ""
    return (f"joint springs not in the model (stiffness: {', '.join(found)}): the momentum observer reads a "
            "spring's torque as an external one")


def load_robot(
    name_or_path: str | os.PathLike[str],
    joints: str | Sequence[str] | None = None,
    *,
    ee: str | None = None,
    v_max: LimitValue = None,
    a_max: LimitValue = None,
    tau_max: LimitValue = None,
    v_scale: float = 1.0,
    a_scale: float = 1.0,
    check: bool = True,
) -> RobotModel:
    """Load a shipped robot by name (``"yumi"``, ``"panda"``) or any MJCF/URDF file.

    ``joints`` selects the controlled joints: ``None`` for the default, a
    group name (``"left"``/``"right"`` for the YuMi), one joint name or a list
    of joint names. ``ee`` names the arm's end-effector frame (a body, link or
    site): without ``joints`` the controlled joints are then the chain from
    the world to that frame (a gripper's joints are not on it); the default
    without ``ee`` is every 1-DoF joint (the shipped robots' grippers
    excluded). The other joints are locked at zero, clipped into their limits.

    ``v_max``, ``a_max``, ``tau_max`` override the limits (one value for
    every controlled joint, one per controlled joint, or a mapping by joint
    name; SI units); ``v_scale``/``a_scale`` in (0, 1] scale the result.
    Otherwise limits come from the shipped robot's table, the file, or the
    defaults of :mod:`forceskills.robots.limits` (``docs/robots.md``).

    ``check`` compares the frames with MuJoCo's kinematics of the same file
    at a few configurations and refuses a model that disagrees. Errors are
    :class:`RobotModelError`, one line naming the file, the element and what
    to do.
    """
    spec = SHIPPED.get(str(name_or_path)) if not isinstance(name_or_path, Path) else None
    if spec is not None:
        path = spec.path()
        groups = dict(spec.groups)
        uncontrolled = spec.uncontrolled
        name = spec.name
    else:
        if str(name_or_path) == "":
            raise RobotModelError("no robot '': give a shipped robot's name or an MJCF/URDF file")
        path = Path(name_or_path)
        if not path.is_file():
            shipped = ", ".join(sorted(SHIPPED))
            what = ("it is a directory" if path.is_dir() else "not a regular file") if path.exists() else "no such file"
            raise RobotModelError(f"no robot '{name_or_path}': not a shipped robot ({shipped}) and {what}")
        groups = {}
        uncontrolled = lambda n: False  # noqa: E731
        name = path.stem
    where = f"cannot load '{path}'"
    desc = _read(path, check, spec is not None and spec.pinocchio_mjcf)
    full = desc.full
    for fname, parent, placement in (spec.extra_frames if spec else ()):
        pid = full.getFrameId(parent)
        pf = full.frames[pid]
        full.addFrame(pin.Frame(fname, pf.parentJoint, pid, pf.placement * pin.SE3(placement), pin.FrameType.OP_FRAME))
    selected, groups, left_out = _select(full, where, name, groups, joints, ee, uncontrolled, desc, spec is not None)
    reduced, red_names, locked = _lock_others(full, selected)
    lo, hi = _position_limits(reduced, red_names, where)
    if check and desc.mj is not None:
        missing = [j for j in red_names if j not in desc.qpos_of]
        if missing:
            raise RobotModelError(f"{where}: MuJoCo's model of the file has no joint '{missing[0]}', so the "
                                  "kinematics cannot be checked; load it with check=False to skip the check")
        check_against_mujoco(path, reduced, tuple(red_names), desc.mj, desc.qpos_of,
                             {j: v for j, v in locked.items() if j in desc.qpos_of},
                             shared_frames(reduced, desc.mj, desc.site_ids, desc.body_ids),
                             check_configurations(lo, hi))
    springs = _joint_springs(desc, red_names)
    prismatic = [_joint_kind(reduced, reduced.getJointId(j)).startswith("P") for j in red_names]
    shipped_limits: dict[str, dict[str, float]] = {"v_max": dict(spec.v_max), "a_max": dict(spec.a_max)} if spec else {}
    given = {"v_max": v_max, "a_max": a_max, "tau_max": tau_max}
    scales = {k: s for k, s in (("v_max", v_scale), ("a_max", a_scale)) if s != 1.0}
    lim = resolve_limits(name, red_names, prismatic, shipped_limits, desc.file_limits, given, scales)
    return RobotModel(
        name=name,
        model=reduced,
        v_max=lim.v_max,
        a_max=lim.a_max,
        tau_max=lim.tau_max,
        mjcf_path=path if desc.fmt == "MJCF" else None,
        urdf_path=path if desc.fmt == "URDF" else None,
        groups=groups,
        limit_notes="; ".join(t for t in (lim.notes(spec.limit_notes if spec else ""), desc.notes, left_out, springs)
                              if t),
        limit_sources=lim.sources,
    )


#: the ``--set`` keys of :func:`load_options` (the ``robots`` command and the cells)
LOAD_KEYS = {
    "ee": "end-effector frame (body, link or site): controls the chain from the world to it",
    "joints": "controlled joints: a group name or a comma-separated list of joint names",
    "v_max": "joint speed limits, rad/s (m/s): one value, one per joint (a,b,...) or NAME:VALUE pairs",
    "a_max": "joint acceleration limits, rad/s^2 (m/s^2): one value, one per joint or NAME:VALUE pairs",
    "tau_max": "joint effort limits, N m (N): one value, one per joint or NAME:VALUE pairs",
    "v_scale": "scale of the speed limits, in (0, 1]",
    "a_scale": "scale of the acceleration limits, in (0, 1]",
    "check": "compare the frames with MuJoCo's at load (true/false)",
}


def load_options(settings: Mapping[str, str]) -> dict[str, Any]:
    """``--set`` texts (key -> value) as keyword arguments of :func:`load_robot`."""
    out: dict[str, Any] = {}
    for key, text in settings.items():
        text = text.strip()
        if key not in LOAD_KEYS:
            raise RobotModelError(f"no robot key {key!r}; valid keys: {', '.join(LOAD_KEYS)}")
        if key == "ee":
            out[key] = text
        elif key == "joints":
            names = [t.strip() for t in text.split(",") if t.strip()]
            out[key] = names[0] if len(names) == 1 else names
        elif key in ("v_max", "a_max", "tau_max"):
            out[key] = parse_limit(key, text)
        elif key in ("v_scale", "a_scale"):
            try:
                out[key] = float(text)
            except ValueError:
                raise RobotModelError(f"{key}: expected a number in (0, 1], got {text!r}") from None
        else:  # check
            if text.lower() not in ("true", "false", "1", "0", "yes", "no", "on", "off"):
                raise RobotModelError(f"check: expected true/false, got {text!r}")
            out[key] = text.lower() in ("true", "1", "yes", "on")
    return out
