"""The kinematic tree as MuJoCo compiles it, rebuilt as a Pinocchio model.

MuJoCo is the reference reader of an MJCF file: it resolves ``<include>``,
defaults, ``<frame>`` elements, ``childclass``, mesh-derived inertias and every
top-level body's pose. Rather than parse the XML a second time, the loader
compiles the file with MuJoCo and translates the compiled tree
(``body_pos``/``body_quat``, ``jnt_pos``/``jnt_axis``, ``body_ipos``/
``body_iquat``/``body_inertia``, ``site_pos``/``site_quat``) into a
``pinocchio.Model`` joint by joint:

* a body's frame is ``parent · (body_pos, body_quat)``; each of its joints
  acts at its anchor ``jnt_pos`` in order, so a hinge is the Pinocchio joint
  placed at ``T(jnt_pos)`` and the body frame hangs ``T(-jnt_pos)`` under it
  (MuJoCo's ``mj_kinematics`` composes the joints of a body the same way);
* hinge -> revolute, slide -> prismatic (axis-aligned joint types where the
  axis is a unit axis, the unaligned ones otherwise), ball -> spherical;
* a body with a free joint starts a floating object (a part in a scene):
  its subtree is not part of any robot and is left out;
* bodies become ``BODY`` frames and sites ``OP_FRAME`` frames under their
  body; joint armature, damping and Coulomb friction (``frictionloss``) and
  the model's gravity are copied (zero where the file disables gravity), so
  ``crba`` gives MuJoCo's ``qM``;
* joints the file couples (equalities) are listed, for the loader to refuse
  as controlled joints (:func:`joint_couplings`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
import pinocchio as pin

_FREE = int(mujoco.mjtJoint.mjJNT_FREE)
_BALL = int(mujoco.mjtJoint.mjJNT_BALL)
_SLIDE = int(mujoco.mjtJoint.mjJNT_SLIDE)
_HINGE = int(mujoco.mjtJoint.mjJNT_HINGE)
_UNIT = (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0]))
_REVOLUTE = (pin.JointModelRX, pin.JointModelRY, pin.JointModelRZ)
_PRISMATIC = (pin.JointModelPX, pin.JointModelPY, pin.JointModelPZ)


@dataclass
class MujocoTree:
    """A Pinocchio model of a compiled MuJoCo model, and how the two map.

    ``joint_qpos`` maps each Pinocchio joint name to its MuJoCo ``qpos``
    address; ``floating`` names what the loader left out with the subtree
    of a free joint (body, site and joint names -> the free joint's name)."""

    model: pin.Model
    joint_qpos: dict[str, int]
    floating: dict[str, str] = field(default_factory=dict)
    #: MuJoCo body id of each Pinocchio BODY frame, and site id of each site frame
    body_ids: dict[str, int] = field(default_factory=dict)
    site_ids: dict[str, int] = field(default_factory=dict)
    #: joints the file couples to others (:func:`joint_couplings`)
    couplings: dict[str, str] = field(default_factory=dict)
    #: names a body and a site share (the site's frame got another name)
    shared_names: set[str] = field(default_factory=set)


def _se3(quat_wxyz: np.ndarray, pos: np.ndarray) -> pin.SE3:
    w, x, y, z = (float(c) for c in quat_wxyz)
    return pin.SE3(pin.Quaternion(w, x, y, z).normalized().matrix(), np.asarray(pos, dtype=float).copy())


def _unique(name: str, fallback: str, used: set[str], reserved: set[str]) -> str:
    """``name`` if free, else a new name: an unnamed element's ``fallback``
    (or a named one's ``name``) with ``_`` appended until it is neither used
    nor one of the file's own names (``reserved``)."""
    out = name or fallback
    while out in used or (out != name and out in reserved):
        out += "_"
    used.add(out)
    return out


def _names(m: mujoco.MjModel, obj: mujoco.mjtObj, n: int) -> list[str]:
    return [mujoco.mj_id2name(m, obj, i) or "" for i in range(n)]


def _ancestors(m: mujoco.MjModel, b: int) -> list[int]:
    out = [b]
    while out[-1] != 0:
        out.append(int(m.body_parentid[out[-1]]))
    return out


def joint_couplings(m: mujoco.MjModel, joint_names: list[str]) -> dict[str, str]:
    """The joints the file couples to others, with how (joint name -> text).

    An active equality ties them: ``<joint>`` (one joint to another, or to a
    constant), ``<tendon>`` (the joints of fixed tendons), ``<connect>`` and
    ``<weld>`` (a closed loop: every joint on the paths from the two bodies
    to their common ancestor, unless a free joint is one of them, a part that
    follows, or a mocap body is one end, which drives the arm). The controller moves each controlled joint
    on its own, so a coupled joint cannot be one of them."""
    out: dict[str, str] = {}

    def note(joints: list[int], how: str) -> None:
        for j in joints:
            others = [joint_names[k] for k in sorted(set(joints)) if k != j]
            out.setdefault(joint_names[j], f"{how}{' with ' + ', '.join(others) if others else ''}")

    def body_of(kind: int, i: int) -> int:
        return int(m.site_bodyid[i]) if kind == int(mujoco.mjtObj.mjOBJ_SITE) else i

    for e in range(m.neq):
        if not m.eq_active0[e]:
            continue
        etype, o1, o2 = int(m.eq_type[e]), int(m.eq_obj1id[e]), int(m.eq_obj2id[e])
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_EQUALITY, e)
        label = f"equality '{name}'" if name else f"equality {e}"
        if etype == int(mujoco.mjtEq.mjEQ_JOINT):
            note([o1] + ([o2] if o2 >= 0 else []), f"coupled by {label} (<joint>)")
        elif etype == int(mujoco.mjtEq.mjEQ_TENDON):
            joints = [int(m.wrap_objid[w]) for t in (o1, o2) if t >= 0
                      for w in range(int(m.tendon_adr[t]), int(m.tendon_adr[t]) + int(m.tendon_num[t]))
                      if int(m.wrap_type[w]) == int(mujoco.mjtWrap.mjWRAP_JOINT)]
            note(joints, f"coupled by {label} (<tendon>)")
        elif etype in (int(mujoco.mjtEq.mjEQ_CONNECT), int(mujoco.mjtEq.mjEQ_WELD)):
            kind = int(m.eq_objtype[e])
            b1, b2 = body_of(kind, o1), (0 if o2 < 0 else body_of(kind, o2))
            a, b = _ancestors(m, b1), _ancestors(m, b2)
            common = next(x for x in a if x in b)
            loop = a[:a.index(common)] + b[:b.index(common)]
            joints = [j for x in loop
                      for j in range(int(m.body_jntadr[x]), int(m.body_jntadr[x]) + int(m.body_jntnum[x]))]
            # a part held by a weld (a free joint on the loop) follows the arm, and a mocap body
            # drives it from outside: neither ties the arm's joints to one another
            if any(int(m.jnt_type[j]) == _FREE for j in joints) or m.body_mocapid[b1] >= 0 or m.body_mocapid[b2] >= 0:
                continue
            kind_name = "connect" if etype == int(mujoco.mjtEq.mjEQ_CONNECT) else "weld"
            note(joints, f"in a closed loop by {label} (<{kind_name}>)")
    return out


def _joint_model(jtype: int, axis: np.ndarray) -> pin.JointModel:
    if jtype == _BALL:
        return pin.JointModelSpherical()
    kinds = _REVOLUTE if jtype == _HINGE else _PRISMATIC
    for k, unit in enumerate(_UNIT):
        if np.array_equal(axis, unit):
            return kinds[k]()
    if jtype == _HINGE:
        return pin.JointModelRevoluteUnaligned(axis.copy())
    return pin.JointModelPrismaticUnaligned(axis.copy())


def pinocchio_from_mujoco(m: mujoco.MjModel) -> MujocoTree:
    """Translate a compiled MuJoCo model's tree into a Pinocchio model (see the module text)."""
    model = pin.Model()
    model.name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, 0) or "world"
    joint_qpos: dict[str, int] = {}
    floating: dict[str, str] = {}
    body_ids: dict[str, int] = {}
    site_ids: dict[str, int] = {}
    used_frames: set[str] = {"universe"}
    used_joints: set[str] = {"universe"}
    body_names = _names(m, mujoco.mjtObj.mjOBJ_BODY, m.nbody)
    site_names = _names(m, mujoco.mjtObj.mjOBJ_SITE, m.nsite)
    frame_names = set(body_names[1:]) | set(site_names)
    joint_names = set(_names(m, mujoco.mjtObj.mjOBJ_JOINT, m.njnt))
    #: names that a body and a site share: not a frame an ``ee`` can name
    shared = (set(body_names[1:]) & set(site_names)) - {""}
    # per MuJoCo body: Pinocchio parent joint, body pose in that joint's frame, body frame id
    jparent = np.zeros(m.nbody, dtype=int)
    pose: list[pin.SE3] = [pin.SE3.Identity()] * m.nbody
    frame_of = np.zeros(m.nbody, dtype=int)
    skipped = np.zeros(m.nbody, dtype=bool)
    free_of: dict[int, str] = {}  # left-out body -> the free joint above it
    # each MuJoCo joint's name in the Pinocchio model (or in the file, if left out)
    pin_joint = [n or f"joint{j}" for j, n in enumerate(_names(m, mujoco.mjtObj.mjOBJ_JOINT, m.njnt))]
    lower: list[float] = []
    upper: list[float] = []
    dof_params: list[tuple[int, int, int]] = []  # (pinocchio idx_v, MuJoCo dof adr, nv)
    for b in range(1, m.nbody):
        p = int(m.body_parentid[b])
        bname = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or ""
        jadr, jnum = int(m.body_jntadr[b]), int(m.body_jntnum[b])
        jtypes = [int(m.jnt_type[j]) for j in range(jadr, jadr + jnum)]
        if skipped[p] or _FREE in jtypes:
            skipped[b] = True
            if not skipped[p]:
                j = jadr + jtypes.index(_FREE)
                free_of[b] = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"
            else:
                free_of[b] = free_of[p]
            for name in [bname] + [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or ""
                                   for j in range(jadr, jadr + jnum)]:
                if name:
                    floating.setdefault(name, free_of[b])
            continue
        jid = int(jparent[p])
        X = pose[p] * _se3(m.body_quat[b], m.body_pos[b])
        prev_frame = int(frame_of[p])
        for j in range(jadr, jadr + jnum):
            anchor = np.array(m.jnt_pos[j], dtype=float)
            jm = _joint_model(int(m.jnt_type[j]), np.array(m.jnt_axis[j], dtype=float))
            jname = _unique(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or "", f"joint{j}", used_joints,
                            joint_names)
            pin_joint[j] = jname
            placement = X * pin.SE3(np.eye(3), anchor)
            # MuJoCo moves a joint by qpos - qpos0 (a joint's ``ref``): the
            # Pinocchio joint starts -qpos0 back so that both read the same q
            ref = float(m.qpos0[m.jnt_qposadr[j]]) if int(m.jnt_type[j]) in (_HINGE, _SLIDE) else 0.0
            if ref != 0.0:
                axis = np.array(m.jnt_axis[j], dtype=float)
                if int(m.jnt_type[j]) == _HINGE:
                    placement = placement * pin.SE3(pin.AngleAxis(-ref, axis).matrix(), np.zeros(3))
                else:
                    placement = placement * pin.SE3(np.eye(3), -ref * axis)
            jid = model.addJoint(jid, jm, placement, jname)
            prev_frame = model.addJointFrame(jid, prev_frame)
            joint_qpos[jname] = int(m.jnt_qposadr[j])
            if int(m.jnt_type[j]) in (_HINGE, _SLIDE):
                if m.jnt_limited[j]:
                    lower.append(float(m.jnt_range[j, 0]))
                    upper.append(float(m.jnt_range[j, 1]))
                else:
                    lower.append(-np.inf)
                    upper.append(np.inf)
            else:  # spherical: the unit-quaternion bounds Pinocchio uses
                lower.extend([-1.0] * 4)
                upper.extend([1.0] * 4)
            dof_params.append((model.joints[jid].idx_v, int(m.jnt_dofadr[j]), model.joints[jid].nv))
            X = pin.SE3(np.eye(3), -anchor)
        jparent[b] = jid
        pose[b] = X
        fname = _unique(bname, f"body{b}", used_frames, frame_names)
        body_ids[fname] = b
        mass = float(m.body_mass[b])
        if mass > 0.0 and jid != 0:
            Ri = _se3(m.body_iquat[b], np.zeros(3)).rotation
            inertia = pin.Inertia(mass, np.array(m.body_ipos[b], dtype=float),
                                  Ri @ np.diag(np.array(m.body_inertia[b], dtype=float)) @ Ri.T)
            model.appendBodyToJoint(jid, inertia, X)
        frame_of[b] = model.addBodyFrame(fname, jid, X, prev_frame)
    for s in range(m.nsite):
        b = int(m.site_bodyid[s])
        if skipped[b]:
            if site_names[s]:
                floating.setdefault(site_names[s], free_of[b])
            continue
        sname = _unique(site_names[s], f"site{s}", used_frames, frame_names)
        placement = pose[b] * _se3(m.site_quat[s], m.site_pos[s])
        model.addFrame(pin.Frame(sname, int(jparent[b]), int(frame_of[b]), placement, pin.FrameType.OP_FRAME))
        site_ids[sname] = s
    if model.nq:
        model.lowerPositionLimit = np.array(lower)
        model.upperPositionLimit = np.array(upper)
        armature, damping, friction = np.zeros(model.nv), np.zeros(model.nv), np.zeros(model.nv)
        for iv, adr, nv in dof_params:
            armature[iv:iv + nv] = m.dof_armature[adr:adr + nv]
            damping[iv:iv + nv] = m.dof_damping[adr:adr + nv]
            friction[iv:iv + nv] = m.dof_frictionloss[adr:adr + nv]
        model.armature, model.damping, model.friction = armature, damping, friction
    gravity_off = bool(m.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_GRAVITY))
    model.gravity = pin.Motion(np.zeros(3) if gravity_off else np.array(m.opt.gravity, dtype=float), np.zeros(3))
    return MujocoTree(model, joint_qpos, floating, body_ids, site_ids, joint_couplings(m, pin_joint), shared)
